"""The sim host's model of a user's biped: their MJCF, meshes and all, wired to the wire.

A robot file written by ``dmpwalk robot import`` has a ``[source]`` table: the MJCF and the map
(paths relative to the robot file) and the MJCF's sha256. For such a file the sim host does not
build the parametric model (:mod:`.model`); it loads the user's MJCF with MuJoCo's MjSpec and
edits it:

* the timestep becomes 1 ms (one wire tick) with ``implicitfast``, and the sim config's friction
  cone and impratio; the config's terrain is added (the MJCF must not have its own ground), with
  the config's contact parameters on it and on the soles;
* every actuator of the model goes (its own position servos, motors, ...); in their place come
  twelve leg actuators in wire order running the project's servo law (unit gain, affine bias set
  per step: force = kp·(q_des − q) + kd·(qd_des − qd), see :class:`.plant.Simulation`) within the
  model's torque limits (:func:`.robot_map.torque_limit`), and one PD per other hinge joint
  holding it at the map's posture (:func:`hold_gains`);
* the sensors the sensor sample needs are added under their own names: an IMU site at the pelvis
  origin (accelerometer, gyro), per foot a touch site around the sole and a contact sensor of the
  sole's body, whose contacts the load cells share among the corners of the sole rectangle (a site
  on the sole plane gives them the sole frame); a tracking camera for figures.

The wire's angle of a leg joint is ``sign`` × the model's angle, where ``sign`` is −1 for a joint
whose axis points against the wire's convention (:data:`.robot_map.CANONICAL_AXES`: the right
hip roll about −x, say) and +1 otherwise; the controller's robot file carries the same signs. The
sim host's copy of the model has those joints turned round (axis, range and reference angles
negated: the same mechanism), so its qpos is the wire's angle and no sign appears per step.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from .. import wire
from .config import TIMESTEP, Payload, Physics, Terrain
from .model import CAMERA, PAYLOAD_BODY, PAYLOAD_SIZE, TOUCH_DEPTH, TOUCH_MARGIN
from .robot_map import (
    SIDES,
    Pose0,
    RobotMap,
    Structure,
    compile_mjcf,
    load_map,
    resolve,
    sha256,
    sole_at_zero,
    torque_limit,
    wire_sign,
)
from .strict_toml import ConfigError
from .terrain import boxes as terrain_boxes
from .wiring import Wiring

#: Names the sim host gives to what it adds (a prefix the user's model is unlikely to use).
PREFIX = "dmpwalk_"
IMU_SITE = PREFIX + "imu"
ACCEL_SENSOR = PREFIX + "imu_accelerometer"
GYRO_SENSOR = PREFIX + "imu_gyro"
TOUCH_SITES = (PREFIX + "left_touch", PREFIX + "right_touch")
TOUCH_SENSORS = (PREFIX + "left_foot_touch", PREFIX + "right_foot_touch")
SOLE_FRAMES = (PREFIX + "left_sole", PREFIX + "right_sole")
CONTACT_SENSORS = (PREFIX + "left_foot_contacts", PREFIX + "right_foot_contacts")
# The touch sites are the built-in robot's: they overhang the sole rectangle by TOUCH_MARGIN on
# every side and reach TOUCH_DEPTH below the sole plane.

#: Hold PD rule. kp is what keeps the joint's worst gravity torque (subtree mass × g × COM
#: distance from the axis) to HOLD_SAG of deflection, at least a natural frequency of HOLD_MIN_HZ
#: on the joint's own inertia (the mass matrix diagonal at q = 0, armature included) and at most
#: HOLD_MAX_OMEGA_DT / timestep (explicit in kp: keeps the step stable); kd is critical damping.
HOLD_SAG = 0.01
HOLD_MIN_HZ = 5.0
HOLD_MAX_OMEGA_DT = 0.3

#: What the contact sensor reports per contact: found, force, pos (see :mod:`.sole`).
_CONTACT_DATA = 1 | 2 | 16


@dataclass(frozen=True)
class ModelJoint:
    """One of the wire's twelve joints in the user's model."""

    name: str  # the wire's name (ipc_schema JOINT_NAMES)
    model_name: str
    sign: float  # +1 or −1: wire angle = sign × the model's angle
    range: tuple[float, float] | None  # rad in the wire's sign, None if unlimited
    torque_limit: float | None  # N·m, None if the model has none


@dataclass(frozen=True)
class ImportedRobot:
    """A robot file with a [source]: the user's MJCF, its map, and what the sim host needs."""

    path: Path  # the robot file
    name: str
    mjcf: Path
    map: RobotMap
    #: Twelve, wire order. A torque limit is the model's, or where it has none the robot file's
    #: ``[[joint]]`` one (the import's default), or None (then the sim does not limit it).
    joints: tuple[ModelJoint, ...]
    standing_hip_height: float  # pelvis origin above the lowest sole point at q = 0 (m)
    height: float  # overall, from the lowest sole point to the highest point of any geom (m)


