"""Pushes: the impulse reaches the robot's momentum, exactly during its window, in the sample
stream's time base; phased pushes open where the contact sensors say."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from helpers import SIM_CONFIGS

from sim_host.simulation.config import Initial, Push, PushPhase, load_config
from sim_host.simulation.disturbance import Pushes
from sim_host.simulation.plant import Simulation

KP, KD = 3000.0, 60.0

#: |ΔP − J| allowed in free flight (N·s). Nothing but the push acts horizontally on a robot in
#: the air, so Newton gives ΔP = J exactly; what remains is the integrator: implicitfast treats
#: the joints' damping and servo kd implicitly (M − dt·D), which does not conserve the total
#: momentum exactly. Measured: 2e-6 N·s for 15 N·s. A window one step too long or short would be
#: off by F·dt = J/n (0.15 N·s here), 1500 times this tolerance.
MOMENTUM_TOL = 1e-4


def sim_with(pushes: tuple[Push, ...], height: float | None = None) -> Simulation:
    setup = load_config(SIM_CONFIGS / "flat.toml")
    cfg = dataclasses.replace(setup.config, initial=Initial(height=height), pushes=pushes)
    sim = Simulation(dataclasses.replace(setup, config=cfg))
    sim.servo_hold(np.zeros(12), KP, KD)
    return sim


def momentum(sim: Simulation) -> np.ndarray:
    """The whole robot's linear momentum (N·s) at the current state."""
    m, d = sim.model, sim.data
    mujoco.mj_subtreeVel(m, d)
    pelvis = m.body("pelvis").id
    return m.body_subtreemass[pelvis] * d.subtree_linvel[pelvis].copy()


@pytest.mark.parametrize(("impulse", "direction"), [(15.0, 0.0), (15.0, 30.0), (8.0, -90.0)])
def test_push_changes_the_momentum_by_the_impulse(impulse, direction):
    push = Push(impulse=impulse, direction=direction, window=0.1, time=0.05)
    sim = sim_with((push,), height=3.0)  # in the air: no ground force
    p0 = momentum(sim)
    for _ in range(200):
        sim.step()
    assert sim.data.ncon == 0
    dp = momentum(sim) - p0
    theta = math.radians(direction)
    expected = impulse * np.array([math.cos(theta), math.sin(theta)])
    assert np.linalg.norm(dp[:2] - expected) < MOMENTUM_TOL
    assert sim.pushes.applied == 1


def test_disturbance_force_is_reported_exactly_during_the_window():
    # 50.3 ms: the window opens at the first step starting at or after it, step 51 (51 ms), and
    # lasts 20 steps: samples 52 .. 71 report the force.
    push = Push(impulse=4.0, direction=120.0, window=0.02, time=0.0503)
    sim = sim_with((push,))
    force = 4.0 / 0.02 * np.array([math.cos(math.radians(120)), math.sin(math.radians(120)), 0])
    assert list(sim.sample.disturbance_force) == [0.0] * 3
    pelvis = sim.model.body("pelvis").id
    for _ in range(150):
        sim.step()
        s = sim.sample
        if 52 <= s.seq <= 71:
            np.testing.assert_allclose(list(s.disturbance_force), force, rtol=1e-15)
        else:
            assert list(s.disturbance_force) == [0.0] * 3, s.seq
    assert not np.any(sim.data.xfrc_applied[pelvis])  # and the force is gone again


def test_overlapping_pushes_add_up():
    a = Push(impulse=1.0, direction=0.0, window=0.01, time=0.01)
    b = Push(impulse=1.0, direction=90.0, window=0.01, time=0.015)
    sim = sim_with((a, b))
    seen = {}
    for _ in range(40):
        sim.step()
        seen[sim.sample.seq] = tuple(sim.sample.disturbance_force)
    assert seen[12] == (100.0, 0.0, 0.0)
    assert seen[17] == pytest.approx((100.0, 100.0, 0.0))
    assert seen[22] == pytest.approx((0.0, 100.0, 0.0))
    assert seen[26] == (0.0, 0.0, 0.0)


def test_reset_restarts_the_schedule():
    push = Push(impulse=2.0, window=0.01, time=0.005)
    sim = sim_with((push,))
    first = []
    for _ in range(30):
        sim.step()
        first.append(bytes(sim.sample))
    sim.reset()
    sim.servo_hold(np.zeros(12), KP, KD)
    again = []
    for _ in range(30):
        sim.step()
        again.append(bytes(sim.sample))
    assert first == again
    assert sim.pushes.applied == 1


class _Arrays:
    def __init__(self) -> None:
        self.xfrc = np.zeros(6)
        self.record = np.zeros(3)


def test_phase_from_touchdowns():
    """Left touchdowns at 1.0, 1.7, 2.4 s, right ones between: the first left touchdown at or
    after 1.2 s is at 1.7 s, the period then is 0.7 s, so fraction 0.25 opens at 1.875 s."""
    push = Push(impulse=5.0, window=0.05, phase=PushPhase(after=1.2, fraction=0.25))
    right = Push(impulse=5.0, window=0.05, phase=PushPhase(after=0.0, touchdown=2, foot="right"))
    arr = _Arrays()
    p = Pushes((push, right), arr.xfrc, arr.record)
    assert p.next_event == 2**64 - 1
    for step, foot in [(1000, 0), (1350, 1), (1700, 0), (2050, 1), (2400, 0)]:
        p.touchdown(foot, step)
    # the right push: its 2nd touchdown (2.05 s), fraction 0: at once
    assert sorted(p.windows) == [(1875, 1925, 0), (2050, 2100, 1)]
    assert p.next_event == 1875
    p.at_step(1875)
    assert arr.xfrc[0] == pytest.approx(100.0) and p.next_event == 1925
    p.at_step(1925)
    assert not np.any(arr.xfrc) and p.next_event == 2050


def test_phase_waits_for_a_measured_period():
    push = Push(impulse=5.0, window=0.05, phase=PushPhase(fraction=0.5))
    arr = _Arrays()
    p = Pushes((push,), arr.xfrc, arr.record)
    p.touchdown(0, 300)  # the first left touchdown: no period yet
    assert p.windows == []
    p.touchdown(0, 1000)
    assert p.windows == [(1350, 1400, 0)]


def test_phased_push_in_the_simulation():
    """Real touchdowns: the left foot lifted and put down again under the stand-in hold (the
    robot rocks and its foot may touch down more than once a cycle). The window opens half a
    measured left-to-left period after the second left touchdown, as read from the samples'
    touchdown_seq."""
    push = Push(impulse=1.0, window=0.01, phase=PushPhase(touchdown=2, fraction=0.5))
    sim = sim_with((push,))
    lifted = np.zeros(12)
    lifted[2], lifted[3], lifted[4] = -0.3, 0.6, -0.3
    touchdowns, first_force = [], None
    for cycle in range(3):
        for q, n in ((lifted, 150), (np.zeros(12), 450 + 50 * cycle)):
            sim.servo_hold(q, KP, KD)
            for _ in range(n):
                sim.step()
                s = sim.sample
                if s.touchdown_seq[0] == s.seq:
                    touchdowns.append(s.seq)
                if first_force is None and any(s.disturbance_force):
                    first_force = s.seq
    assert len(touchdowns) >= 2
    start = touchdowns[1] + round(0.5 * (touchdowns[1] - touchdowns[0]))
    assert first_force == start + 1  # the sample after the window's first step
    assert sim.pushes.applied == 1
