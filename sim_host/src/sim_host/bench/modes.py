"""The sim host's benchmark modes: the IPC path without physics, the physics without IPC.

:func:`run_echo` (``python -m sim_host --echo``) answers each command at once with a sensor
sample of its seq; :func:`run_sim_alone` (``--sim-alone``) steps the model with a stand-in PD
hold. ``benches/ipc.rs`` and ``benches/hil.py`` run them beside the controller's own figures.
"""

from __future__ import annotations

import ctypes
import gc
import time
from collections.abc import Callable

import mujoco
import numpy as np

from .. import wire
from ..host.loop import POLL_SLEEP, SPIN, NoControllerError
from ..simulation.config import TIMESTEP
from ..simulation.contact import NEVER
from ..simulation.plant import Simulation

#: Gains of the stand-in PD hold of ``--sim-alone`` (those of the prototype that walked).
STANDIN_KP = 3000.0
STANDIN_KD = 60.0


def run_echo(
    link: object,
    *,
    max_echoes: int | None,
    connect_timeout: float,
    stop: Callable[[], bool] = lambda: False,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
) -> tuple[int, float]:
    """Benchmark mode: answer every CommandSample at once with a SensorSample of the same seq.

    Same IPC path as the simulation (receive_into, publish), no physics. Returns (echoes,
    wall time from the first echo). Raises NoControllerError if nothing arrives in connect_timeout.
    """
    cmd = wire.CommandSample()
    cmd_addr = ctypes.addressof(cmd)
    sample = wire.SensorSample()
    sample.schema_version = wire.SCHEMA_VERSION
    sample.applied_cmd_seq = NEVER
    sample_addr = ctypes.addressof(sample)
    receive, publish = link.receive_into, link.publish
    echoes = 0
    start = clock()
    t_first = None
    idle_since = start
    gc.disable()
    try:
        while not stop() and (max_echoes is None or echoes < max_echoes):
            if receive(cmd_addr):
                sample.seq = cmd.seq
                sample.applied_cmd_seq = cmd.seq
                publish(sample_addr)
                echoes += 1
                if t_first is None:
                    t_first = clock()
                idle_since = None
                continue
            now = clock()
            if idle_since is None:
                idle_since = now
            if t_first is None and now - start >= connect_timeout:
                raise NoControllerError(
                    f"no command within {connect_timeout:g} s (on {link.in_name}); giving up"
                )
            if now - idle_since >= SPIN:
                sleep(POLL_SLEEP)
    finally:
        gc.enable()
    return echoes, (clock() - t_first) if t_first is not None else 0.0


def run_sim_alone(sim: Simulation, duration: float) -> dict[str, float]:
    """Benchmark mode: step the model with a stand-in PD hold and no IPC.

    Runs the duration twice from the initial state: physics only (mj_step with the stand-in
    servo set once), then the sim host's whole per-step work without IPC (mj_step, contact
    detection and the sensor sample). Returns the steps and wall times.
    """
    steps = round(duration / TIMESTEP)
    q0 = np.array(sim.setup.config.initial.q)
    m, d = sim.model, sim.data
    out: dict[str, float] = {"steps": steps}
    gc.disable()
    try:
        sim.reset()
        sim.servo_hold(q0, STANDIN_KP, STANDIN_KD)
        step = mujoco.mj_step
        t = time.perf_counter()
        for _ in range(steps):
            step(m, d)
        out["physics_wall"] = time.perf_counter() - t
        out["pelvis_z"] = float(d.qpos[2])
        sim.reset()
        sim.servo_hold(q0, STANDIN_KP, STANDIN_KD)
        t = time.perf_counter()
        for _ in range(steps):
            sim.step()
        out["host_wall"] = time.perf_counter() - t
    finally:
        gc.enable()
    return out
