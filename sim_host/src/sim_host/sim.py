"""The simulated robot and the sim host's stepping loops.

:class:`Simulation` is the robot as its hardware interface would present it: the MuJoCo model
built from robot.toml, the joint servo law applied from a command, one 1 ms physics step at a
time, and the sensor sample filled after each step. :class:`SimHost` runs it against a
controller over iceoryx2, in lockstep or realtime pacing, with the damping hold when commands
stop. :func:`run_echo` and :func:`run_sim_alone` are the benchmark modes.

Lockstep protocol (the Rust controller implements the other half):

1. publish sensor sample ``seq = k`` (0 is the initial state);
2. wait for the command with ``seq == k`` (older ones are discarded), republishing sample k
   every 10 ms of wall time so that a late-joining or restarted controller gets it;
3. apply it, step once (1 ms), publish ``seq = k + 1``.

If the awaited command does not come within ``pacing.command_timeout`` of wall time, the
joints go into the damping hold and the sim keeps stepping at realtime pace until a command
answers the latest published sample; then lockstep resumes. In realtime mode the sim steps at
1 kHz by the wall clock with zero-order hold of the latest command, and goes into the hold when
no new command has come for ``command_timeout``. Before the first command the sim does not step.
"""

from __future__ import annotations

import ctypes
import gc
import logging
import math
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from . import model as mdl
from . import wire
from .config import TIMESTEP, Setup
from .contact import NEVER, TouchdownDetector
from .disturbance import Pushes
from .sole import SoleLoadCells

log = logging.getLogger("sim_host")

GRAVITY = 9.81
#: Republish the awaited sample this often while waiting for its command (s, wall).
REPUBLISH_INTERVAL = 0.010
#: Poll ``receive()`` in a tight loop for at most this long before sleeping (s).
SPIN = 100e-6
#: Sleep this long between polls once the spin is over (s); the kernel adds its timer slack.
POLL_SLEEP = 50e-6
#: With the controller's wake-ups (lockstep), block this long at most per wait before looking
#: at the deadline, the stop flag and the republish timer again (s; the kernel may round it up
#: to a few ms).
WAKE_WAIT = 1e-3
#: In realtime pacing, sleep until this long before the deadline, then spin to it (s).
SPIN_MARGIN = 100e-6
#: Gains of the stand-in PD hold of ``--sim-alone`` (those of the prototype that walked).
STANDIN_KP = 3000.0
STANDIN_KD = 60.0

