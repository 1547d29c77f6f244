"""The biped's MJCF, built from robot.toml (and the terrain and contact parameters of a sim config).

Kinematic tree, every frame as in robot.toml's header comment (x forward, y left, z up)::

    pelvis (freejoint; origin midway between the hip centres)
    ├── torso (welded: torso, arms and head as one rigid body)
    ├── left_thigh  at (0, +hip_offset_y, 0): hip yaw (z), hip roll (x), hip pitch (y)
    │   └── left_shank at (0, 0, −thigh_length): knee (y)
    │       └── left_foot at (0, 0, −shank_length): ankle pitch (y), ankle roll (x)
    └── right_thigh ... (mirror)

The three hip joints share the thigh body and the two ankle joints share the foot body: MuJoCo
composes the joints of one body in the listed order about the body's origin, which is exactly a
chain with intersecting axes and massless intermediate links. Each joint has one ``general``
actuator with unit gain and an affine bias, so the servo law is set per step by writing
``actuator_biasprm`` (−kp, −kd) and ``ctrl`` (kp·q_des + kd·qd_des); ``implicitfast`` then
integrates the kd term implicitly, which keeps high gains stable at 1 ms.

Run ``python -m sim_host.simulation.model --robot configs/robot.toml
[--config configs/sim/flat.toml] --out biped.xml`` to write the XML.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import wire
from . import sole
from .config import TIMESTEP, Payload, Physics, Terrain, load_config
from .robot import Robot, load_robot
from .strict_toml import ConfigError
from .terrain import Box
from .terrain import boxes as terrain_boxes

# Collision bits. Terrain collides with every robot geom; the robot does not collide with itself
# except foot against foot (a crossing swing foot).
_TERRAIN_BITS = (1, 1)  # contype, conaffinity
_BODY_BITS = (2, 1)
_FOOT_BITS = (6, 5)

# Shapes that do not affect the kinematics or the masses (those come from robot.toml).
_THIGH_RADIUS = 0.05
_SHANK_RADIUS = 0.04
_PELVIS_HALF_HEIGHT = 0.06  # the hip housing spans z in [−0.03, 0.09] about the hip centres
_PELVIS_CENTRE_Z = 0.03
TOUCH_MARGIN = 0.005  # the touch site overhangs the sole box by this much on every side
TOUCH_DEPTH = 0.01  # ... and reaches this far below the sole
#: A payload is a solid cube of this side (m): a compact load, whose own inertia is small beside
#: the torso's (5 kg: 0.008 kg·m² about its centre against the torso's ~1 kg·m²).
PAYLOAD_SIZE = 0.1
PAYLOAD_BODY = "payload"

#: Names of things in the model that the sim host and tools look up.
SOLE_SITES = ("left_sole", "right_sole")
TOUCH_SENSORS = ("left_foot_touch", "right_foot_touch")
CONTACT_SENSORS = ("left_foot_contacts", "right_foot_contacts")
FOOT_BODIES = ("left_foot", "right_foot")
FOOT_GEOMS = ("left_foot", "right_foot")
IMU_SITE = "imu"
GYRO_SENSOR = "imu_gyro"
ACCEL_SENSOR = "imu_accelerometer"
CAMERA = "track"


def _f(x: float) -> str:
    """A float exactly (shortest repr), so the model holds robot.toml's numbers bit for bit."""
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    """Principal inertia of a solid box of full side lengths sx, sy, sz."""
    return (m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12, m * (sx**2 + sy**2) / 12)


def _terrain_geom(box: Box) -> str:
    quat = "" if box.quat is None else f' quat="{_v(*box.quat)}"'
    return (
        f'<geom name="{box.name}" class="terrain" type="box" pos="{_v(*box.pos)}" '
        f'size="{_v(*box.size)}"{quat} material="block"/>'
    )