def imported_table(path: str | Path) -> dict | None:
    """The robot file's tables if it has a [source] (an imported robot), else None (a parametric
    robot.toml, or not TOML: the strict loader then says what is wrong)."""
    try:
        table = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    return table if "source" in table else None


def load_imported(path: str | Path, table: dict) -> ImportedRobot:
    """Read the robot file's [source] (the other tables are the controller's), check the MJCF's
    hash, the map against the compiled model, and the joint signs against the file's
    ``[[chain.<leg>.joint]]`` ``sign``s if it has them; ConfigError naming the file and field."""
    path = Path(path)
    source = table.get("source")
    if not isinstance(source, dict):
        raise ConfigError(path, "source", "expected a table with mjcf, map and sha256")

    def text(key: str) -> str:
        v = source.get(key)
        if not isinstance(v, str) or not v:
            raise ConfigError(path, f"source.{key}", "missing or not a non-empty string")
        return v

    mjcf = path.parent / text("mjcf")
    map_path = path.parent / text("map")
    for key, p in (("mjcf", mjcf), ("map", map_path)):
        if not p.is_file():
            raise ConfigError(path, f"source.{key}", f"{p}: file not found")
    for key, p in (("sha256", mjcf), ("map_sha256", map_path)):
        if key == "map_sha256" and key not in source:
            continue
        want = text(key).lower()
        got = sha256(p)
        if got != want:
            raise ConfigError(
                path,
                f"source.{key}",
                f"{p.name} has changed since the import (sha256 {got[:12]}…, the robot file "
                f"says {want[:12]}…); run `dmpwalk robot import` again",
            )
    rmap = load_map(map_path)
    spec, model = compile_mjcf(mjcf)
    st = resolve(model, rmap, mjcf)
    pose = Pose0(model, st.pelvis)
    lowest = min(
        sole_at_zero(pose, leg.soles, rmap.path, f"legs.{side}").plane
        for side, leg in zip(SIDES, st.legs, strict=True)
    )
    wire_signs = signs(model, st, pose)
    _check_signs(path, table, wire_signs)
    joints = []
    for i, (j, sign) in enumerate(zip(_leg_joints(st), wire_signs, strict=True)):
        lo, hi = (float(x) for x in model.jnt_range[j])
        joints.append(
            ModelJoint(
                name=wire.JOINT_NAMES[i],
                model_name=mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j),
                sign=sign,
                range=((lo, hi) if sign > 0 else (-hi, -lo)) if model.jnt_limited[j] else None,
                torque_limit=_limit(torque_limit(model, j), table, i),
            )
        )
    return ImportedRobot(
        path=path,
        name=spec.modelname or path.stem,
        mjcf=mjcf,
        map=rmap,
        joints=tuple(joints),
        standing_hip_height=-lowest,
        height=_top(pose) - lowest,
    )


def _limit(model_limit: float | None, table: dict, i: int) -> float | None:
    """The model's torque limit of wire joint ``i``, or where it has none the robot file's
    ``[[joint]]`` one (the import writes a default there), or None."""
    if model_limit is not None:
        return model_limit
    joints = table.get("joint")
    if isinstance(joints, list) and i < len(joints) and isinstance(joints[i], dict):
        j = joints[i]
        v = j.get("torque_limit")
        if j.get("name") == wire.JOINT_NAMES[i] and isinstance(v, int | float) and v > 0:
            return float(v)
    return None


def _check_signs(path: Path, table: dict, wire_signs: list[float]) -> None:
    """The robot file's joint signs (where it lists them) must be the ones the sim host uses."""
    chain = table.get("chain")
    if not isinstance(chain, dict):
        return
    for k, side in enumerate(SIDES):
        joints = chain.get(side, {}).get("joint") if isinstance(chain.get(side), dict) else None
        if not isinstance(joints, list):
            continue
        for i, j in enumerate(joints[:6]):
            sign = j.get("sign") if isinstance(j, dict) else None
            if sign is not None and float(sign) != wire_signs[6 * k + i]:
                raise ConfigError(
                    path,
                    f"chain.{side}.joint[{i}].sign",
                    f"{sign} but the model's axis gives {wire_signs[6 * k + i]:+g}; "
                    "run `dmpwalk robot import` again",
                )


