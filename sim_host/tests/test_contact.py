"""Touchdown debouncing: contact chatter gives one touchdown, not several."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import SIM_CONFIGS

from sim_host.simulation.config import Initial, load_config
from sim_host.simulation.contact import LIFTOFF, NEVER, TOUCHDOWN, TouchdownDetector
from sim_host.simulation.plant import Simulation


def feed(td: TouchdownDetector, forces, foot=0, seq0=0):
    return [td.update(foot, f, seq0 + i) for i, f in enumerate(forces)]


def test_clean_touchdown_and_liftoff():
    td = TouchdownDetector(on_force=70.0, off_force=25.0, debounce=3)
    events = feed(td, [0, 0, 100, 100, 100, 100, 0, 0, 0, 0])
    assert events == [0, 0, 0, 0, TOUCHDOWN, 0, 0, 0, LIFTOFF, 0]
    assert td.count[0] == 1 and td.touchdown_seq[0] == 4
    assert td.count[1] == 0 and td.touchdown_seq[1] == NEVER


def test_impact_chatter_gives_one_touchdown():
    td = TouchdownDetector(on_force=70.0, off_force=25.0, debounce=3)
    # Bounces at impact: above the threshold for 1-2 steps, then zero; then it lands (3 steps
    # above), and the settling force dips between the two levels (hysteresis) and below the
    # release level for 1-2 steps at a time (debounce).
    forces = [0, 150, 0, 200, 120, 0, 0, 300, 90, 80, 60, 40, 30, 20, 90, 100, 24, 23, 60, 300]
    events = feed(td, forces)
    assert events.count(TOUCHDOWN) == 1 and events.index(TOUCHDOWN) == 9
    assert LIFTOFF not in events
    assert td.count[0] == 1
    assert td.contact[0]


def test_hovering_near_the_threshold_never_touches_down():
    td = TouchdownDetector(on_force=70.0, off_force=25.0, debounce=3)
    feed(td, [69.0, 71.0, 72.0, 69.9, 71.0, 75.0, 40.0] * 20)
    assert td.count[0] == 0 and not td.contact[0]


def test_repeated_steps_count_each_touchdown():
    td = TouchdownDetector(on_force=70.0, off_force=25.0, debounce=2)
    step = [0.0] * 10 + [150.0, 0.0, 160.0, 300.0, 400.0] + [400.0] * 20
    for k in range(5):
        feed(td, step, seq0=k * len(step))
    assert td.count[0] == 5


def test_bad_levels_rejected():
    with pytest.raises(ValueError):
        TouchdownDetector(on_force=10.0, off_force=20.0, debounce=3)
    with pytest.raises(ValueError):
        TouchdownDetector(on_force=10.0, off_force=5.0, debounce=0)


def test_dropped_robot_touches_down_once_per_foot():
    """Physics: dropped 2 cm onto the floor under a stiff PD hold, each foot lands once."""
    setup = load_config(SIM_CONFIGS / "flat.toml")
    cfg = dataclasses.replace(setup.config, initial=Initial(height=0.69))
    sim = Simulation(dataclasses.replace(setup, config=cfg))
    assert list(sim.sample.foot_contact) == [0, 0]
    sim.servo_hold(np.zeros(12), 3000.0, 60.0)
    forces = []
    for _ in range(1000):
        sim.step()
        forces.append(tuple(sim.sample.foot_force))
    s = sim.sample
    assert list(s.touchdown_count) == [1, 1]
    assert list(s.foot_contact) == [1, 1]
    assert 50 < s.touchdown_seq[0] < 150  # ~64 ms of free fall from 2 cm
    # The raw force did chatter around the landing (else this test would not test debouncing).
    left = np.array([f[0] for f in forces])
    on = left > sim.touchdowns.on_force
    assert np.count_nonzero(on[1:] != on[:-1]) >= 3
    assert sum(s.foot_force) == pytest.approx(sim.weight, rel=0.05)


def test_starting_on_the_ground_is_contact_without_touchdown():
    sim = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    s = sim.sample
    assert list(s.foot_contact) == [1, 1]
    assert list(s.touchdown_count) == [0, 0]
    assert list(s.touchdown_seq) == [NEVER, NEVER]
