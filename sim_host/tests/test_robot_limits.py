"""The sim host applies the controller's rules to robot.toml: every numeric range comes from
``sim_host.simulation.robot_limits``, generated from the Rust robot model (the Rust tests fail if
it is stale), so the two sides accept and refuse the same files."""

from __future__ import annotations

import dataclasses
import math

import pytest
from helpers import ROBOT

from sim_host.simulation import robot, robot_limits
from sim_host.simulation.robot import load_robot
from sim_host.simulation.strict_toml import ConfigError

SECTIONS = {
    "geometry": robot.Geometry,
    "mass": robot.Masses,
    "drive": robot.Drive,
    "joint": robot.Joint,
}


def test_every_numeric_field_has_the_controllers_bounds():
    seen = set()
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            r = f.metadata.get("range")
            if r is None or (section, f.name) == ("joint", "range"):
                continue
            key = f"{section}.{f.name}"
            assert key in robot_limits.FIELDS, key
            assert (r.lo, r.hi, r.lo_open, r.hi_open, r.unit) == robot_limits.FIELDS[key], key
            seen.add(key)
    assert seen == set(robot_limits.FIELDS)
    assert set(robot_limits.JOINT_RANGES) == set(robot.wire.JOINT_NAMES)


def _edited(tmp_path, old, new):
    text = ROBOT.read_text()
    assert old in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_what_the_controller_accepts_loads(tmp_path):
    # 250 kg of torso: inside the controller's (0, 1000] kg.
    r = load_robot(_edited(tmp_path, "torso = 22.0", "torso = 250.0"))
    assert r.mass.torso == 250.0


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("torso = 22.0", "torso = 1000.5", "mass.torso"),
        ("thigh_length = 0.30", "thigh_length = 5.5", "geometry.thigh_length"),
        # The knee bends one way only: [0, π] (the IK's flexed branch).
        ("range = [0.0, 2.3]", "range = [-0.1, 2.3]", "joint[3].range"),
        ("range = [0.0, 2.3]", f"range = [0.0, {math.pi + 0.01}]", "joint[3].range[1]"),
        # Rolls within (−π/2, π/2).
        ("range = [-0.35, 0.5]", "range = [-0.35, 1.6]", "joint[1].range"),
        ("torque_limit = 300.0", "torque_limit = 10001.0", "joint[3].torque_limit"),
    ],
)
def test_what_the_controller_refuses_is_refused(tmp_path, old, new, field):
    with pytest.raises(ConfigError) as e:
        load_robot(_edited(tmp_path, old, new))
    assert e.value.field == field