def _leg_joints(st: Structure) -> list[int]:
    return [j for leg in st.legs for j in leg.joints]


def signs(model: mujoco.MjModel, st: Structure, pose: Pose0) -> list[float]:
    """Each leg joint's wire sign (wire order), from its axis at q = 0 (:func:`wire_sign`)."""
    return [
        wire_sign(pose.direction(pose.data.xaxis[j]), k % 6) for k, j in enumerate(_leg_joints(st))
    ]


def _flip(spec: mujoco.MjSpec, m0: mujoco.MjModel, st: Structure, pose: Pose0, file: Path) -> None:
    """Turn each leg joint whose axis points against the wire's convention the other way round
    (axis, range, reference angles and actuator force range negated): the same mechanism, whose
    qpos is now the wire's angle, so the sample and the servo need no sign anywhere."""
    flipped = {j for j, s in zip(_leg_joints(st), signs(m0, st, pose), strict=True) if s < 0}
    for w in range(m0.nwrap):
        if m0.wrap_type[w] == mujoco.mjtWrap.mjWRAP_JOINT and m0.wrap_objid[w] in flipped:
            n = mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_JOINT, int(m0.wrap_objid[w]))
            raise ConfigError(file, "", f"{n!r} is in a fixed tendon: cannot turn its axis")
    for e in range(m0.neq):
        if m0.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and (
            m0.eq_obj1id[e] in flipped or m0.eq_obj2id[e] in flipped
        ):
            raise ConfigError(file, "", "a joint equality couples a leg joint: not supported")
    for j in flipped:
        js = spec.joint(mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_JOINT, j))
        js.axis = [-a for a in js.axis]
        lo, hi = js.range
        js.range = [-hi, -lo]
        lo, hi = js.actfrcrange
        js.actfrcrange = [-hi, -lo]
        js.ref = -js.ref
        js.springref = -js.springref


def _top(pose: Pose0) -> float:
    """The highest point of any geom at q = 0 in the pelvis frame (by its bounding sphere)."""
    m, d = pose.model, pose.data
    tops = [pose.point(d.geom_xpos[g])[2] + m.geom_rbound[g] for g in range(m.ngeom)]
    return float(max(tops)) if tops else 0.0


def hold_gains(model: mujoco.MjModel, joint: int, pose: Pose0) -> tuple[float, float]:
    """(kp, kd) of the PD that holds a non-leg hinge joint (see HOLD_SAG)."""
    d = pose.data
    b = int(model.jnt_bodyid[joint])
    axis = d.xaxis[joint]
    r = d.subtree_com[b] - d.xanchor[joint]
    r_perp = float(np.linalg.norm(r - (r @ axis) * axis))
    torque = float(model.body_subtreemass[b] * np.linalg.norm(model.opt.gravity)) * r_perp
    mujoco.mj_crb(model, d)
    dense = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, dense)
    dof = int(model.jnt_dofadr[joint])
    inertia = float(dense[dof, dof])
    kp = max(torque / HOLD_SAG, inertia * (2 * math.pi * HOLD_MIN_HZ) ** 2)
    kp = min(kp, inertia * (HOLD_MAX_OMEGA_DT / TIMESTEP) ** 2)
    return kp, 2.0 * math.sqrt(kp * inertia)


def _quat(r: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).ravel())
    return q.tolist()


