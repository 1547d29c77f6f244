"""One figure from its spec (:mod:`.spec`): the kind's drawing function, imported when needed
(matplotlib for the plots, MuJoCo's offscreen renderer for the strip)."""

from __future__ import annotations

from pathlib import Path

from .spec import Feet, Fig3, Robustness, Spec, Strip, Tracking


def draw(spec: Spec) -> Path:
    """Draws ``spec`` into ``spec.out`` (its directory made if missing); returns the path."""
    out = Path(spec.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(spec, Strip):
        from . import render

        render.strip(spec)
    elif isinstance(spec, Robustness):
        from . import robustness

        robustness.draw(robustness.read_table(Path(spec.table)), out)
    else:
        from . import plots

        if isinstance(spec, Feet):
            plots.feet_figure(spec.demo, spec.traj, spec.out, spec.period)
        elif isinstance(spec, Tracking):
            plots.tracking_figure(spec.target, spec.measured, spec.out, spec.start, spec.length)
        elif isinstance(spec, Fig3):
            plots.fig3_figure(
                spec.errors,
                spec.out,
                spec.column,
                spec.scale,
                (spec.base_step, spec.base_speed),
                spec.title,
            )
        else:  # pragma: no cover - KINDS and this function are kept in step by the tests
            raise TypeError(f"no drawing for {type(spec).__name__}")
    return out
