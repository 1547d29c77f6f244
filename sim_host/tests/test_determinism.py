"""Same config and commands, same trajectory, bit for bit (the basis of lockstep determinism)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
from helpers import SIM_CONFIGS

from sim_host import wire
from sim_host.simulation.config import load_config
from sim_host.simulation.plant import Simulation


def run(steps: int = 600) -> list[bytes]:
    sim = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    c = sim.command
    c.mode, c.schema_version = wire.CommandMode.ACTIVE, wire.SCHEMA_VERSION
    out = [bytes(sim.sample)]
    for k in range(steps):
        bend = 0.3 * (1 - math.cos(min(k, 300) / 300 * math.pi)) / 2
        for leg in (0, 6):
            c.q_des[leg + 2], c.q_des[leg + 3], c.q_des[leg + 4] = -bend, 2 * bend, -bend
        for i in range(12):
            c.kp[i], c.kd[i] = 3000.0, 60.0
        c.seq = k
        assert sim.check_command() is None
        sim.apply_command(k)
        sim.step()
        out.append(bytes(sim.sample))
    return out


def test_two_runs_are_bit_identical():
    a, b = run(), run()
    assert a == b
    assert len(set(a)) == len(a)  # and the state did change every step


def test_reset_restores_sample_zero():
    sim = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    first = bytes(sim.sample)
    sim.servo_damp(5.0)
    for _ in range(50):
        sim.step()
    sim.reset()
    assert bytes(sim.sample) == first


def test_fast_gather_fills_the_same_sample_as_slice_copies():
    sim = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    assert sim._gather is not None  # the fast path is in use on this MuJoCo
    sim.servo_damp(2.0)
    for _ in range(3):
        for _ in range(40):
            sim.step()
        fast = bytes(sim.sample)
        gather, sim._gather = sim._gather, None
        sim.fill()  # the same state again, by the six slice copies
        slow = bytes(sim.sample)
        sim._gather = gather
        f, s = wire.SensorSample.from_buffer_copy(fast), wire.SensorSample.from_buffer_copy(slow)
        for name in (
            "q",
            "qd",
            "tau",
            "pelvis_position",
            "pelvis_orientation",
            "pelvis_velocity",
            "imu_angular_velocity",
            "imu_acceleration",
            "foot_force",
        ):
            assert list(getattr(f, name)) == list(getattr(s, name)), name
        assert any(v != 0.0 for v in f.qd)


def test_split_step_equals_mj_step_bit_for_bit():
    """advance() + prepare() (mj_step2, mj_step1) is exactly MuJoCo's mj_step."""
    a = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    b = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    for sim in (a, b):
        sim.servo_hold(np.zeros(12), 3000.0, 60.0)
    for k in range(1500):
        q = np.full(12, 0.05 * math.sin(k * 0.01))
        for sim in (a, b):
            sim.servo_hold(q, 3000.0, 60.0)
        mujoco.mj_step(a.model, a.data)
        b.step()
    assert a.data.ncon > 0  # standing on its feet: contacts were part of it
    assert np.array_equal(a.data.qpos, b.data.qpos)
    assert np.array_equal(a.data.qvel, b.data.qvel)
    assert np.array_equal(a.data.actuator_force, b.data.actuator_force)
