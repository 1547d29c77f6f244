"""The project's figures (matplotlib, headless): ``python -m sim_host.figures KIND ...``.

Kinds:

- ``feet``: the paper's Fig. 1 and Fig. 2 for this robot: left and right foot trajectories in the
  hip frame, a demonstration superimposed with a DMP rollout over one period.
- ``tracking``: measured feet (forward kinematics of the measured joints) against the DMP
  targets over a run.
- ``fig3``: the generalisation errors over the step length x speed grid (circles with radius
  proportional to the error, the base DMP marked).

Every foot-trajectory CSV has the columns ``t,left_x,left_y,left_z,right_x,right_y,right_z``
(seconds, metres, hip frame: x forward, y left, z up).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLUMNS = ("t", "left_x", "left_y", "left_z", "right_x", "right_y", "right_z")


def read_feet(path: str) -> dict[str, np.ndarray]:
    """Reads a foot-trajectory CSV into arrays by column name."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise SystemExit(f"{path}: missing columns {', '.join(missing)}")
    data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    return {c: data[:, header.index(c)] for c in COLUMNS}


def one_period(d: dict[str, np.ndarray], period: float | None) -> dict[str, np.ndarray]:
    """The first period of a trajectory (all of it if no period is given)."""
    if period is None:
        return d
    t = d["t"] - d["t"][0]
    keep = t <= period + 1e-9
    return {k: v[keep] for k, v in d.items()}


def feet_figure(demo: str, traj: str, out: str, period: float | None) -> None:
    a = one_period(read_feet(demo), period)
    b = one_period(read_feet(traj), period)
    fig = plt.figure(figsize=(12, 7.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 4)
    for row, leg in enumerate(("left", "right")):
        ax = fig.add_subplot(grid[row, 0])
        ax.plot(a[f"{leg}_x"], a[f"{leg}_z"], "k-", lw=2.5, alpha=0.35, label="demonstration")
        ax.plot(b[f"{leg}_x"], b[f"{leg}_z"], "C3--", lw=1.2, label="DMP")
        ax.set_xlabel("x (m, forward)")
        ax.set_ylabel("z (m, up)")
        ax.set_title(f"{leg} foot in the hip frame (x-z)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        for col, axis in enumerate(("x", "y", "z")):
            ax = fig.add_subplot(grid[row, col + 1])
            ax.plot(
                a["t"] - a["t"][0],
                a[f"{leg}_{axis}"],
                "k-",
                lw=2.5,
                alpha=0.35,
                label="demonstration",
            )
            ax.plot(b["t"] - b["t"][0], b[f"{leg}_{axis}"], "C3--", lw=1.2, label="DMP")
            ax.set_xlabel("time (s)")
            ax.set_ylabel(f"{axis} (m)")
            ax.set_title(f"{leg} foot {axis}")
            ax.grid(alpha=0.3)
            if col == 0:
                ax.legend(loc="best", fontsize=8)
    fig.suptitle("Feet in the hip frame over one period: demonstration and DMP")
    fig.savefig(out, dpi=120)


def tracking_figure(target: str, measured: str, out: str, start: float, length: float) -> None:
    a = read_feet(target)
    b = read_feet(measured)
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True, constrained_layout=True)
    for row, leg in enumerate(("left", "right")):
        for col, axis in enumerate(("x", "y", "z")):
            ax = axes[row, col]
            for d, style, label in ((a, "k-", "DMP target"), (b, "C0-", "measured (FK)")):
                keep = (d["t"] >= start) & (d["t"] <= start + length)
                ax.plot(d["t"][keep], d[f"{leg}_{axis}"][keep], style, lw=1.2, label=label)
            ax.set_title(f"{leg} foot {axis} (hip frame)")
            ax.set_ylabel("m")
            ax.grid(alpha=0.3)
            if row == 1:
                ax.set_xlabel("time (s)")
            if row == 0 and col == 0:
                ax.legend(loc="best", fontsize=8)
    fig.suptitle("Feet: DMP targets and measured (forward kinematics of the measured joints)")
    fig.savefig(out, dpi=120)


def fig3_figure(
    errors: str, out: str, column: str, scale: float, base: tuple[float, float], title: str
) -> None:
    with open(errors, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{errors}: no rows")
    s = np.array([float(r["step_length"]) for r in rows])
    v = np.array([float(r["speed"]) for r in rows])
    e = np.array([float(r[column]) if r[column] not in ("", "nan") else np.nan for r in rows])
    fig, ax = plt.subplots(figsize=(7.5, 6), constrained_layout=True)
    for si, vi, ei in zip(s, v, e, strict=True):
        if np.isnan(ei):
            ax.plot(si, vi, "x", color="0.5")
            continue
        ax.add_patch(plt.Circle((si, vi), ei * scale, fill=False, color="C0", lw=1.5))
        ax.plot(si, vi, ".", color="C0", ms=3)
    bs, bv = base
    ax.add_patch(plt.Circle((bs, bv), 0.004, color="k"))
    ax.set_xlabel("step length (m)")
    ax.set_ylabel("forward speed (m/s)")
    pad_s = 0.15 * (s.max() - s.min() + 1e-9)
    pad_v = 0.15 * (v.max() - v.min() + 1e-9)
    ax.set_xlim(s.min() - pad_s, s.max() + pad_s)
    ax.set_ylim(v.min() - pad_v, v.max() + pad_v)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    fell = "; grey x: fell" if np.isnan(e).any() else ""
    ax.set_title(f"{title}\n(circle radius = RMSE x {scale:g}; black disc: the base DMP{fell})")
    fig.savefig(out, dpi=130)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_host.figures")
    sub = p.add_subparsers(dest="kind", required=True)
    f = sub.add_parser("feet", help="demonstration vs DMP over one period (Fig. 1 and 2)")
    f.add_argument("--demo", required=True)
    f.add_argument("--traj", required=True)
    f.add_argument("--out", required=True)
    f.add_argument("--period", type=float, help="plot one period of this length (s)")
    t = sub.add_parser("tracking", help="measured feet vs DMP targets")
    t.add_argument("--target", required=True)
    t.add_argument("--measured", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--start", type=float, default=0.0)
    t.add_argument("--length", type=float, default=4.0)
    g = sub.add_parser("fig3", help="generalisation errors over step length x speed")
    g.add_argument("--errors", required=True)
    g.add_argument("--out", required=True)
    g.add_argument("--column", default="kin_rmse_mean")
    g.add_argument("--scale", type=float, default=1.0)
    g.add_argument("--base-step", type=float, required=True)
    g.add_argument("--base-speed", type=float, required=True)
    g.add_argument("--title", default="Generalisation error from a single demonstration")
    a = p.parse_args(argv)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    if a.kind == "feet":
        feet_figure(a.demo, a.traj, a.out, a.period)
    elif a.kind == "tracking":
        tracking_figure(a.target, a.measured, a.out, a.start, a.length)
    else:
        fig3_figure(a.errors, a.out, a.column, a.scale, (a.base_step, a.base_speed), a.title)
    return 0


if __name__ == "__main__":
    sys.exit(main())