def _leg(robot: Robot, side: str) -> str:
    g, m = robot.geometry, robot.mass
    sign = 1.0 if side == "left" else -1.0
    j = {jt.name: jt for jt in robot.joints}

    def joint(suffix: str, axis: str) -> str:
        jt = j[f"{side}_{suffix}"]
        return f'<joint name="{jt.name}" type="hinge" axis="{axis}" range="{_v(*jt.range)}"/>'

    foot_z = -g.ankle_height + g.foot_thickness / 2
    touch_half = (
        g.foot_length / 2 + TOUCH_MARGIN,
        g.foot_width / 2 + TOUCH_MARGIN,
        g.foot_thickness / 2 + TOUCH_DEPTH / 2,
    )
    touch_z = foot_z - TOUCH_DEPTH / 2
    return f"""
      <body name="{side}_thigh" pos="{_v(0, sign * g.hip_offset_y, 0)}">
        {joint("hip_yaw", "0 0 1")}
        {joint("hip_roll", "1 0 0")}
        {joint("hip_pitch", "0 1 0")}
        <geom name="{side}_thigh" type="capsule" fromto="{_v(0, 0, 0, 0, 0, -g.thigh_length)}"
              size="{_f(_THIGH_RADIUS)}" mass="{_f(m.thigh)}" material="limb"/>
        <body name="{side}_shank" pos="{_v(0, 0, -g.thigh_length)}">
          {joint("knee", "0 1 0")}
          <geom name="{side}_shank" type="capsule" fromto="{_v(0, 0, 0, 0, 0, -g.shank_length)}"
                size="{_f(_SHANK_RADIUS)}" mass="{_f(m.shank)}" material="limb"/>
          <body name="{side}_foot" pos="{_v(0, 0, -g.shank_length)}">
            {joint("ankle_pitch", "0 1 0")}
            {joint("ankle_roll", "1 0 0")}
            <geom name="{side}_foot" class="foot" type="box" pos="{_v(g.foot_centre_x, 0, foot_z)}"
                  size="{_v(g.foot_length / 2, g.foot_width / 2, g.foot_thickness / 2)}"
                  mass="{_f(m.foot)}" material="foot"/>
            <site name="{side}_sole" pos="{_v(0, 0, -g.ankle_height)}" size="0.01"
                  rgba="1 0.3 0.1 1"/>
            <site name="{side}_touch" type="box" pos="{_v(g.foot_centre_x, 0, touch_z)}"
                  size="{_v(*touch_half)}" rgba="0.2 0.8 0.2 0.2" group="4"/>
          </body>
        </body>
      </body>"""


def _payload(payload: Payload | None) -> str:
    """The payload as a body welded to the torso (no collisions), or nothing."""
    if payload is None:
        return ""
    i = payload.mass * PAYLOAD_SIZE**2 / 6  # solid cube about its centre
    h = PAYLOAD_SIZE / 2
    return f"""
        <body name="{PAYLOAD_BODY}" pos="{_v(*payload.offset)}">
          <inertial pos="0 0 0" mass="{_f(payload.mass)}" diaginertia="{_v(i, i, i)}"/>
          <geom name="{PAYLOAD_BODY}" type="box" size="{_v(h, h, h)}" contype="0" conaffinity="0"
                material="limb"/>
        </body>"""


