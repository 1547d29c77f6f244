"""``python -m sim_host.figures --spec FILE``: the figure a JSON spec file describes (what the
experiments write; :mod:`.spec`), or ``python -m sim_host.figures KIND OPTIONS`` by hand
(:mod:`.plots`). Exit 2 on a bad spec, naming the file and the field."""

import sys

from ..simulation.strict_toml import ConfigError
from .draw import draw
from .spec import load_spec


def main(argv: list[str]) -> int:
    if argv[:1] != ["--spec"]:
        from .plots import main as plots_main

        return plots_main(argv)
    if len(argv) != 2:
        print("usage: python -m sim_host.figures --spec FILE", file=sys.stderr)
        return 2
    try:
        spec = load_spec(argv[1])
    except ConfigError as e:
        print(f"sim_host.figures: {e}", file=sys.stderr)
        return 2
    draw(spec)
    return 0


sys.exit(main(sys.argv[1:]))
