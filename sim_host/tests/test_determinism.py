"""Same config and commands, same trajectory, bit for bit (the basis of lockstep determinism)."""

from __future__ import annotations

import math

from helpers import SIM_CONFIGS

from sim_host import wire
from sim_host.config import load_config
from sim_host.sim import Simulation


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
