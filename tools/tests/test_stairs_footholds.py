"""tools/stairs_footholds.py: where on the flight a fall begins, and which footholds straddle a
nosing, on the sim host's own ground."""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import stairs_footholds as fh
from sim_host.simulation.config import Stairs, Terrain

# Edges up at 1.0, 1.3, 1.6; the landing to 2.5; edges down at 2.5, 2.8, 3.1.
FLIGHT = Stairs(x=1.0, count=3, rise=0.02, run=0.3, landing=0.9)
TERRAIN = Terrain(stairs=(FLIGHT,))
SOLE = fh.Sole(heel=-0.09, toe=0.13)


def test_the_flight_is_parted_at_its_edges():
    parts = [fh.flight_part(FLIGHT, x) for x in (0.5, 1.2, 1.8, 2.6, 3.3, 3.5)]
    assert parts == ["before", "climb", "landing", "descent", "descent", "past"]


def test_a_sole_across_a_nosing_on_the_way_down_straddles_it():
    # Heel on the landing (6 cm), toe over the first tread down (4 cm).
    assert fh.straddles(TERRAIN, SOLE, 2.5)
    # Heel on 4 cm, toe over 2 cm.
    assert fh.straddles(TERRAIN, SOLE, 2.7)
    # The whole sole on one tread; and across a riser on the way up (the toe higher).
    assert not fh.straddles(TERRAIN, SOLE, 2.65)
    assert not fh.straddles(TERRAIN, SOLE, 1.0)


def rows(
    touchdowns: list[tuple[float, str, float]], onset_t: float | None, pitch: float
):
    """1 kHz telemetry rows over 4 s: the pelvis walking at 1 m/s from x = 0, each touchdown
    (t, side, foot x relative to the pelvis) a contact from then on, the left sole loaded and
    pitched toe down by `pitch` throughout, the torso rolled 0.05 rad and leaning 0.02 rad, then
    rolling over from onset_t."""
    out = []
    contact = {"left": "0", "right": "0"}
    for i in range(4000):
        t = i * 1e-3
        for td_t, side, _ in touchdowns:
            if abs(t - td_t) < 5e-4:
                contact[side] = "1"
        dx = {side: x for _, side, x in touchdowns}
        fallen = onset_t is not None and t >= onset_t
        out.append(
            {
                "t": str(t),
                "tilt": "0.3" if fallen else "0.05",
                "roll": "-0.3" if fallen else "-0.05",
                "pitch": "0.1" if fallen else "0.02",
                "pelvis_x": str(t),
                "contact_left": contact["left"],
                "contact_right": contact["right"],
                "measured_left_x": str(dx.get("left", 0.0)),
                "measured_right_x": str(dx.get("right", 0.0)),
                "force_left": "400",
                "force_right": "0",
                "fb_foot_pitch_left": str(pitch),
                "fb_foot_pitch_right": "0.5",
            }
        )
    return out


def test_a_fall_is_read_up_to_its_onset():
    # Left lands at t = 2.6 s with its reference point at 2.6 + 0.1 = 2.7 (straddling); right
    # at 3.0 s, at 3.0 - 0.35 = 2.65 (one tread); the fall begins at 3.2 s over x = 3.2.
    tds = [(2.6, "left", 0.1), (3.0, "right", -0.35)]
    r = fh.read("t", rows(tds, 3.2, 0.2), TERRAIN, SOLE)
    assert (r.part, r.descent_touchdowns, r.straddling) == ("descent", 2, 1)
    assert math.isclose(r.onset_t, 3.2, abs_tol=1e-6)
    # The loaded sole's pitch; the unloaded right sole's larger one does not count.
    assert math.isclose(r.toe_down_deg, math.degrees(0.2))
    # The torso before the onset, and the fall begun in roll.
    assert math.isclose(r.roll_deg, math.degrees(0.05))
    assert math.isclose(r.lean_deg, math.degrees(0.02))
    assert r.axis == "roll"


def test_a_touchdown_after_the_onset_is_not_read_and_a_crossing_reads_them_all():
    tds = [(2.6, "left", 0.1), (3.5, "right", -0.85)]
    fell = fh.read("t", rows(tds, 3.2, 0.2), TERRAIN, SOLE)
    assert (fell.descent_touchdowns, fell.straddling) == (1, 1)
    crossed = fh.read("t", rows(tds, 3.2, 0.2), TERRAIN, SOLE, crossed=True)
    assert (crossed.part, crossed.descent_touchdowns) == ("crossed", 2)


def test_a_bounce_is_not_a_touchdown_and_a_step_is():
    tds = [(2.6, "left", 0.1)]
    data = rows(tds, 3.2, 0.2)
    # Out of contact for 20 ms after the touchdown: a bounce.
    for r in data[2620:2640]:
        r["contact_left"] = "0"
    assert fh.read("t", data, TERRAIN, SOLE).descent_touchdowns == 1
    # For 200 ms: a swing, and the touchdown after it counts (at 2.85 + 0.1, still the descent).
    for r in data[2620:2850]:
        r["contact_left"] = "0"
    assert fh.read("t", data, TERRAIN, SOLE).descent_touchdowns == 2


def test_a_kept_walk_is_reused_only_for_the_same_spec(tmp_path, monkeypatch):
    src, out, name = tmp_path / "run", tmp_path / "out", "stairs-00001-on"
    (src / "trials" / name).mkdir(parents=True)
    (out / name).mkdir(parents=True)
    spec = {"name": name, "controller": {"toml": "new"}, "telemetry": "none"}
    (src / "trials" / name / "spec.json").write_text(fh.json.dumps(spec))
    walks = []

    def walk(cmd, **_):
        walks.append(cmd)
        trial = Path(cmd[cmd.index("--out") + 1])
        trial.mkdir(parents=True, exist_ok=True)
        (trial / "telemetry.csv").write_text("t\n")
        (trial / "summary.json").write_text('{"trajectory_digest": "d-new"}')

    monkeypatch.setattr(fh.subprocess, "run", walk)
    # Kept from a run with another controller: walked again.
    (out / name / "telemetry.csv").write_text("t\n")
    (out / name / "summary.json").write_text('{"trajectory_digest": "d-old"}')
    old = dict(spec, controller={"toml": "old"}, telemetry="csv")
    (out / f"{name}.json").write_text(fh.json.dumps(old))
    assert fh.walk_again(src, out, name, "d-new") == out / name
    assert len(walks) == 1
    # Kept from the same spec: reused.
    fh.walk_again(src, out, name, "d-new")
    assert len(walks) == 1
