"""The simulated robot as its hardware interface presents it.

:class:`Simulation` is the MuJoCo model built from robot.toml, the joint servo law applied from a
command, one 1 ms physics step at a time, and the sensor sample (the wire's ``SensorSample``)
filled in place after each step. It knows nothing of the controller link or of pacing: the host
loop (:mod:`sim_host.host.loop`) and the benchmark modes (:mod:`sim_host.bench.modes`) drive it.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable

import mujoco
import numpy as np

from .. import wire
from . import model as mdl
from .config import TIMESTEP, Setup
from .contact import NEVER, TouchdownDetector
from .disturbance import Pushes
from .sole import SoleLoadCells
from .user_model import ImportedRobot, compile_user_model
from .wiring import Wiring
from .wiring import builtin as builtin_wiring

#: Standard gravity (m/s²): the robot's weight, against which the contact thresholds are set.
GRAVITY = 9.81

# Float64 slots of SensorSample (it is 62 eight-byte words; wire.RUST_LAYOUT gives the bytes).
_F = {name: off // 8 for name, off in wire.RUST_LAYOUT["SensorSample"][3].items()}
# Float64 slots of CommandSample's four joint arrays: q_des, qd_des, kp, kd (48 words).
_CMD_ARRAYS = wire.RUST_LAYOUT["CommandSample"][3]["q_des"] // 8
_TIME = _F["time"]


def plant_model(setup: Setup) -> tuple[mujoco.MjModel, Wiring]:
    """The compiled model of the setup's robot and its wiring: the parametric biped built from
    robot.toml, or the user's own MJCF for a robot file from ``dmpwalk robot import``."""
    cfg = setup.config
    if isinstance(setup.robot, ImportedRobot):
        return compile_user_model(setup.robot, cfg.terrain, cfg.physics, cfg.payload)
    model = mdl.compile_model(setup.robot, cfg.terrain, cfg.physics, cfg.payload)
    return model, builtin_wiring(model)


