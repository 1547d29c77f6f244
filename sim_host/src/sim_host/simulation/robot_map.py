"""A user's biped model and its map: which MJCF joints are the controller's twelve.

The map file (``map.toml``, written by the user next to their MJCF) names, per leg, the six hinge
joints in the wire's order (hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll), the sole
(its box geoms, or the foot body whose colliding boxes are the sole), the pelvis body, and the
posture of every other hinge joint (arms, head; unlisted ones are held at 0)::

    pelvis = "pelvis"
    [legs.left]
    joints = ["l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ankle_pitch", "l_ankle_roll"]
    soles = ["l_sole_heel", "l_sole_toe"]      # or: foot = "l_foot"
    [legs.right]
    ...
    [hold]
    l_shoulder_pitch = -0.2                    # rad

:func:`load_map` reads it strictly (unknown keys refused); :func:`resolve` checks it against the
compiled model: the names exist, each leg is six hinges in chain order (each joint's body the
previous one's or a descendant of it) below the pelvis, the soles are boxes fixed to the last
joint's body, the held joints are other hinges. Every failure is a :class:`ConfigError` naming the
file, the map field and the joint, body or geom, and what was expected. The geometry of the legs
(which axes are parallel, how far apart) is the controller's to judge.

The pelvis body's frame is the controller's pelvis frame: x forward, y left, z up, with the legs
hanging straight down at q = 0 (every hinge joint's qpos 0).
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from .strict_toml import ConfigError

#: The legs, in wire order.
SIDES = ("left", "right")
#: The joints of one leg, in wire order.
LEG_JOINTS = ("hip yaw", "hip roll", "hip pitch", "knee", "ankle pitch", "ankle roll")
#: The axis each leg joint turns about in the wire's convention (pelvis frame, x forward, y left,
#: z up, see robot.toml): a model joint whose axis points the other way has the wire angle
#: −1 × its own angle (the controller's ``sign``, computed by the same rule).
CANONICAL_AXES = ((0, 0, 1), (1, 0, 0), (0, 1, 0), (0, 1, 0), (0, 1, 0), (1, 0, 0))


def wire_sign(axis: np.ndarray, k: int) -> float:
    """+1 or −1: the wire angle of leg joint ``k`` (wire order) over the model's angle."""
    return -1.0 if float(np.dot(axis, CANONICAL_AXES[k])) < 0.0 else 1.0


_JOINT_TYPES = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
}


@dataclass(frozen=True)
class LegMap:
    """One leg of the map: six joint names, and the sole's geoms or the foot body."""

    joints: tuple[str, ...]
    soles: tuple[str, ...] | None
    foot: str | None


@dataclass(frozen=True)
class RobotMap:
    """A whole map file."""

    path: Path
    pelvis: str
    legs: dict[str, LegMap]
    hold: dict[str, float]


def _names(v: object, file: Path, field: str) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ConfigError(file, field, "expected an array of names (strings)")
    return tuple(v)


def _unknown(table: dict, allowed: tuple[str, ...], file: Path, where: str) -> None:
    for key in table:
        if key not in allowed:
            field = f"{where}.{key}" if where else key
            raise ConfigError(file, field, f"unknown key (allowed here: {', '.join(allowed)})")


def _leg(t: object, file: Path, where: str) -> LegMap:
    if not isinstance(t, dict):
        raise ConfigError(file, where, "expected a table with joints and soles (or foot)")
    _unknown(t, ("joints", "soles", "foot"), file, where)
    if "joints" not in t:
        raise ConfigError(file, f"{where}.joints", "missing: the leg's six joints")
    joints = _names(t["joints"], file, f"{where}.joints")
    if len(joints) != len(LEG_JOINTS):
        raise ConfigError(
            file,
            f"{where}.joints",
            f"{len(joints)} joints, expected {len(LEG_JOINTS)} ({', '.join(LEG_JOINTS)})",
        )
    if ("soles" in t) == ("foot" in t):
        raise ConfigError(
            file, where, "give exactly one of soles (the sole's box geoms) and foot (a body)"
        )
    soles = None
    if "soles" in t:
        soles = _names(t["soles"], file, f"{where}.soles")
        if not soles:
            raise ConfigError(file, f"{where}.soles", "empty; name at least one box geom")
    foot = t.get("foot")
    if foot is not None and not isinstance(foot, str):
        raise ConfigError(file, f"{where}.foot", "expected a body name (a string)")
    return LegMap(joints=joints, soles=soles, foot=foot)