# Float64 slots of SensorSample (it is 62 eight-byte words; wire.RUST_LAYOUT gives the bytes).
_F = {name: off // 8 for name, off in wire.RUST_LAYOUT["SensorSample"][3].items()}
# Float64 slots of CommandSample's four joint arrays: q_des, qd_des, kp, kd (48 words).
_CMD_ARRAYS = wire.RUST_LAYOUT["CommandSample"][3]["q_des"] // 8
_TIME = _F["time"]


class Accepted:
    """Outcomes of checking a received command."""

    OK = 0
    REJECTED = 1


@dataclass
class Counters:
    """What the exit summary reports."""

    steps: int = 0
    holds: int = 0
    rejected: int = 0
    stale: int = 0
    missed_slots: int = 0
    republished: int = 0
    t_physics: float = 0.0  # wall time in mj_step
    t_host: float = 0.0  # wall time in the sim host's own work per step (fill, publish, apply)
    t_wait: float = 0.0  # wall time waiting for the controller or the clock
    reject_reasons: dict[str, int] = field(default_factory=dict)


class Simulation:
    """The robot: model, data, servo law, contact detection and the sensor sample."""

    def __init__(self, setup: Setup) -> None:
        cfg = setup.config
        self.setup = setup
        self.model = mdl.compile_model(setup.robot, cfg.terrain, cfg.physics, cfg.payload)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        total = float(m.body_subtreemass[m.body("pelvis").id])
        #: The payload's mass (kg), 0 without one.
        self.payload_mass = 0.0 if cfg.payload is None else float(m.body(mdl.PAYLOAD_BODY).mass[0])
        #: The robot's own mass and weight, without the payload: the contact thresholds are
        #: fractions of this weight, as a robot's contact sensing is set up for the robot.
        self.mass = total if cfg.payload is None else total - self.payload_mass
        self.weight = self.mass * GRAVITY
        self.hold_kd = cfg.damping_hold.kd

        # Index bookkeeping: the wire's joint order in qpos/qvel, checked rather than assumed.
        qadr = [int(m.jnt_qposadr[m.joint(n).id]) for n in wire.JOINT_NAMES]
        vadr = [int(m.jnt_dofadr[m.joint(n).id]) for n in wire.JOINT_NAMES]
        if qadr != list(range(7, 19)) or vadr != list(range(6, 18)):
            raise RuntimeError("the model's joints are not in wire order after the free joint")
        sadr = {
            n: int(m.sensor_adr[m.sensor(n).id])
            for n in (mdl.ACCEL_SENSOR, *mdl.TOUCH_SENSORS, mdl.GYRO_SENSOR)
        }
        acc, tl, tr = sadr[mdl.ACCEL_SENSOR], *(sadr[n] for n in mdl.TOUCH_SENSORS)
        if not (tl == acc + 3 and tr == tl + 1):
            raise RuntimeError("sensor order changed: accelerometer, left touch, right touch")

        # The sample and numpy views of it, made once. Each step copies six slices of MjData
        # into it, or (see _gather) one gather with the same effect.
        self.sample = wire.SensorSample()
        self.sample_addr = ctypes.addressof(self.sample)
        f = np.frombuffer(self.sample, dtype=np.float64)
        self._copies = (
            (f[_F["q"] : _F["q"] + 12], d.qpos[7:19]),
            (f[_F["pelvis_position"] : _F["pelvis_position"] + 7], d.qpos[0:7]),
            (f[_F["qd"] : _F["qd"] + 12], d.qvel[6:18]),
            # Free-joint qvel: linear velocity in the world frame, then angular velocity in the
            # pelvis frame, which is what the gyro at the pelvis origin reads at this state.
            (f[_F["pelvis_velocity"] : _F["pelvis_velocity"] + 6], d.qvel[0:6]),
            (f[_F["tau"] : _F["tau"] + 12], d.actuator_force),
            # Accelerometer and the two touch sensors, contiguous in sensordata and the sample.
            (f[_F["imu_acceleration"] : _F["imu_acceleration"] + 5], d.sensordata[acc : acc + 5]),
        )
        self._f = f
        self._sensordata = d.sensordata
        self._touch = (tl, tr)
        self._gather = self._make_gather()
        corners = f[_F["foot_corner_force"] : _F["foot_corner_force"] + 8].reshape(2, 4)
        self.load_cells = SoleLoadCells(m, d, mdl.FOOT_GEOMS, mdl.CONTACT_SENSORS, corners)
        self._load_cells = self.load_cells.update

        # Pushes on the pelvis: xfrc_applied is written only where a window opens or closes.
        pelvis = m.body("pelvis").id
        self.pushes = Pushes(
            cfg.pushes,
            d.xfrc_applied[pelvis],
            f[_F["disturbance_force"] : _F["disturbance_force"] + 3],
        )
        #: The next step at which a push window opens or closes (NO_EVENT if none).
        self._disturb_at = self.pushes.next_event

        # The servo: actuator force = ctrl − kp·q − kd·qd (unit gain, affine bias).
        self._ctrl = d.ctrl
        self._bias = m.actuator_biasprm[:, 1:3]  # columns (−kp, −kd), one row per joint
        self._tmp = np.zeros((2, 12))
        self._gains_set: bytes | None = None  # the kp, kd bytes now in actuator_biasprm

        # The command buffer every received command is copied into.
        self.command = wire.CommandSample()
        self.command_addr = ctypes.addressof(self.command)
        c = np.frombuffer(self.command, dtype=np.float64)[_CMD_ARRAYS : _CMD_ARRAYS + 48]
        self._cmd_flat = c
        self._gains_at = self.command_addr + wire.RUST_LAYOUT["CommandSample"][3]["kp"]
        c4 = c.reshape(4, 12)
        self._cmd_q, self._cmd_qd = c4[0], c4[1]
        self._cmd_gains = c4[2:4]  # kp, kd
        self._cmd_gains_t = c4[2:4].T
        self._cmd_setpoints = c4[0:2]
        self._cmd_kd = c4[3]

        ct = cfg.contact
        self.touchdowns = TouchdownDetector(
            ct.threshold * self.weight, ct.release * self.weight, ct.debounce
        )
        self._td_update = self.touchdowns.update
        self.status = 0
        self.reset()

    # ---- state -----------------------------------------------------------------------------

    def reset(self) -> None:
        """Put the robot in its initial pose (at rest) and fill sample 0."""
        m, d = self.model, self.data
        ini = self.setup.config.initial
        mujoco.mj_resetData(m, d)
        d.qpos[0:7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        d.qpos[7:19] = ini.q
        mujoco.mj_kinematics(m, d)
        lowest = [self._lowest_sole_point(g) for g in mdl.FOOT_GEOMS]
        ground = self.setup.config.terrain.height_at(0.0)
        height = ini.height if ini.height is not None else ground - min(lowest)
        d.qpos[2] = height
        self.servo_damp(0.0)
        mujoco.mj_forward(m, d)  # includes mj_step1's stages: the first advance() can follow
        on_ground = [abs(z + height - ground) < 1e-3 for z in lowest]
        self.touchdowns.reset(on_ground)
        self.pushes.reset()
        self._disturb_at = self.pushes.next_event
        self.seq = 0
        s = self.sample
        s.applied_cmd_seq = NEVER
        s.schema_version = wire.SCHEMA_VERSION
        for foot in (0, 1):
            self._publish_contact(foot)
        self.fill()

    def _make_gather(self) -> tuple[Callable[..., np.ndarray], np.ndarray, np.ndarray] | None:
        """One ``np.take`` that does all six copies of :meth:`fill`, or None.

        MjData carves qpos (first), qvel, sensordata and actuator_force out of one buffer of
        ``nbuffer`` bytes allocated for the data's lifetime, so a flat view from qpos to the
        end of the last of them lets a single gather with fixed indices fill the sample's
        contiguous block from ``q`` to ``foot_force``: about a microsecond less per step than
        six slice copies. Built only if the arrays are where that assumes (inside the buffer,
        8-byte aligned); the slice copies are used otherwise.
        """
        base = self.data.qpos.ctypes.data
        first = self._copies[0][0].ctypes.data
        idx = np.empty(sum(dst.size for dst, _ in self._copies), dtype=np.intp)
        end = 0
        for dst, src in self._copies:
            off = src.ctypes.data - base
            if off < 0 or off % 8 or src.strides != (8,) or dst.strides != (8,):
                return None
            at = (dst.ctypes.data - first) // 8
            if not 0 <= at <= idx.size - dst.size:
                return None
            idx[at : at + dst.size] = off // 8 + np.arange(src.size)
            end = max(end, off + src.nbytes)
        block = self._f[_F["q"] : _F["q"] + idx.size]
        if block.ctypes.data != first or _F["foot_force"] + 2 != _F["q"] + idx.size:
            return None
        if end > self.data.nbuffer:
            return None  # not all in MjData's main buffer: never read beyond it
        arena = np.ctypeslib.as_array((ctypes.c_double * (end // 8)).from_address(base))
        return arena.take, idx, block

    def _lowest_sole_point(self, geom: str) -> float:
        d = self.data
        g = self.model.geom(geom)
        half = self.model.geom_size[g.id]
        xmat = d.geom_xmat[g.id].reshape(3, 3)
        corners = np.array([[sx, sy, -1.0] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]) * half
        return float(np.min(d.geom_xpos[g.id][2] + corners @ xmat[2]))

    def fill(self) -> None:
        """Copy the state after a step into the sample (seq, forces, contacts, status)."""
        if self._gather is not None:
            take, idx, block = self._gather
            take(idx, out=block, mode="clip")  # the method: np.take() adds ~0.7 µs of dispatch
        else:
            for dst, src in self._copies:
                dst[...] = src
        s = self.sample
        seq = self.seq
        s.seq = seq
        self._f[_TIME] = self.data.time
        sd = self._sensordata
        update = self._td_update
        tl, tr = self._touch
        if update(0, sd[tl], seq):
            self._contact_changed(0)
        if update(1, sd[tr], seq):
            self._contact_changed(1)
        self._load_cells()
        s.status = self.status

    def _contact_changed(self, foot: int) -> None:
        """A touchdown or lift-off in this sample: into the sample, and to phased pushes."""
        self._publish_contact(foot)
        td = self.touchdowns
        if td.contact[foot] and td.touchdown_seq[foot] == self.seq:
            self.pushes.touchdown(foot, self.seq)
            self._disturb_at = self.pushes.next_event

    def _publish_contact(self, foot: int) -> None:
        td, s = self.touchdowns, self.sample
        s.foot_contact[foot] = td.contact[foot]
        s.touchdown_count[foot] = td.count[foot]
        s.touchdown_seq[foot] = td.touchdown_seq[foot]

    # ---- the servo law ---------------------------------------------------------------------

    def check_command(self) -> str | None:
        """Why the command in the buffer cannot be applied, or None if it can."""
        c = self.command
        if c.schema_version != wire.SCHEMA_VERSION:
            return "schema_version"
        if c.mode > wire.CommandMode.HOLD:
            return "mode"
        # One pass over all 48 values: a NaN or an infinity (or a value beyond 1e154) makes the
        # dot product non-finite.
        if not math.isfinite(self._cmd_flat.dot(self._cmd_flat)):
            return "non-finite"
        return None

    def apply_command(self, cmd_seq: int) -> None:
        """Set the servo law from the (checked) command in the buffer."""
        mode = self.command.mode
        if mode == wire.CommandMode.DAMP:  # torque = −kd·qd
            self._ctrl[:] = 0.0
            self._bias[:, 0] = 0.0
            np.negative(self._cmd_kd, out=self._bias[:, 1])
            self._gains_set = None
        else:
            if mode == wire.CommandMode.ACTIVE:  # ctrl = kp·q_des + kd·qd_des
                np.multiply(self._cmd_gains, self._cmd_setpoints, out=self._tmp)
                np.add(self._tmp[0], self._tmp[1], out=self._ctrl)
            else:  # HOLD: ctrl = kp·q_des
                np.multiply(self._cmd_gains[0], self._cmd_q, out=self._ctrl)
            # bias = (−kp, −kd), rewritten only when the gains change (they rarely do).
            gains = ctypes.string_at(self._gains_at, 192)
            if gains != self._gains_set:
                np.negative(self._cmd_gains_t, out=self._bias)
                self._gains_set = gains
        self.sample.applied_cmd_seq = cmd_seq

    def servo_damp(self, kd: float) -> None:
        """The sim's own damping hold: torque = −kd·qd, no position term."""
        self._ctrl[:] = 0.0
        self._bias[:, 0] = 0.0
        self._bias[:, 1] = -kd
        self._gains_set = None
        self.sample.applied_cmd_seq = NEVER

    def servo_hold(self, q: np.ndarray, kp: float, kd: float) -> None:
        """A PD hold of pose q with the same gains on every joint (stand-in commands, tests)."""
        self._ctrl[:] = kp * np.asarray(q)
        self._bias[:, 0] = -kp
        self._bias[:, 1] = -kd
        self._gains_set = None

    # ---- stepping --------------------------------------------------------------------------

    # A physics step is split the way MuJoCo allows (mj_step = mj_step1 + mj_step2, bit for
    # bit): mj_step1 does the position and velocity stages (kinematics, collisions, constraint
    # set-up, inertia), which do not depend on the command; mj_step2 the actuation, the
    # constraint solve and the integration. The sim host runs mj_step1 for state k+1 right
    # after publishing sample k+1, while the controller computes its answer, so about half of
    # the physics overlaps the controller's tick instead of adding to it.

    def advance(self) -> None:
        """Finish the physics step from the prepared state with the servo now set (mj_step2).

        Call :meth:`fill` after it for the new sample, then :meth:`prepare` for the next step.
        Where a push window opens or closes, the pelvis's applied force changes first (it acts
        in mj_step2's acceleration stage).
        """
        if self.seq == self._disturb_at:
            self.pushes.at_step(self.seq)
            self._disturb_at = self.pushes.next_event
        mujoco.mj_step2(self.model, self.data)
        self.seq += 1

    def prepare(self) -> None:
        """The command-independent first half of the next step (mj_step1) for the current
        state. Also call it after changing qpos or qvel directly."""
        mujoco.mj_step1(self.model, self.data)

    def step(self) -> None:
        """One whole physics step (same result as mj_step), the new sample, and the next
        step's first half."""
        self.advance()
        self.fill()
        self.prepare()


def install_stop_handlers() -> Callable[[], bool]:
    """SIGTERM and SIGINT ask the loop to stop (the sim host exits 0 after releasing its ports)."""
    flag = {"stop": False}

    def handler(signum: int, _frame: object) -> None:
        if not flag["stop"]:
            log.info("%s: stopping", signal.Signals(signum).name)
        flag["stop"] = True

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return lambda: flag["stop"]


class NoControllerError(Exception):
    """No command arrived within connect_timeout."""


class SimHost:
    """The stepping loop against a controller, over a :class:`sim_host.ipc.Link`."""

    def __init__(
        self,
        sim: Simulation,
        link: object,
        *,
        realtime: bool,
        duration: float | None = None,
        stop: Callable[[], bool] = lambda: False,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        viewer: object | None = None,
    ) -> None:
        pacing = sim.setup.config.pacing
        self.sim = sim
        self.link = link
        self.realtime = realtime
        self.timeout = pacing.command_timeout
        self.connect_timeout = pacing.connect_timeout
        self.max_steps = None if duration is None else round(duration / TIMESTEP)
        self.stop = stop
        self.clock = clock
        self.sleep = sleep
        self.viewer = viewer
        self.n = Counters()
        self.wall = 0.0
        self._last_reject_log = -math.inf
        self._rejects_since_log = 0
        self._next_view = 0.0
        self._hold_since = 0.0

    # ---- commands --------------------------------------------------------------------------

    def _reject(self, why: str) -> None:
        n = self.n
        n.rejected += 1
        n.reject_reasons[why] = n.reject_reasons.get(why, 0) + 1
        self._rejects_since_log += 1
        now = self.clock()
        if now - self._last_reject_log >= 1.0:
            c = self.sim.command
            log.warning(
                "rejected %d command(s) (last: seq %d, %s); keeping the previous command",
                self._rejects_since_log,
                c.seq,
                why,
            )
            self._last_reject_log = now
            self._rejects_since_log = 0

    def _take(self, seq: int | None) -> int | None:
        """Check the command just received; None if it is not the one awaited (seq) or stale."""
        c = self.sim.command
        if seq is not None and c.seq != seq:
            self.n.stale += 1
            return None
        why = self.sim.check_command()
        if why is not None:
            self._reject(why)
            return Accepted.REJECTED
        return Accepted.OK

    def _publish(self) -> None:
        self.link.publish(self.sim.sample_addr)

    def _await(self, seq: int, deadline: float, spin: float = SPIN) -> int | None:
        """Wait for the command answering ``seq`` until ``deadline`` (wall): poll for ``spin``
        seconds, then between short sleeps; republish the sample every 10 ms while waiting.
        Returns the outcome (Accepted.*) or None on timeout or stop."""
        receive = self.link.receive_into
        addr = self.sim.command_addr
        clock = self.clock
        wakes = self.link.peer_notifies()
        now = clock()
        spin_end = now + (0.0 if wakes else spin)
        next_republish = now + REPUBLISH_INTERVAL
        while True:
            while receive(addr):
                r = self._take(seq)
                if r is not None:
                    return r
            now = clock()
            if now >= deadline or self.stop():
                return None
            if now >= next_republish:
                self._publish()
                self.n.republished += 1
                next_republish = now + REPUBLISH_INTERVAL
            if wakes:
                self.link.wait(min(WAKE_WAIT, max(deadline - now, 0.0)))
            elif now >= spin_end:
                self.sleep(POLL_SLEEP)

    def _drain(self) -> bool:
        """Apply every valid command waiting (realtime: the newest wins); True if any."""
        sim = self.sim
        fresh = False
        while self.link.receive_into(sim.command_addr):
            if self._take(None) == Accepted.OK:
                sim.apply_command(sim.command.seq)
                fresh = True
        return fresh

    # ---- the damping hold ------------------------------------------------------------------

    def _enter_hold(self, since: float) -> None:
        sim = self.sim
        sim.servo_damp(sim.hold_kd)
        sim.status |= wire.SensorStatus.DAMPING_HOLD | wire.SensorStatus.REALTIME
        self.n.holds += 1
        self._hold_since = since
        log.warning(
            "no command for %.0f ms: damping hold (kd %g N·m·s/rad)",
            self.timeout * 1e3,
            sim.hold_kd,
        )

    def _exit_hold(self) -> None:
        sim = self.sim
        sim.status &= ~wire.SensorStatus.DAMPING_HOLD
        if not self.realtime:
            sim.status &= ~wire.SensorStatus.REALTIME
        log.info(
            "commands resumed after %.0f ms: damping hold released",
            (self.clock() - self._hold_since) * 1e3,
        )

    # ---- loops -----------------------------------------------------------------------------

    def _done(self) -> bool:
        return self.stop() or (self.max_steps is not None and self.n.steps >= self.max_steps)

    def _step(self) -> None:
        sim, clock = self.sim, self.clock
        t0 = clock()
        sim.advance()
        t1 = clock()
        sim.fill()
        self._publish()
        t2 = clock()
        sim.prepare()
        t3 = clock()
        self.n.steps += 1
        self.n.t_physics += (t1 - t0) + (t3 - t2)
        self.n.t_host += t2 - t1
        if self.viewer is not None:
            self._view(t1)

    def _view(self, now: float) -> None:
        """Refresh the viewer at about 60 Hz of wall time."""
        if now >= self._next_view:
            self.viewer.sync()
            self._next_view = now + 1 / 60

    def _wait_first(self) -> None:
        """Publish sample 0 and wait, without stepping, for the first valid command."""
        start = self.clock()
        deadline = start + self.connect_timeout
        self._publish()
        log.info(
            "waiting for the controller (sample 0 published; up to %g s)", self.connect_timeout
        )
        if self.realtime:
            ok = self._wait_first_realtime(deadline)
        else:
            while (r := self._await(0, deadline)) == Accepted.REJECTED:
                pass
            ok = r == Accepted.OK
            if ok:
                self.sim.apply_command(0)
        if not ok and not self.stop():
            raise NoControllerError(
                f"no command from a controller within {self.connect_timeout:g} s "
                f"(on {self.link.in_name}); giving up"
            )
        if ok:
            log.info("controller connected after %.3f s", self.clock() - start)

    def _wait_first_realtime(self, deadline: float) -> bool:
        """Realtime: any valid command starts the run, whatever sample it answers."""
        clock = self.clock
        next_republish = clock() + REPUBLISH_INTERVAL
        while not self.stop():
            if self._drain():
                return True
            now = clock()
            if now >= deadline:
                return False
            if now >= next_republish:
                self._publish()
                self.n.republished += 1
                next_republish = now + REPUBLISH_INTERVAL
            self.sleep(POLL_SLEEP)
        return False

    def run(self) -> Counters:
        """Run until the duration is reached or a stop is asked; raises NoControllerError."""
        sim = self.sim
        if self.realtime:
            sim.status |= wire.SensorStatus.REALTIME
            sim.sample.status = sim.status
        gc_was = gc.isenabled()
        gc.disable()  # the loop makes no cycles; a collection would be a millisecond stall
        t0 = self.clock()
        try:
            self._wait_first()
            t0 = self.clock()
            if not self.stop():
                (self._realtime_loop if self.realtime else self._lockstep_loop)()
        finally:
            self.wall = self.clock() - t0
            if gc_was:
                gc.enable()
        return self.n

    def _lockstep_loop(self) -> None:
        """Step, publish, wait for the answer, apply: the hot path of the HIL benchmarks.

        The usual case, the answer arriving while we spin, runs on local names and local
        counters only (each attribute access saved is ~50 ns of a per-step budget of a few µs;
        the sim host's own time is what remains of the wall time after physics and waiting);
        anything else (a stale or refused command, a late controller, a stop) goes through
        :meth:`_await`.
        """
        sim, n = self.sim, self.n
        clock, stop, timeout = self.clock, self.stop, self.timeout
        advance, fill, prepare = sim.advance, sim.fill, sim.prepare
        check, apply = sim.check_command, sim.apply_command
        publish, receive = self.link.publish, self.link.receive_into
        sample_addr, cmd_addr, cmd = sim.sample_addr, sim.command_addr, sim.command
        viewer = self.viewer
        ok = Accepted.OK
        # A controller that sends wake-ups (the Rust one's LockstepWake) is waited for in the
        # kernel, not spun for: the two processes then take turns on one core.
        spin = 0.0 if self.link.peer_notifies() else SPIN
        left = -1 if self.max_steps is None else self.max_steps - n.steps
        steps = stale = 0
        t_physics = t_wait = 0.0
        t_start = clock()
        try:
            while left != 0 and not stop():
                left -= 1
                t0 = clock()
                advance()
                t1 = clock()
                fill()
                publish(sample_addr)
                t2 = clock()
                prepare()  # overlaps the controller's tick
                t3 = clock()
                steps += 1
                seq = sim.seq
                if viewer is not None:
                    self._view(t1)
                t_physics += (t1 - t0) + (t3 - t2)
                spin_end = t3 + spin
                while True:
                    if receive(cmd_addr):
                        if cmd.seq == seq:
                            why = check()
                            if why is None:
                                r = ok
                            else:
                                self._reject(why)
                                r = Accepted.REJECTED
                            break
                        stale += 1
                    elif clock() >= spin_end:
                        r = self._await(seq, t2 + timeout, spin=0.0)
                        break
                t_wait += clock() - t3
                if r == ok:
                    apply(seq)
                elif r is None:
                    if stop():
                        return
                    self._flush(steps, stale, t_physics, t_wait, clock() - t_start)
                    steps = stale = 0
                    t_physics = t_wait = 0.0
                    self._hold_lockstep(t2)
                    left = -1 if self.max_steps is None else self.max_steps - n.steps
                    t_start = clock()
        finally:
            self._flush(steps, stale, t_physics, t_wait, clock() - t_start)

    def _flush(self, steps: int, stale: int, t_physics: float, t_wait: float, wall: float) -> None:
        """Add a stretch of the fast loop's local counters to the run's."""
        n = self.n
        n.steps += steps
        n.stale += stale
        n.t_physics += t_physics
        n.t_wait += t_wait
        n.t_host += wall - t_physics - t_wait

    def _hold_lockstep(self, since: float) -> None:
        """Damping hold at realtime pace until a command answers the latest sample."""
        self._enter_hold(since)
        clock = self.clock
        deadline = clock()
        while not self._done():
            self._step()
            deadline = self._next_slot(deadline)
            r = self._await(self.sim.seq, deadline)
            if r == Accepted.OK:
                self._exit_hold()
                self.sim.apply_command(self.sim.seq)
                return
            if r is None:
                self._sleep_until(deadline)

    def _next_slot(self, deadline: float) -> float:
        """The next 1 ms slot after ``deadline``; skipped slots (no catch-up) are counted."""
        deadline += TIMESTEP
        late = self.clock() - deadline
        if late > 0:
            missed = math.ceil(late / TIMESTEP)
            self.n.missed_slots += missed
            deadline += missed * TIMESTEP
        return deadline

    def _sleep_until(self, deadline: float) -> None:
        clock = self.clock
        t = clock()
        remaining = deadline - t
        if remaining > SPIN_MARGIN:
            self.sleep(remaining - SPIN_MARGIN)
        while clock() < deadline:
            pass
        self.n.t_wait += clock() - t

    def _realtime_loop(self) -> None:
        clock = self.clock
        last_fresh = clock()
        hold = False
        deadline = clock()
        while not self._done():
            t = clock()
            if self._drain():
                last_fresh = t
                if hold:
                    hold = False
                    self._exit_hold()
            elif not hold and t - last_fresh > self.timeout:
                hold = True
                self._enter_hold(last_fresh)
            self.n.t_host += clock() - t
            self._step()
            deadline = self._next_slot(deadline)
            self._sleep_until(deadline)

    def summary(self) -> str:
        n = self.n
        sim_time = n.steps * TIMESTEP
        rtf = sim_time / self.wall if self.wall > 0 else float("nan")
        per = 1e6 / n.steps if n.steps else float("nan")
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(n.reject_reasons.items()))
        return (
            f"{n.steps} steps, {sim_time:.3f} s simulated in {self.wall:.3f} s wall "
            f"(real-time factor {rtf:.2f}); holds {n.holds}, rejected commands {n.rejected}"
            f"{f' ({reasons})' if reasons else ''}, stale commands {n.stale}, "
            f"missed slots {n.missed_slots}; per step: physics {n.t_physics * per:.1f} µs, "
            f"sim host {n.t_host * per:.1f} µs, waiting {n.t_wait * per:.1f} µs"
        )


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


def open_viewer(sim: Simulation) -> object | None:
    """The passive MuJoCo viewer, or None (with a warning) where there is no display."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        log.warning("--viewer: no display (DISPLAY is not set); running headless")
        return None
    try:
        import mujoco.viewer

        return mujoco.viewer.launch_passive(sim.model, sim.data)
    except Exception as e:  # noqa: BLE001 - any viewer failure falls back to headless
        log.warning("--viewer: cannot open the viewer (%s); running headless", e)
        return None