class Simulation:
    """The robot: model, data, servo law, contact detection and the sensor sample."""

    def __init__(self, setup: Setup) -> None:
        cfg = setup.config
        self.setup = setup
        self.model, w = plant_model(setup)
        self.wiring = w
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        total = float(m.body_subtreemass[m.body(w.pelvis).id])
        #: The payload's mass (kg), 0 without one.
        self.payload_mass = 0.0 if cfg.payload is None else float(m.body(mdl.PAYLOAD_BODY).mass[0])
        #: The robot's own mass and weight, without the payload: the contact thresholds are
        #: fractions of this weight, as a robot's contact sensing is set up for the robot.
        self.mass = total if cfg.payload is None else total - self.payload_mass
        self.weight = self.mass * GRAVITY
        hold = cfg.damping_hold
        self.hold_kd = hold.kd
        #: The hold's position stage and fade, in physics steps.
        self._hold_position_steps = round(hold.position_time / TIMESTEP)
        self._hold_fade_steps = round(hold.fade_time / TIMESTEP)

        sadr = {n: int(m.sensor_adr[m.sensor(n).id]) for n in (w.accel, *w.touch, w.gyro)}
        acc, tl, tr = sadr[w.accel], *(sadr[n] for n in w.touch)
        if not (tl == acc + 3 and tr == tl + 1):
            raise RuntimeError("sensor order changed: accelerometer, left touch, right touch")

        # The sample and numpy views of it, made once. Each step copies six gathers of MjData
        # into it (destination, source array, indices into it), or (see _gather) one gather
        # with the same effect.
        self.sample = wire.SensorSample()
        self.sample_addr = ctypes.addressof(self.sample)
        f = np.frombuffer(self.sample, dtype=np.float64)
        fq, fd = w.free_qpos, w.free_dof
        self._copies = (
            (f[_F["q"] : _F["q"] + 12], d.qpos, w.qpos),
            (f[_F["pelvis_position"] : _F["pelvis_position"] + 7], d.qpos, np.arange(fq, fq + 7)),
            (f[_F["qd"] : _F["qd"] + 12], d.qvel, w.dof),
            # Free-joint qvel: linear velocity in the world frame, then angular velocity in the
            # pelvis frame, which is what the gyro at the pelvis origin reads at this state.
            (f[_F["pelvis_velocity"] : _F["pelvis_velocity"] + 6], d.qvel, np.arange(fd, fd + 6)),
            (f[_F["tau"] : _F["tau"] + 12], d.actuator_force, np.arange(12)),
            # Accelerometer and the two touch sensors, contiguous in sensordata and the sample.
            (
                f[_F["imu_acceleration"] : _F["imu_acceleration"] + 5],
                d.sensordata,
                np.arange(acc, acc + 5),
            ),
        )
        self._f = f
        self._sensordata = d.sensordata
        self._touch = (tl, tr)
        self._gather = self._make_gather()
        corners = f[_F["foot_corner_force"] : _F["foot_corner_force"] + 8].reshape(2, 4)
        kind, frames = w.frames
        self.load_cells = SoleLoadCells(m, d, frames, w.contacts, corners, frame_kind=kind)
        self._load_cells = self.load_cells.update

        # Pushes on the pelvis: xfrc_applied is written only where a window opens or closes.
        pelvis = m.body(w.pelvis).id
        self.pushes = Pushes(
            cfg.pushes,
            d.xfrc_applied[pelvis],
            f[_F["disturbance_force"] : _F["disturbance_force"] + 3],
        )
        #: The next step at which a push window opens or closes (NO_EVENT if none).
        self._disturb_at = self.pushes.next_event

        # The servo: actuator force = ctrl − kp·q − kd·qd (unit gain, affine bias) on the first
        # twelve actuators, the legs in wire order (a user's model has hold PDs after them).
        self._ctrl = d.ctrl[:12]
        self._bias = m.actuator_biasprm[:12, 1:3]  # columns (−kp, −kd), one row per joint
        self._tmp = np.zeros((2, 12))
        #: The mode of the last applied command (its kp·q_des is in _tmp[0] when ACTIVE, in
        #: _ctrl when HOLD).
        self._applied_mode = wire.CommandMode.DAMP
        #: At the hold's start: the last command's kp·q_des, kp and kd; steps held so far.
        self._held = np.zeros((3, 12))
        self._hold_steps = 0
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
        w = self.wiring
        mujoco.mj_resetData(m, d)
        d.qpos[w.free_qpos : w.free_qpos + 7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        d.qpos[w.qpos] = ini.q
        d.qpos[w.held_qpos] = w.held_posture
        mujoco.mj_kinematics(m, d)
        lowest = [min(self._lowest_sole_point(g) for g in foot) for foot in w.sole_geoms]
        ground = self.setup.config.terrain.height_at(0.0)
        height = ini.height if ini.height is not None else ground - min(lowest)
        d.qpos[w.free_qpos + 2] = height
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
        idx = np.empty(sum(dst.size for dst, _, _ in self._copies), dtype=np.intp)
        end = 0
        for dst, src, at_src in self._copies:
            off = src.ctypes.data - base
            if off < 0 or off % 8 or src.strides != (8,) or dst.strides != (8,):
                return None
            at = (dst.ctypes.data - first) // 8
            if not 0 <= at <= idx.size - dst.size:
                return None
            idx[at : at + dst.size] = off // 8 + at_src
            end = max(end, off + 8 * (int(at_src.max()) + 1))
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
            for dst, src, at_src in self._copies:
                np.take(src, at_src, out=dst)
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
        self._applied_mode = mode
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
        """Pure damping, torque = −kd·qd, no position term (at reset; the last stage of the
        hold when commands stop, :meth:`hold_step`)."""
        self._applied_mode = wire.CommandMode.DAMP
        self._ctrl[:] = 0.0
        self._bias[:, 0] = 0.0
        self._bias[:, 1] = -kd
        self._gains_set = None
        self.sample.applied_cmd_seq = NEVER

    def begin_hold(self) -> None:
        """Commands stopped: the hold starts from the last applied command, its joint positions
        (kp·q_des, no velocity feed-forward) and its gains; :meth:`hold_step` sets each step's
        law."""
        h = self._held
        if self._applied_mode == wire.CommandMode.ACTIVE:
            h[0] = self._tmp[0]
        elif self._applied_mode == wire.CommandMode.HOLD:
            h[0] = self._ctrl
        else:  # a damping command holds no position
            h[0] = 0.0
        h[1] = -self._bias[:, 0]
        h[2] = -self._bias[:, 1]
        self._hold_steps = 0
        self.sample.applied_cmd_seq = NEVER

    def hold_step(self) -> None:
        """The hold's servo law for the next step: the held positions with the last command's
        gains for ``damping_hold.position_time``, then those gains faded linearly over
        ``fade_time`` into the damping ``kd`` (torque = −kd·qd), which stays."""
        k = self._hold_steps
        self._hold_steps = k + 1
        p, f = self._hold_position_steps, self._hold_fade_steps
        if k != 0 and not p <= k <= p + f:
            return  # the law of this stage is set
        x = min(max((k - p) / f, 0.0), 1.0) if f > 0 else float(k >= p)
        h = self._held
        keep = 1.0 - x
        np.multiply(h[0], keep, out=self._ctrl)
        np.multiply(h[1], -keep, out=self._bias[:, 0])
        np.multiply(h[2], -keep, out=self._bias[:, 1])
        self._bias[:, 1] -= x * self.hold_kd
        self._gains_set = None

    def servo_hold(self, q: np.ndarray, kp: float, kd: float) -> None:
        """A PD hold of pose q with the same gains on every joint (stand-in commands, tests)."""
        self._applied_mode = wire.CommandMode.HOLD  # kp·q in _ctrl, as a HOLD command leaves it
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
