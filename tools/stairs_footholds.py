"""Where the stairs falls of a robustness run begin, and how the soles stood on the steps.

``.venv/bin/python tools/stairs_footholds.py --from out/robustness --out out/stairs-footholds
[--jobs 2]``

Every stairs trial with the feedback on that did not cross in ``FROM/trials.csv`` is walked
again from its own spec (``FROM/trials/NAME/spec.json``) with the telemetry kept
(``dmpwalk trial``; a lockstep run, so the same trajectory, its digest checked against the
row). Then, per trial, from ``telemetry.csv`` and the draw's ``sim.toml``:

- the onset of the fall: the first tick with the torso tilted more than 0.1 rad, and which part
  of the flight the pelvis was over then (before it, the climb, the landing, the descent, past
  it);
- every touchdown on the descent before the onset (a foot's contact after at least 0.1 s
  without: a step, not a bounce), and how many of them straddle a nosing: the heel over a
  higher tread than the toe;
- the largest toe-down pitch of a sole carrying at least half the weight while the pelvis was
  over the descent, before the onset, and the torso's largest roll and forward pitch there;
  and whether the fall began in roll or in pitch.

``--crossed N`` reads the first N trials that crossed as well, for comparison: their whole
descent.

A foot's x is the pelvis's plus the foot's measured x in the heading frame (the yaw is not
turned out: before an onset it stays within a few degrees). The ground is the sim host's own
(:meth:`sim_host.simulation.config.Terrain.height_at`), the sole's extent the robot's
(``foot_centre_x``, ``foot_length``). Writes ``OUT/footholds.md`` and prints it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from sim_host.simulation.config import SimConfig, Stairs, Terrain
from sim_host.simulation.robot import load_robot
from sim_host.simulation.strict_toml import load_toml

ROOT = Path(__file__).resolve().parents[1]
DMPWALK = ROOT / "target" / "release" / "dmpwalk"

#: Torso tilt from which a fall has begun (rad).
ONSET_TILT = 0.1
#: A touchdown ends at least this long out of contact (s); shorter gaps are bounces.
MIN_SWING = 0.1
#: A nosing is straddled when the heel's tread is this much higher than the toe's (m).
STRADDLE = 1e-3
SIDES = ("left", "right")


@dataclass(frozen=True)
class Sole:
    """A sole's extent along the foot from its reference point (m)."""

    heel: float
    toe: float


def flight_part(stairs: Stairs, x: float) -> str:
    """Which part of an up-across-down flight x lies over, from the sim host's own steps of it:
    the climb up to the top step's edge, the landing (the top step), the descent from its end
    to one run past the last edge (a foot set down just beyond the last nosing still steps
    down), then past it."""
    layers = stairs.steps(math.inf)
    top = max(a for a, _, _ in layers)
    top_end = min(b for _, b, _ in layers)
    if x < stairs.x:
        return "before"
    if x < top:
        return "climb"
    if x < top_end:
        return "landing"
    if x < stairs.last_edge() + stairs.run:
        return "descent"
    return "past"


def straddles(terrain: Terrain, sole: Sole, x: float) -> bool:
    """Whether a sole with its reference point at x stands across a nosing, heel higher."""
    return terrain.height_at(x + sole.heel) > terrain.height_at(x + sole.toe) + STRADDLE


@dataclass
class Reading:
    name: str
    part: str
    onset_t: float
    descent_touchdowns: int
    straddling: int
    toe_down_deg: float
    #: The torso's largest roll (either way) and forward pitch over the descent before the
    #: onset (°).
    roll_deg: float
    lean_deg: float
    #: Which tilt the fall began in: "roll" or "pitch" (the larger at the onset), "" without one.
    axis: str


