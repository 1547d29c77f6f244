"""Where the wire's values live in a compiled model: the built-in biped's or a user's.

The sim host reads joint angles, rates and torques, the pelvis state and the sensors through
these addresses and names, and drives the first twelve actuators (the legs, wire order) with the
servo law, so the same :class:`.plant.Simulation` steps either model.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .. import wire
from . import model as mdl


@dataclass(frozen=True)
class Wiring:
    """Addresses and names of what the sample and the servo use in one compiled model."""

    qpos: np.ndarray  # the twelve leg joints' qpos addresses, wire order
    dof: np.ndarray  # ... and their dof addresses
    free_qpos: int  # the pelvis free joint's qpos address (7 values)
    free_dof: int  # ... and dof address (6 values)
    pelvis: str  # the pelvis body
    sole_geoms: tuple[tuple[str, ...], tuple[str, ...]]  # per foot, the sole's box geoms
    frames: tuple[str, tuple[str, str]]  # the load cells' sole frames: ("geom" | "site", names)
    accel: str  # sensors: accelerometer, gyro (IMU at the pelvis origin), ...
    gyro: str
    touch: tuple[str, str]  # ... per foot the sole's normal force, ...
    contacts: tuple[str, str]  # ... and its contacts (the load cells' input)
    held_qpos: np.ndarray  # qpos addresses of the joints held at a posture (arms, head)
    held_posture: np.ndarray  # their postures (rad)


def builtin(model: mujoco.MjModel) -> Wiring:
    """The built-in biped's wiring (:mod:`.model`): joints in wire order after the free joint."""
    qpos = np.array([model.jnt_qposadr[model.joint(n).id] for n in wire.JOINT_NAMES], np.intp)
    dof = np.array([model.jnt_dofadr[model.joint(n).id] for n in wire.JOINT_NAMES], np.intp)
    return Wiring(
        qpos=qpos,
        dof=dof,
        free_qpos=0,
        free_dof=0,
        pelvis="pelvis",
        sole_geoms=((mdl.FOOT_GEOMS[0],), (mdl.FOOT_GEOMS[1],)),
        frames=("geom", mdl.FOOT_GEOMS),
        accel=mdl.ACCEL_SENSOR,
        gyro=mdl.GYRO_SENSOR,
        touch=mdl.TOUCH_SENSORS,
        contacts=mdl.CONTACT_SENSORS,
        held_qpos=np.zeros(0, np.intp),
        held_posture=np.zeros(0),
    )