def compile_user_model(
    robot: ImportedRobot,
    terrain: Terrain | None = None,
    physics: Physics | None = None,
    payload: Payload | None = None,
) -> tuple[mujoco.MjModel, Wiring]:
    """The user's MJCF edited for the sim host (see the module doc), compiled, and its wiring."""
    terrain = terrain if terrain is not None else Terrain()
    physics = physics if physics is not None else Physics()
    spec, m0 = compile_mjcf(robot.mjcf)
    st = resolve(m0, robot.map, robot.mjcf)
    pose = Pose0(m0, st.pelvis)
    name = lambda obj, i: mujoco.mj_id2name(m0, obj, i)  # noqa: E731
    body_name = lambda b: name(mujoco.mjtObj.mjOBJ_BODY, b)  # noqa: E731
    joint_name = lambda j: name(mujoco.mjtObj.mjOBJ_JOINT, j)  # noqa: E731
    pelvis = body_name(st.pelvis)

    # The pelvis floats: a child of the world with a free joint (added if it has no joint).
    if m0.body_parentid[st.pelvis] != 0:
        raise ConfigError(
            robot.mjcf,
            "",
            f"the pelvis {pelvis!r} is not a child of the worldbody; the sim host needs it "
            "free-floating",
        )
    njnt = int(m0.body_jntnum[st.pelvis])
    first = int(m0.body_jntadr[st.pelvis])
    if njnt == 0:
        spec.body(pelvis).add_freejoint(name=PREFIX + "root")
    elif njnt > 1 or m0.jnt_type[first] != mujoco.mjtJoint.mjJNT_FREE:
        raise ConfigError(
            robot.mjcf, "", f"the pelvis {pelvis!r} has joints other than one free joint"
        )

    _flip(spec, m0, st, pose, robot.mjcf)
    opt = spec.option
    opt.timestep = TIMESTEP
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC
        if physics.cone == "elliptic"
        else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    opt.impratio = physics.impratio
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, 1280)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, 720)

    for g in range(m0.ngeom):
        if m0.geom_bodyid[g] == 0 and m0.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            raise ConfigError(
                robot.mjcf,
                "",
                f"it has its own ground (plane {name(mujoco.mjtObj.mjOBJ_GEOM, g)!r}); give the "
                "robot's MJCF without a scene: the sim host adds the sim config's terrain",
            )
    for key in list(spec.keys):  # sized for the model's own actuators and joints
        spec.delete(key)
    for sensor in list(spec.sensors):  # those of the actuators about to go
        if sensor.objtype == mujoco.mjtObj.mjOBJ_ACTUATOR:
            spec.delete(sensor)
    for act in list(spec.actuators):
        spec.delete(act)

    def actuator(act_name: str, joint: str, limit: float | None) -> mujoco.MjsActuator:
        a = spec.add_actuator(name=act_name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        a.gainprm[0] = 1.0
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if limit is not None:
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.forcerange = [-limit, limit]
        else:
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        return a

    leg_joints = [j for leg in st.legs for j in leg.joints]
    for joint, j in zip(robot.joints, leg_joints, strict=True):
        actuator(PREFIX + joint.name, joint_name(j), joint.torque_limit)
    for j, posture in st.held:  # force = kp·(posture − q) − kd·qd, no ctrl
        kp, kd = hold_gains(m0, j, pose)
        a = actuator(PREFIX + "hold_" + joint_name(j), joint_name(j), torque_limit(m0, j))
        a.gainprm[0] = 0.0
        a.biasprm[0:3] = [kp * posture, -kp, -kd]

    # Sensors. The sample copies the accelerometer and both touches as one slice.
    _, rp = pose.frame
    spec.body(pelvis).add_site(name=IMU_SITE, pos=[0, 0, 0], size=[0.005, 0.005, 0.005])
    friction = [physics.friction, physics.torsional_friction, physics.rolling_friction]
    for k, leg in enumerate(st.legs):
        sole = sole_at_zero(pose, leg.soles, robot.map.path, f"legs.{SIDES[k]}")
        sb = leg.sole_body
        o_sb = pose.point(pose.data.xpos[sb])
        r_sb = rp.T @ pose.data.xmat[sb].reshape(3, 3)  # the sole body in the pelvis frame

        def local(p: np.ndarray, o_sb: np.ndarray = o_sb, r_sb: np.ndarray = r_sb) -> list[float]:
            return (r_sb.T @ (np.asarray(p) - o_sb)).tolist()

        quat = _quat(r_sb.T)  # a site aligned with the pelvis frame at q = 0
        cx, cy = sole.centre
        body = spec.body(body_name(sb))
        depth = sole.top - sole.plane + TOUCH_DEPTH
        body.add_site(
            name=TOUCH_SITES[k],
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=local([cx, cy, sole.top - depth / 2]),
            quat=quat,
            size=[sole.length / 2 + TOUCH_MARGIN, sole.width / 2 + TOUCH_MARGIN, depth / 2],
            group=4,
            rgba=[0.2, 0.8, 0.2, 0.2],
        )
        body.add_site(
            name=SOLE_FRAMES[k],
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=local([cx, cy, sole.plane]),
            quat=quat,
            size=[sole.length / 2, sole.width / 2, 0.0005],
            group=4,
            rgba=[1.0, 0.3, 0.1, 0.5],
        )
        for g in leg.soles:
            geom = spec.geom(name(mujoco.mjtObj.mjOBJ_GEOM, g))
            geom.friction = friction
            geom.condim = physics.condim
            geom.solref = list(physics.solref)
    sensors = spec.add_sensor  # order matters: accelerometer, left touch, right touch
    sensors(
        name=ACCEL_SENSOR,
        type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=IMU_SITE,
    )
    for k in (0, 1):
        sensors(
            name=TOUCH_SENSORS[k],
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=TOUCH_SITES[k],
        )
    sensors(
        name=GYRO_SENSOR,
        type=mujoco.mjtSensor.mjSENS_GYRO,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=IMU_SITE,
    )
    from .sole import CONTACT_SLOTS

    for k, leg in enumerate(st.legs):
        s = sensors(
            name=CONTACT_SENSORS[k],
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=body_name(leg.sole_body),
        )
        s.intprm[0] = _CONTACT_DATA
        s.intprm[2] = CONTACT_SLOTS

    # The terrain, and the camera that follows the robot.
    floor_z, boxes = terrain_boxes(terrain)
    world = spec.worldbody
    ground = {
        "contype": 1,
        "conaffinity": 1,
        "condim": physics.condim,
        "friction": friction,
        "solref": list(physics.solref),
    }
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[0, 0, floor_z],
        size=[0, 0, 0.05],
        rgba=[0.3, 0.34, 0.38, 1],
        **ground,
    )
    for b in boxes:
        extra = {} if b.quat is None else {"quat": list(b.quat)}
        world.add_geom(
            name=b.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(b.pos),
            size=list(b.size),
            rgba=[0.55, 0.45, 0.35, 1],
            **ground,
            **extra,
        )
    if not list(spec.lights):  # the built-in robot's sun, for figures
        world.add_light(
            name=PREFIX + "sun",
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            pos=[0, 0, 5],
            dir=[0.3, 0.4, -1],
            castshadow=True,
        )
    if not any(c.name == CAMERA for c in spec.cameras):
        s = robot.height / 1.3  # the built-in's view, scaled to the robot
        cam = spec.body(pelvis).add_camera(
            name=CAMERA,
            mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
            pos=[0.3 * s, -3.0 * s, 0.1 * s],
        )
        cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        cam.alt.xyaxes = [1, 0, 0, 0, 0, 1]
    if payload is not None:
        i = payload.mass * PAYLOAD_SIZE**2 / 6
        h = PAYLOAD_SIZE / 2
        pb = spec.body(pelvis).add_body(
            name=PAYLOAD_BODY,
            pos=list(payload.offset),
            mass=payload.mass,
            inertia=[i, i, i],
            explicitinertial=True,
        )
        pb.add_geom(
            name=PAYLOAD_BODY,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[h, h, h],
            contype=0,
            conaffinity=0,
        )

    try:
        model = spec.compile()
    except Exception as e:  # noqa: BLE001 - a name clash with what the sim host adds, ...
        raise ConfigError(
            robot.mjcf,
            "",
            f"cannot compile it with the sim host's additions: {' '.join(str(e).split())}",
        ) from None
    return model, _wiring(model, robot, st, m0)