def read(
    name: str,
    rows: list[dict[str, str]],
    terrain: Terrain,
    sole: Sole,
    crossed: bool = False,
) -> Reading:
    """The fall's onset and the footholds before it. A run that crossed (part "crossed") has
    its whole descent read; so has one that neither crossed nor tilted that far ("no onset")."""
    stairs = terrain.stairs[0]

    def f(r: dict[str, str], k: str) -> float:
        return float(r[k])

    onset = (
        None
        if crossed
        else next((i for i, r in enumerate(rows) if f(r, "tilt") > ONSET_TILT), None)
    )
    if onset is None:
        onset, t_on, part = len(rows), math.inf, "crossed" if crossed else "no onset"
        axis = ""
    else:
        t_on = f(rows[onset], "t")
        part = flight_part(stairs, f(rows[onset], "pelvis_x"))
        at = rows[onset]
        axis = "roll" if abs(f(at, "roll")) > abs(f(at, "pitch")) else "pitch"
    touchdowns = straddling = 0
    # When each foot was last in contact (s): a touchdown ends a swing, not a bounce.
    in_contact = {s: -math.inf for s in SIDES}
    pitch = roll = lean = 0.0
    for r in rows[:onset]:
        t = f(r, "t")
        for s in SIDES:
            if r[f"contact_{s}"] != "1":
                continue
            if t - in_contact[s] > MIN_SWING:
                x = f(r, "pelvis_x") + f(r, f"measured_{s}_x")
                if flight_part(stairs, x) == "descent":
                    touchdowns += 1
                    straddling += straddles(terrain, sole, x)
            in_contact[s] = t
        if flight_part(stairs, f(r, "pelvis_x")) == "descent":
            roll = max(roll, abs(f(r, "roll")))
            lean = max(lean, f(r, "pitch"))
            total = f(r, "force_left") + f(r, "force_right")
            for s in SIDES:
                if total > 0 and f(r, f"force_{s}") >= 0.5 * total:
                    pitch = max(pitch, f(r, f"fb_foot_pitch_{s}"))
    deg = math.degrees
    return Reading(
        name, part, t_on, touchdowns, straddling, deg(pitch), deg(roll), deg(lean), axis
    )


def walk_again(src: Path, out: Path, name: str, digest: str) -> Path:
    """The trial run again with its telemetry kept; its directory. A directory kept from an
    earlier call is reused only if it was walked from the same spec (another run of
    ``make robustness`` since, with another controller, walks it again)."""
    trial = out / name
    spec = json.loads((src / "trials" / name / "spec.json").read_text())
    spec["telemetry"] = "csv"
    spec_path = out / f"{name}.json"
    kept = (
        (trial / "telemetry.csv").exists()
        and spec_path.exists()
        and json.loads(spec_path.read_text()) == spec
    )
    if not kept:
        shutil.rmtree(trial, ignore_errors=True)
        spec_path.write_text(json.dumps(spec))
        cmd = [str(DMPWALK), "trial", "--spec", str(spec_path), "--out", str(trial)]
        cmd += ["--service-prefix", f"footholds-{name}-", "--lockstep-wait", "block"]
        with open(out / f"{name}.log", "w") as log:
            subprocess.run(
                cmd, check=True, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT
            )
    summary = json.loads((trial / "summary.json").read_text())
    if summary["trajectory_digest"] != digest:
        raise SystemExit(
            f"{name}: walked again with digest {summary['trajectory_digest']}, the run's row "
            f"says {digest} (not the same trajectory; is the binary the run's?)"
        )
    return trial