def build_mjcf(
    robot: Robot,
    terrain: Terrain | None = None,
    physics: Physics | None = None,
    payload: Payload | None = None,
) -> str:
    """The MJCF of the robot standing (legs straight, soles at z = 0) on the given terrain,
    carrying the payload if one is given."""
    terrain = terrain if terrain is not None else Terrain()
    physics = physics if physics is not None else Physics()
    g, m, d = robot.geometry, robot.mass, robot.drive
    friction = _v(physics.friction, physics.torsional_friction, physics.rolling_friction)
    condim = physics.condim
    solref = _v(*physics.solref)

    floor_z, boxes = terrain_boxes(terrain)
    terrain_xml = "\n    ".join(_terrain_geom(b) for b in boxes)

    torso_bottom = _PELVIS_CENTRE_Z + _PELVIS_HALF_HEIGHT
    torso_len = g.torso_height - torso_bottom
    torso_c = torso_bottom + torso_len / 2
    torso_inertia = _box_inertia(m.torso, g.torso_depth, g.torso_width, torso_len)
    head_xml = ""
    if g.head_height > 0:
        head_xml = (
            f'<geom name="head" type="box" pos="{_v(0, 0, g.torso_height + g.head_height / 2)}" '
            f'size="{_v(0.08, 0.08, g.head_height / 2)}" material="body"/>'
        )

    actuators = "\n    ".join(
        f'<general name="{jt.name}" joint="{jt.name}" gaintype="fixed" gainprm="1" '
        f'biastype="affine" biasprm="0 0 0" forcelimited="true" '
        f'forcerange="{_v(-jt.torque_limit, jt.torque_limit)}"/>'
        for jt in robot.joints
    )
    hip_height = robot.standing_hip_height
    return f"""<mujoco model="{robot.name}">
  <!-- Generated by sim_host.simulation.model from robot.toml; do not edit. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(TIMESTEP)}" integrator="implicitfast" cone="{physics.cone}"
          impratio="{_f(physics.impratio)}"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="4096"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.75 0.9" rgb2="0.1 0.15 0.2"
             width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.36 0.40" rgb2="0.24 0.28 0.32"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="4 4" texuniform="true" reflectance="0.1"/>
    <material name="block" rgba="0.55 0.45 0.35 1"/>
    <material name="body" rgba="0.85 0.85 0.88 1"/>
    <material name="limb" rgba="0.35 0.38 0.45 1"/>
    <material name="foot" rgba="0.2 0.2 0.22 1"/>
  </asset>
  <default>
    <default class="robot">
      <joint armature="{_f(d.armature)}" damping="{_f(d.damping)}" limited="true"/>
      <geom contype="{_BODY_BITS[0]}" conaffinity="{_BODY_BITS[1]}" condim="{condim}"
            friction="{friction}" solref="{solref}"/>
      <default class="foot">
        <geom contype="{_FOOT_BITS[0]}" conaffinity="{_FOOT_BITS[1]}"/>
      </default>
    </default>
    <default class="terrain">
      <geom contype="{_TERRAIN_BITS[0]}" conaffinity="{_TERRAIN_BITS[1]}" condim="{condim}"
            friction="{friction}" solref="{solref}"/>
    </default>
  </default>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 5" dir="0.3 0.4 -1" castshadow="true"/>
    <geom name="floor" class="terrain" type="plane" pos="{_v(0, 0, floor_z)}" size="0 0 0.05"
          material="grid"/>
    {terrain_xml}
    <body name="pelvis" childclass="robot" pos="{_v(0, 0, hip_height)}">
      <freejoint name="root"/>
      <camera name="{CAMERA}" mode="trackcom" pos="0.3 -3.0 0.1" xyaxes="1 0 0 0 0 1"/>
      <site name="{IMU_SITE}" size="0.01" rgba="0.1 0.3 1 1"/>
      <geom name="pelvis" type="box" pos="{_v(0, 0, _PELVIS_CENTRE_Z)}"
            size="{_v(g.torso_depth / 2, g.torso_width / 2, _PELVIS_HALF_HEIGHT)}"
            mass="{_f(m.pelvis)}" material="body"/>
      <body name="torso">
        <inertial pos="{_v(0, 0, torso_c)}" mass="{_f(m.torso)}"
                  diaginertia="{_v(*torso_inertia)}"/>
        <geom name="torso" type="box" pos="{_v(0, 0, torso_c)}"
              size="{_v(g.torso_depth / 2, g.torso_width / 2, torso_len / 2)}" material="body"/>
        {head_xml}{_payload(payload)}
      </body>{_leg(robot, "left")}{_leg(robot, "right")}
    </body>
  </worldbody>
  <actuator>
    {actuators}
  </actuator>
  <!-- Order matters: the sim host copies accelerometer + both touches as one slice, and the
       sole load cells read the two contact sensors as one block. -->
  <sensor>
    <accelerometer name="{ACCEL_SENSOR}" site="{IMU_SITE}"/>
    <touch name="{TOUCH_SENSORS[0]}" site="left_touch"/>
    <touch name="{TOUCH_SENSORS[1]}" site="right_touch"/>
    <gyro name="{GYRO_SENSOR}" site="{IMU_SITE}"/>
    {sole.sensor_xml(FOOT_GEOMS, CONTACT_SENSORS)}
  </sensor>
</mujoco>
"""


def compile_model(
    robot: Robot,
    terrain: Terrain | None = None,
    physics: Physics | None = None,
    payload: Payload | None = None,
):
    """The compiled MjModel, with its joints and actuators checked against the wire order."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(build_mjcf(robot, terrain, physics, payload))
    for i, name in enumerate(wire.JOINT_NAMES):
        jid = model.joint(name).id
        if model.actuator(i).name != name or model.actuator_trnid[i, 0] != jid:
            raise RuntimeError(f"actuator {i} is not {name}: the model builder is broken")
    return model


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sim_host.simulation.model",
        description="Write the biped's MJCF built from robot.toml.",
    )
    p.add_argument("--robot", help="robot.toml (default: the one the --config names)")
    p.add_argument("--config", help="a sim config, for its terrain and contact parameters")
    p.add_argument("--out", required=True, help="where to write the XML ('-' for stdout)")
    args = p.parse_args(argv)
    if args.robot is None and args.config is None:
        p.error("give --robot, --config, or both")
    try:
        if args.config is not None:
            setup = load_config(args.config, args.robot)
            robot, cfg = setup.robot, setup.config
            xml = build_mjcf(robot, cfg.terrain, cfg.physics, cfg.payload)
        else:
            robot = load_robot(args.robot)
            xml = build_mjcf(robot)
    except ConfigError as e:
        print(f"sim_host.simulation.model: {e}", file=sys.stderr)
        return 2
    if args.out == "-":
        sys.stdout.write(xml)
    else:
        Path(args.out).write_text(xml)
        print(
            f"sim_host.simulation.model: wrote {args.out} ({robot.mass.total():g} kg)",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