def _wiring(
    model: mujoco.MjModel, robot: ImportedRobot, st: Structure, m0: mujoco.MjModel
) -> Wiring:
    def jid(n: str) -> int:
        return int(model.joint(n).id)

    legs = [robot.joints[i].model_name for i in range(wire.JOINT_COUNT)]
    pelvis = mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_BODY, st.pelvis)
    free = int(model.body_jntadr[model.body(pelvis).id])
    held = [mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_JOINT, j) for j, _ in st.held]
    for i, n in enumerate(wire.JOINT_NAMES):  # the servo writes the first twelve actuators
        a = model.actuator(i)
        if a.name != PREFIX + n or model.actuator_trnid[i, 0] != jid(legs[i]):
            raise RuntimeError(f"actuator {i} is not {n}: the user-model builder is broken")
    geom = lambda g: mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_GEOM, g)  # noqa: E731
    return Wiring(
        qpos=np.array([model.jnt_qposadr[jid(n)] for n in legs], dtype=np.intp),
        dof=np.array([model.jnt_dofadr[jid(n)] for n in legs], dtype=np.intp),
        free_qpos=int(model.jnt_qposadr[free]),
        free_dof=int(model.jnt_dofadr[free]),
        pelvis=pelvis,
        sole_geoms=tuple(tuple(geom(g) for g in leg.soles) for leg in st.legs),  # type: ignore[arg-type]
        frames=("site", SOLE_FRAMES),
        accel=ACCEL_SENSOR,
        gyro=GYRO_SENSOR,
        touch=TOUCH_SENSORS,
        contacts=CONTACT_SENSORS,
        held_qpos=np.array([model.jnt_qposadr[jid(n)] for n in held], dtype=np.intp),
        held_posture=np.array([p for _, p in st.held]),
    )