def load_map(path: str | Path) -> RobotMap:
    """Read a map file strictly; raises ConfigError naming the file and the key."""
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(path, "", f"cannot read: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, "", f"not valid TOML: {e}") from None
    _unknown(table, ("pelvis", "legs", "hold"), path, "")
    pelvis = table.get("pelvis")
    if not isinstance(pelvis, str):
        raise ConfigError(path, "pelvis", "missing or not a string: the pelvis body's name")
    legs_t = table.get("legs")
    if not isinstance(legs_t, dict):
        raise ConfigError(path, "legs", "missing: tables [legs.left] and [legs.right]")
    _unknown(legs_t, SIDES, path, "legs")
    legs = {}
    for side in SIDES:
        if side not in legs_t:
            raise ConfigError(path, f"legs.{side}", "missing table")
        legs[side] = _leg(legs_t[side], path, f"legs.{side}")
    hold_t = table.get("hold", {})
    if not isinstance(hold_t, dict):
        raise ConfigError(path, "hold", "expected a table of joint = posture (rad)")
    hold = {}
    for name, v in hold_t.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(path, f"hold.{name}", "expected a finite number (rad)")
        hold[name] = float(v)
    return RobotMap(path=path, pelvis=pelvis, legs=legs, hold=hold)


# ---- the map against the model ---------------------------------------------------------------


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def compile_mjcf(path: Path) -> tuple[mujoco.MjSpec, mujoco.MjModel]:
    """The spec and the compiled model of an MJCF file; ConfigError if MuJoCo refuses it."""
    if not path.is_file():
        raise ConfigError(path, "", "file not found")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        return spec, spec.compile()
    except Exception as e:  # noqa: BLE001 - MuJoCo raises ValueError or its own error types
        why = " ".join(str(e).split())  # MuJoCo's messages span lines; ours is one
        raise ConfigError(path, "", f"MuJoCo cannot compile it: {why}") from None


@dataclass(frozen=True)
class Leg:
    """One leg resolved in a compiled model (ids)."""

    joints: tuple[int, ...]  # the six joint ids, wire order
    soles: tuple[int, ...]  # the sole's box geom ids
    sole_body: int  # the body holding all of them (the last joint's body or a welded child)


@dataclass(frozen=True)
class Structure:
    """The map resolved in a compiled model: ids, with the structure checked."""

    pelvis: int
    legs: tuple[Leg, Leg]  # left, right
    held: tuple[tuple[int, float], ...]  # (joint id, posture rad): every other hinge, model order


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    return int(mujoco.mj_name2id(model, obj, name))


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, obj, i) or f"#{i}"


