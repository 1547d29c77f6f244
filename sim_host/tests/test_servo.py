"""The servo law: torque = kp·(q_des − q) + kd·(qd_des − qd), clipped to the torque limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import SIM_CONFIGS

from sim_host import wire
from sim_host.simulation.config import load_config
from sim_host.simulation.contact import NEVER
from sim_host.simulation.plant import Simulation


@pytest.fixture
def sim():
    return Simulation(load_config(SIM_CONFIGS / "flat.toml"))


def set_command(sim, mode, q_des, qd_des, kp, kd, seq=0):
    c = sim.command
    c.seq, c.mode, c.schema_version = seq, mode, wire.SCHEMA_VERSION
    for i in range(12):
        c.q_des[i], c.qd_des[i], c.kp[i], c.kd[i] = q_des[i], qd_des[i], kp[i], kd[i]


def limits(sim):
    return np.array([j.torque_limit for j in sim.setup.robot.joints])


def test_one_step_from_rest_gives_the_servo_torque(sim):
    q0 = np.array(sim.sample.q)
    qd = np.zeros(12)
    qd[3] = 0.5  # a knee moving at the start of the step
    sim.data.qvel[6:18] = qd
    sim.prepare()  # the state was changed by hand
    q_des = q0 + 0.01 * np.arange(1, 13)
    qd_des = np.full(12, 0.1)
    kp = np.linspace(100, 1200, 12)
    kd = np.linspace(1, 12, 12)
    set_command(sim, wire.CommandMode.ACTIVE, q_des, qd_des, kp, kd, seq=7)
    assert sim.check_command() is None
    sim.apply_command(7)
    sim.step()
    expected = kp * (q_des - q0) + kd * (qd_des - qd)
    assert np.all(np.abs(expected) < limits(sim))
    np.testing.assert_allclose(sim.sample.tau, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(sim.data.actuator_force, expected, rtol=1e-12, atol=1e-9)
    assert sim.sample.applied_cmd_seq == 7
    assert sim.sample.seq == 1
    assert sim.sample.time == pytest.approx(0.001)


def test_torque_is_clipped_at_the_limit(sim):
    q0 = np.array(sim.sample.q)
    sign = np.where(np.arange(12) % 2 == 0, 1.0, -1.0)
    set_command(sim, wire.CommandMode.ACTIVE, q0 + 0.1 * sign, np.zeros(12), [1e5] * 12, [0.0] * 12)
    sim.apply_command(0)
    sim.step()
    np.testing.assert_allclose(sim.sample.tau, sign * limits(sim))


def test_hold_ignores_the_velocity_setpoint(sim):
    q0 = np.array(sim.sample.q)
    sim.data.qvel[6:18] = 0.2
    sim.prepare()  # the state was changed by hand
    set_command(sim, wire.CommandMode.HOLD, q0 + 0.01, np.full(12, 5.0), [500.0] * 12, [10.0] * 12)
    sim.apply_command(0)
    sim.step()
    np.testing.assert_allclose(sim.sample.tau, 500.0 * 0.01 - 10.0 * 0.2, atol=1e-9)


def test_damp_ignores_position_terms(sim):
    sim.data.qvel[6:18] = np.linspace(-1, 1, 12)
    sim.prepare()  # the state was changed by hand
    set_command(sim, wire.CommandMode.DAMP, np.ones(12), np.ones(12), [1000.0] * 12, [4.0] * 12)
    sim.apply_command(0)
    sim.step()
    np.testing.assert_allclose(sim.sample.tau, -4.0 * np.linspace(-1, 1, 12), atol=1e-9)


def test_gain_changes_take_effect(sim):
    q0 = np.array(sim.sample.q)
    for kp in (100.0, 200.0, 200.0, 50.0):
        sim.reset()
        set_command(sim, wire.CommandMode.ACTIVE, q0 + 0.01, np.zeros(12), [kp] * 12, [0.0] * 12)
        sim.apply_command(0)
        sim.step()
        np.testing.assert_allclose(sim.sample.tau, kp * 0.01, atol=1e-9)


def test_damping_hold(sim):
    sim.data.qvel[6:18] = 0.5
    sim.prepare()  # the state was changed by hand
    sim.servo_damp(20.0)
    sim.step()
    np.testing.assert_allclose(sim.sample.tau, -10.0, atol=1e-9)
    assert sim.sample.applied_cmd_seq == NEVER


@pytest.mark.parametrize(
    ("field", "value", "why"),
    [
        ("kd", math.nan, "non-finite"),
        ("q_des", math.inf, "non-finite"),
        ("qd_des", -math.inf, "non-finite"),
        ("schema_version", 0, "schema_version"),
        ("mode", 7, "mode"),
    ],
)
def test_bad_commands_are_refused(sim, field, value, why):
    set_command(sim, wire.CommandMode.ACTIVE, np.zeros(12), np.zeros(12), [1.0] * 12, [1.0] * 12)
    assert sim.check_command() is None
    target = getattr(sim.command, field)
    if isinstance(target, int):
        setattr(sim.command, field, value)
    else:
        target[5] = value
    assert sim.check_command() == why


def test_stiff_hold_stands_stably(sim):
    """kp 3000, kd 60 at 1 ms: stable because implicitfast integrates the kd term implicitly."""
    z0 = sim.sample.pelvis_position[2]
    set_command(sim, wire.CommandMode.HOLD, np.zeros(12), np.zeros(12), [3000.0] * 12, [60.0] * 12)
    sim.apply_command(0)
    for _ in range(2000):
        sim.step()
    s = sim.sample
    assert s.pelvis_position[2] == pytest.approx(z0, abs=0.005)
    assert max(abs(v) for v in s.qd) < 1e-3
    assert abs(s.pelvis_orientation[0]) == pytest.approx(1.0, abs=1e-4)
    # Standing still, the accelerometer reads +g upwards in the pelvis frame.
    np.testing.assert_allclose(s.imu_acceleration, [0, 0, 9.81], atol=0.01)
    assert sum(s.foot_force) == pytest.approx(sim.weight, rel=0.02)


@pytest.mark.parametrize("mode", [wire.CommandMode.ACTIVE, wire.CommandMode.HOLD])
def test_the_hold_keeps_the_last_positions_then_fades_into_damping(sim, mode):
    # flat.toml's hold: the positions for 1 s, then a 0.5 s fade into kd 20.
    hold = sim.setup.config.damping_hold
    assert (hold.position_time, hold.fade_time, hold.kd) == (1.0, 0.5, 20.0)
    q_des = np.array(sim.sample.q) + 0.01
    kp, kd = np.linspace(100, 1200, 12), np.linspace(1, 12, 12)
    set_command(sim, mode, q_des, np.full(12, 5.0), kp, kd, seq=3)
    sim.apply_command(3)
    sim.step()
    sim.begin_hold()
    assert sim.sample.applied_cmd_seq == NEVER
    for k in range(2001):
        q, qd = np.array(sim.sample.q), np.array(sim.sample.qd)
        sim.hold_step()
        sim.step()
        if k in (0, 999, 1000, 1250, 1499, 1500, 2000):
            x = min(max((k - 1000) / 500, 0.0), 1.0)
            # No velocity feed-forward: a position hold, whatever the last command's mode.
            expected = (1 - x) * (kp * (q_des - q) - kd * qd) - x * 20.0 * qd
            expected = np.clip(expected, -limits(sim), limits(sim))
            np.testing.assert_allclose(sim.sample.tau, expected, rtol=1e-9, atol=1e-9)
