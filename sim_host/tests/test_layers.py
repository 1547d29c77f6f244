"""The sim host's layers import only downwards (the order in ``sim_host/__init__.py``).

Every ``import`` and ``from ... import`` in each module of the package, relative or absolute,
resolved to the ``sim_host`` subpackage it names; a module may use its own layer and those its
layer is allowed, nothing else. A wrong import fails here with the module, the line and the rule.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import sim_host

PACKAGE = Path(sim_host.__file__).parent

#: What each layer may import besides itself (``wire`` is the contract every layer speaks).
ALLOWED = {
    "wire": set(),
    "simulation": {"wire"},
    "host": {"wire", "simulation"},
    "bench": {"wire", "simulation", "host"},
    "figures": {"wire", "simulation"},
    "lab": set(),
    # The package's entry point, `python -m sim_host`, runs the host and its benchmark modes.
    "__main__": {"wire", "simulation", "host", "bench"},
}


def layer_of(module: str) -> str:
    """``sim_host.host.loop`` → ``host``; ``sim_host.wire`` → ``wire``; the package's own
    ``__init__`` → ``sim_host``."""
    parts = module.split(".")
    assert parts[0] == "sim_host", module
    return "sim_host" if len(parts) == 1 or parts[1] == "__init__" else parts[1]


def module_of(path: Path) -> str:
    return ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)


def imported(path: Path, source: str | None = None) -> list[tuple[int, str]]:
    """The ``sim_host`` modules the file imports (its text, or ``source`` as if it were that
    file), absolute, with their line numbers."""
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    package = list(rel.parts[:-1])  # the package a relative import starts from
    text = path.read_text() if source is None else source
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(text, str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.startswith("sim_host")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            if not target.startswith("sim_host"):
                continue
            if target == "sim_host":  # `from .. import wire`: the names are the modules
                out += [(node.lineno, f"sim_host.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, target))
    return out


MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


def test_every_layer_is_listed():
    layers = {layer_of(module_of(p)) for p in MODULES}
    assert layers - {"sim_host"} == set(ALLOWED), "a new layer needs its rule in ALLOWED"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_go_down_the_layers(path: Path):
    mine = layer_of(module_of(path))
    if mine == "sim_host":  # the package's own __init__: a docstring
        assert imported(path) == []
        return
    wrong = [
        f"{path.relative_to(PACKAGE)}:{line}: imports {target} ({mine} may use "
        f"{', '.join(sorted(ALLOWED[mine])) or 'nothing else'})"
        for line, target in imported(path)
        if layer_of(target) not in ALLOWED[mine] | {mine}
    ]
    assert not wrong, "\n".join(wrong)


def test_the_rule_sees_relative_and_absolute_imports():
    """The resolver itself: the host loop's relative imports resolve to real modules, and an
    upward import written either way is caught."""
    found = {t for _, t in imported(PACKAGE / "host" / "loop.py")}
    assert {"sim_host.wire", "sim_host.simulation.config", "sim_host.simulation.plant"} <= found
    for target in found:
        importlib.import_module(target)
    probe = "from ..host import loop\nimport sim_host.figures.plots\nfrom . import model\n"
    found = imported(PACKAGE / "simulation" / "plant.py", probe)
    assert [(n, layer_of(t)) for n, t in found] == [(1, "host"), (2, "figures"), (3, "simulation")]
