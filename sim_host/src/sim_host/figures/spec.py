"""The figure scripts' input: one JSON spec file per figure, typed and validated.

``python -m sim_host.figures --spec FILE`` draws the figure the file describes. The experiments
(``dmpwalk plot``, ``generalize``, ``uneven``, ``robustness``; the Rust side is
``dmpwalk_lab::figure``) write the file, so paths, times and captions travel as JSON values,
not joined into one argument. The file is an object with ``format`` (:data:`FORMAT`), ``kind``
(one of :data:`KINDS`), ``out`` (the PNG to write) and the kind's own fields below. Unknown
fields, missing ones, wrong types and out-of-range values are errors naming the file and the
field (``fig4.spec.json: rows[1].snapshots[0].time: expected a number, got a string``).
Relative paths in the file are relative to the file's directory.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ..simulation.strict_toml import ConfigError, bounded, parse

#: The spec format this module reads (the Rust side writes the same number).
FORMAT = 1
#: Largest picture side in pixels: MuJoCo's offscreen buffer is sized to it.
MAX_PIXELS = 4096


@dataclass(frozen=True, kw_only=True)
class Feet:
    """A demonstration against a DMP rollout over one period (the paper's Fig. 1 and 2)."""

    format: int = FORMAT
    kind: Literal["feet"] = "feet"
    out: str
    demo: str
    traj: str
    #: Plot one period of this length (s); all of the trajectories if absent.
    period: float | None = bounded(0.0, 1e3, lo_open=True, unit="s", default=None)


@dataclass(frozen=True, kw_only=True)
class Tracking:
    """Measured feet against the DMP targets over a window of a run."""

    format: int = FORMAT
    kind: Literal["tracking"] = "tracking"
    out: str
    target: str
    measured: str
    start: float = bounded(0.0, 1e6, unit="s", default=0.0)
    length: float = bounded(0.0, 1e6, lo_open=True, unit="s", default=4.0)


@dataclass(frozen=True, kw_only=True)
class Fig3:
    """Generalisation errors over the step length x speed grid (the paper's Fig. 3)."""

    format: int = FORMAT
    kind: Literal["fig3"] = "fig3"
    out: str
    errors: str
    #: The errors CSV's column drawn as circle radii (m).
    column: str = "kin_rmse_mean"
    #: Circle radius = error x this (the axes are in m and m/s).
    scale: float = bounded(0.0, 1e3, lo_open=True, unit="", default=1.0)
    base_step: float = bounded(0.0, 10.0, lo_open=True, unit="m")
    base_speed: float = bounded(0.0, 10.0, lo_open=True, unit="m/s")
    title: str = "Generalisation error from a single demonstration"


@dataclass(frozen=True, kw_only=True)
class Robustness:
    """Success against the size of the disturbance, feedback off and on."""

    format: int = FORMAT
    kind: Literal["robustness"] = "robustness"
    out: str
    #: ``figure.csv`` of ``dmpwalk robustness``.
    table: str


@dataclass(frozen=True, kw_only=True)
class Snapshot:
    """One picture of a strip row: the recorded pose at ``time`` (s of the run's clock)."""

    time: float = bounded(0.0, 1e6, unit="s")
    #: Drawn in the picture's corner; the row's label and the time if empty.
    caption: str = ""


@dataclass(frozen=True, kw_only=True)
class StripRow:
    """One row of a strip: a recorded run (or poses) replayed in its sim config's model."""

    label: str
    #: A telemetry-like CSV: ``t``, the pelvis pose and ``q_<joint>`` per row.
    telemetry: str
    #: The sim config whose model (robot, terrain) the poses are drawn in.
    sim_config: str
    snapshots: tuple[Snapshot, ...]

    def check(self) -> list[tuple[str, str]]:
        return [] if self.snapshots else [("snapshots", "at least one snapshot")]


@dataclass(frozen=True, kw_only=True)
class Strip:
    """Snapshots of runs side by side, one row per run (the paper's Fig. 4)."""

    format: int = FORMAT
    kind: Literal["strip"] = "strip"
    out: str
    width: int = bounded(16, MAX_PIXELS, unit="px", default=480)
    height: int = bounded(16, MAX_PIXELS, unit="px", default=360)
    #: A camera of the model, or ``"above"``: the side view from slightly above.
    camera: str = "above"
    #: robot.toml instead of each sim config's.
    robot: str | None = None
    rows: tuple[StripRow, ...]

    def check(self) -> list[tuple[str, str]]:
        return [] if self.rows else [("rows", "at least one row")]


KINDS: dict[str, type] = {
    "feet": Feet,
    "tracking": Tracking,
    "fig3": Fig3,
    "robustness": Robustness,
    "strip": Strip,
}
Spec = Feet | Tracking | Fig3 | Robustness | Strip


def parse_spec(data: Any, file: str | Path) -> Spec:
    """A decoded spec (``json.loads`` of the file) as its kind's dataclass."""
    if not isinstance(data, dict):
        raise ConfigError(file, "", "expected a JSON object")
    for required in ("format", "kind"):
        if required not in data:
            raise ConfigError(file, required, "missing required field")
    fmt = data["format"]
    if fmt != FORMAT or isinstance(fmt, bool):
        raise ConfigError(file, "format", f"this sim host reads format {FORMAT}, got {fmt!r}")
    kind = data["kind"]
    if kind not in KINDS:
        allowed = " | ".join(f'"{k}"' for k in KINDS)
        raise ConfigError(file, "kind", f"expected one of {allowed}, got {kind!r}")
    return parse(data, KINDS[kind], file)


def load_spec(path: str | Path) -> Spec:
    """Read and validate a spec file; relative paths in it become relative to its directory."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(path, "", f"cannot read: {e}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(path, "", f"not valid JSON: {e}") from None
    return _anchored(parse_spec(data, path), path.parent)


def _anchored(spec: Spec, base: Path) -> Spec:
    """``spec`` with its relative file paths joined to ``base``."""
    import dataclasses

    def at(p: str | None) -> str | None:
        return None if p is None else str(base / p)

    paths = {
        Feet: ("out", "demo", "traj"),
        Tracking: ("out", "target", "measured"),
        Fig3: ("out", "errors"),
        Robustness: ("out", "table"),
        Strip: ("out", "robot"),
    }[type(spec)]
    spec = dataclasses.replace(spec, **{n: at(getattr(spec, n)) for n in paths})
    if isinstance(spec, Strip):
        rows = tuple(
            dataclasses.replace(r, telemetry=at(r.telemetry), sim_config=at(r.sim_config))
            for r in spec.rows
        )
        spec = dataclasses.replace(spec, rows=rows)
    return spec