def report(readings: list[Reading], src: Path) -> str:
    parts = ["before", "climb", "landing", "descent", "past", "no onset"]
    crossed = [r for r in readings if r.part == "crossed"]
    readings = [r for r in readings if r.part != "crossed"]
    count = {p: sum(r.part == p for r in readings) for p in parts}
    down = [r for r in readings if r.part in ("descent", "past")]
    touchdowns = sum(r.descent_touchdowns for r in down)
    straddling = sum(r.straddling for r in down)
    lines = [
        f"# Stairs falls of `{src}` (feedback on), read from telemetry",
        "",
        f"Falls: {len(readings)}; onset over "
        + ", ".join(f"{p} {count[p]}" for p in parts)
        + ".",
        "",
    ]

    def spread(rs: list[Reading], of: str = "toe_down_deg") -> str:
        p = sorted(getattr(r, of) for r in rs)
        return f"median {p[len(p) // 2]:.1f}°, {p[0]:.1f}–{p[-1]:.1f}°"

    if down:
        lines += [
            (
                f"Falls beginning on the descent or past it: {len(down)}. Their touchdowns on "
                f"the descent before the onset: {touchdowns}, of which {straddling} straddle a "
                f"nosing (heel over the higher tread). Largest toe-down pitch of a loaded sole "
                f"over the descent before the onset: {spread(down)}. The torso's largest "
                f"roll there: {spread(down, 'roll_deg')}; its largest forward pitch: "
                f"{spread(down, 'lean_deg')}. The fall began in roll in "
                f"{sum(r.axis == 'roll' for r in down)} of them, in pitch in "
                f"{sum(r.axis == 'pitch' for r in down)}."
            ),
            "",
        ]
    if crossed:
        lines += [
            (
                f"Beside them, {len(crossed)} trials that crossed (`--crossed`): "
                f"{sum(r.descent_touchdowns for r in crossed)} touchdowns on the descent, of "
                f"which {sum(r.straddling for r in crossed)} straddle a nosing; largest toe-down "
                f"pitch of a loaded sole over the descent: {spread(crossed)}; the torso's "
                f"largest roll there: {spread(crossed, 'roll_deg')}, forward pitch: "
                f"{spread(crossed, 'lean_deg')} (over the whole descent, not stopped at an "
                f"onset below {math.degrees(ONSET_TILT):.1f}° of tilt as in a fall)."
            ),
            "",
        ]
    lines += [
        (
            "| trial | onset (s) | over | in | descent touchdowns | straddling "
            "| toe down (°) | roll (°) | lean (°) |"
        ),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r.name} | {r.onset_t:.2f} | {r.part} | {r.axis} | {r.descent_touchdowns} "
        f"| {r.straddling} | {r.toe_down_deg:.1f} | {r.roll_deg:.1f} | {r.lean_deg:.1f} |"
        for r in readings
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--from", dest="src", type=Path, required=True, help="a robustness output"
    )
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--crossed",
        type=int,
        default=0,
        help="also read the first N trials that crossed",
    )
    args = ap.parse_args(argv)
    if not (args.src / "trials.csv").exists():
        raise SystemExit(
            f"{args.src}/trials.csv: not found (run `make robustness` first)"
        )
    if not DMPWALK.exists():
        raise SystemExit(f"{DMPWALK}: not built (run `make setup` first)")
    with open(args.src / "trials.csv") as f:
        rows = [
            r
            for r in csv.DictReader(f)
            if r["category"] == "stairs" and r["feedback"] == "on"
        ]
    fallen = [r for r in rows if r["crossed"] != "true"]
    fallen += [r for r in rows if r["crossed"] == "true"][: args.crossed]
    if not fallen:
        print(f"{args.src}/trials.csv: no stairs trial with the feedback on to read")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    names = [f"stairs-{r['draw']}-on" for r in fallen]
    with ThreadPoolExecutor(args.jobs) as pool:
        dirs = list(
            pool.map(
                lambda nr: walk_again(args.src, args.out, nr[0], nr[1]["digest"]),
                zip(names, fallen),
            )
        )
    readings = []
    for name, trial, row in zip(names, dirs, fallen):
        sim = load_toml(trial / "sim.toml", SimConfig)
        spec = json.loads((args.src / "trials" / name / "spec.json").read_text())
        controller = spec["controller"]
        robot = tomllib.loads(controller["toml"])["robot"]
        g = load_robot(ROOT / Path(controller["file"]).parent / robot).geometry
        sole = Sole(
            g.foot_centre_x - g.foot_length / 2, g.foot_centre_x + g.foot_length / 2
        )
        with open(trial / "telemetry.csv") as f:
            tel = list(csv.DictReader(f))
        readings.append(read(name, tel, sim.terrain, sole, row["crossed"] == "true"))
    text = report(readings, args.src)
    (args.out / "footholds.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