def _below(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    """Whether ``body`` is ``ancestor`` or one of its descendants."""
    while True:
        if body == ancestor:
            return True
        if body == 0:
            return False
        body = int(model.body_parentid[body])


def _welded(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    """Whether ``body`` is ``ancestor`` or a descendant fixed to it (no joint between)."""
    while body != ancestor:
        if body == 0 or model.body_jntnum[body] > 0:
            return False
        body = int(model.body_parentid[body])
    return True


def resolve(model: mujoco.MjModel, rmap: RobotMap, mjcf: str | Path) -> Structure:
    """Check the map against the compiled model; the ids of everything it names."""
    f = rmap.path
    src = Path(mjcf).name
    body_name = lambda b: _name(model, mujoco.mjtObj.mjOBJ_BODY, b)  # noqa: E731
    pelvis = _id(model, mujoco.mjtObj.mjOBJ_BODY, rmap.pelvis)
    if pelvis < 0:
        raise ConfigError(f, "pelvis", f"body {rmap.pelvis!r} not found in {src}")
    used: dict[str, str] = {}
    legs = []
    for side in SIDES:
        leg = rmap.legs[side]
        ids: list[int] = []
        for i, name in enumerate(leg.joints):
            where = f"legs.{side}.joints[{i}]"
            j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ConfigError(f, where, f"joint {name!r} not found in {src}")
            if name in used:
                raise ConfigError(f, where, f"{name!r} is already {used[name]}")
            used[name] = where
            kind = _JOINT_TYPES.get(int(model.jnt_type[j]), "unknown")
            if kind != "hinge":
                raise ConfigError(
                    f, where, f"{name!r} is a {kind} joint; expected a hinge ({LEG_JOINTS[i]})"
                )
            b = int(model.jnt_bodyid[j])
            if i == 0:
                if b == pelvis or not _below(model, b, pelvis):
                    raise ConfigError(
                        f,
                        where,
                        f"{name!r} (body {body_name(b)!r}) is not below the pelvis "
                        f"{rmap.pelvis!r}; the hip yaw joint must be in a child body of it",
                    )
            else:
                prev = ids[-1]
                pb = int(model.jnt_bodyid[prev])
                in_order = (b == pb and j > prev) or (b != pb and _below(model, b, pb))
                if not in_order:
                    raise ConfigError(
                        f,
                        where,
                        f"{name!r} is not a descendant of {leg.joints[i - 1]!r}: expected the "
                        f"chain order {', '.join(LEG_JOINTS)} from the pelvis down",
                    )
            ids.append(j)
        last = int(model.jnt_bodyid[ids[-1]])
        soles = _soles(model, leg, last, f, side, src)
        bodies = {int(model.geom_bodyid[g]) for g in soles}
        if len(bodies) != 1:
            names = ", ".join(sorted(body_name(b) for b in bodies))
            raise ConfigError(
                f,
                f"legs.{side}.soles",
                f"the sole geoms are in several bodies ({names}); expected one body",
            )
        legs.append(Leg(joints=tuple(ids), soles=soles, sole_body=bodies.pop()))

    held = []
    leg_joints = {j for leg in legs for j in leg.joints}
    for name, posture in rmap.hold.items():
        j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise ConfigError(f, f"hold.{name}", f"joint {name!r} not found in {src}")
        if j in leg_joints:
            raise ConfigError(f, f"hold.{name}", f"{name!r} is a leg joint; it cannot be held")
        kind = _JOINT_TYPES.get(int(model.jnt_type[j]), "unknown")
        if kind != "hinge":
            raise ConfigError(f, f"hold.{name}", f"{name!r} is a {kind} joint; expected a hinge")
        if model.jnt_limited[j]:
            lo, hi = model.jnt_range[j]
            if not lo <= posture <= hi:
                raise ConfigError(
                    f, f"hold.{name}", f"{posture:g} is out of {name!r}'s range [{lo:g}, {hi:g}]"
                )
    for j in range(model.njnt):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and j not in leg_joints:
            held.append((j, rmap.hold.get(_name(model, mujoco.mjtObj.mjOBJ_JOINT, j), 0.0)))
    return Structure(pelvis=pelvis, legs=(legs[0], legs[1]), held=tuple(held))


def _soles(
    model: mujoco.MjModel, leg: LegMap, last: int, f: Path, side: str, src: str
) -> tuple[int, ...]:
    """The sole's box geoms of one leg, each fixed to the last joint's body ``last``."""
    last_joint = leg.joints[-1]
    last_name = _name(model, mujoco.mjtObj.mjOBJ_BODY, last)
    if leg.soles is not None:
        out = []
        for k, name in enumerate(leg.soles):
            where = f"legs.{side}.soles[{k}]"
            g = _id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if g < 0:
                raise ConfigError(f, where, f"geom {name!r} not found in {src}")
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
                kind = mujoco.mjtGeom(model.geom_type[g]).name.removeprefix("mjGEOM_").lower()
                raise ConfigError(f, where, f"{name!r} is a {kind}; expected a box")
            if not _welded(model, int(model.geom_bodyid[g]), last):
                raise ConfigError(
                    f,
                    where,
                    f"{name!r} is not fixed to the body {last_name!r} of {last_joint!r} "
                    "(expected that body or a child welded to it)",
                )
            out.append(g)
        return tuple(out)
    where = f"legs.{side}.foot"
    b = _id(model, mujoco.mjtObj.mjOBJ_BODY, leg.foot or "")
    if b < 0:
        raise ConfigError(f, where, f"body {leg.foot!r} not found in {src}")
    if not _welded(model, b, last):
        raise ConfigError(
            f,
            where,
            f"{leg.foot!r} is not the body {last_name!r} of {last_joint!r} or a child welded to it",
        )
    boxes = tuple(
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == b
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        and (model.geom_contype[g] or model.geom_conaffinity[g])
    )
    if not boxes:
        raise ConfigError(f, where, f"body {leg.foot!r} has no colliding box geom (the sole)")
    return boxes


# ---- the model at q = 0, in the pelvis frame ---------------------------------------------------


class Pose0:
    """The model with every hinge and slide joint at 0 (free and ball joints at identity), and
    its points and directions in the pelvis frame."""

    def __init__(self, model: mujoco.MjModel, pelvis: int) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.pelvis = pelvis
        self.set_zero()

    def set_zero(self) -> None:
        m, d = self.model, self.data
        d.qpos[:] = 0.0
        for j in range(m.njnt):
            a = int(m.jnt_qposadr[j])
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                d.qpos[a + 3] = 1.0
            elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
                d.qpos[a] = 1.0
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)

    @property
    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The pelvis's origin and rotation (world)."""
        d = self.data
        return d.xpos[self.pelvis].copy(), d.xmat[self.pelvis].reshape(3, 3).copy()

    def point(self, p: np.ndarray) -> np.ndarray:
        o, r = self.frame
        return r.T @ (np.asarray(p) - o)

    def direction(self, v: np.ndarray) -> np.ndarray:
        return self.frame[1].T @ np.asarray(v)


@dataclass(frozen=True)
class Sole:
    """A sole at q = 0 in the pelvis frame: its bottom plane's height, the bounding rectangle of
    its boxes' bottom faces, and the boxes' tops."""

    plane: float  # z of the bottom plane
    centre: tuple[float, float]  # (x, y) of the rectangle's centre
    length: float  # x extent
    width: float  # y extent
    top: float  # z of the highest box top


#: Sole boxes must lie flat: their axes along the pelvis's within this (cosine error), and their
#: bottoms in one plane within this (m).
_ALIGN_TOL = 1e-6
_PLANE_TOL = 1e-4


def sole_at_zero(pose: Pose0, geoms: tuple[int, ...], file: Path, where: str) -> Sole:
    """The sole of these box geoms at q = 0; ConfigError if a box is tilted or the bottoms are
    not in one plane."""
    m, d = pose.model, pose.data
    _, rp = pose.frame
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    bottoms = []
    for g in geoms:
        rel = rp.T @ d.geom_xmat[g].reshape(3, 3)
        a = np.abs(rel)
        if not np.all((np.abs(a - 1.0) < _ALIGN_TOL) | (a < _ALIGN_TOL)):
            name = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            raise ConfigError(
                file,
                where,
                f"sole box {name!r} is tilted against the pelvis frame at q = 0; "
                "expected its faces along the pelvis's axes",
            )
        c = pose.point(d.geom_xpos[g])
        ext = a @ m.geom_size[g]
        lo = np.minimum(lo, c - ext)
        hi = np.maximum(hi, c + ext)
        bottoms.append(c[2] - ext[2])
    if max(bottoms) - min(bottoms) > _PLANE_TOL:
        raise ConfigError(
            file,
            where,
            f"the sole boxes' bottoms differ in height by {1e3 * (max(bottoms) - min(bottoms)):.2f}"
            " mm at q = 0; expected one plane",
        )
    return Sole(
        plane=float(min(bottoms)),
        centre=(float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)),
        length=float(hi[0] - lo[0]),
        width=float(hi[1] - lo[1]),
        top=float(hi[2]),
    )


def torque_limit(model: mujoco.MjModel, joint: int) -> float | None:
    """The joint's symmetric torque limit (N·m) from the model, or None if it has none.

    The smallest of: the force range (times |gear|) of a force-limited actuator on the joint; the
    ctrl range times |gear| of a ctrl-limited motor (gain 1, no bias: torque = gear·ctrl; a
    position actuator's ctrl range is an angle); the joint's actuatorfrcrange. A range [lo, hi]
    gives min(−lo, hi).
    """
    out = []
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        if model.actuator_trnid[a, 0] != joint:
            continue
        gear = abs(float(model.actuator_gear[a, 0]))
        if model.actuator_forcelimited[a]:
            lo, hi = model.actuator_forcerange[a]
            out.append(min(-lo, hi) * gear)
        motor = (
            model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and model.actuator_gainprm[a, 0] == 1.0
            and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        )
        if motor and model.actuator_ctrllimited[a]:
            lo, hi = model.actuator_ctrlrange[a]
            out.append(min(-lo, hi) * gear)
    if model.jnt_actfrclimited[joint]:
        lo, hi = model.jnt_actfrcrange[joint]
        out.append(min(-lo, hi))
    return float(min(out)) if out else None
