"""The MJCF built from robot.toml: compiles, and holds robot.toml's numbers."""

from __future__ import annotations

import io
import json
import math
import subprocess

import mujoco
import numpy as np
import pytest
from helpers import PYTHON, ROBOT, SIM_CONFIGS

from sim_host import wire
from sim_host.simulation import model as mdl
from sim_host.simulation.config import load_config
from sim_host.simulation.kinematics import Kinematics, serve
from sim_host.simulation.robot import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot(ROBOT)


@pytest.fixture(scope="module")
def built(robot):
    m = mdl.compile_model(robot)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def test_options(built):
    m, _ = built
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_mass_and_height(robot, built):
    m, d = built
    mass = m.body_subtreemass[m.body("pelvis").id]
    assert 48.0 <= mass <= 54.0
    assert mass == pytest.approx(robot.mass.total())
    # Height: the top of the highest geom above the soles, legs straight (as built).
    tops = []
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == 0:
            continue
        aabb = m.geom_aabb[g]  # centre (3), half sizes (3) in the geom frame
        r = d.geom_xmat[g].reshape(3, 3)
        tops.append(d.geom_xpos[g][2] + r[2] @ aabb[:3] + np.abs(r[2]) @ aabb[3:])
    sole_z = d.site("left_sole").xpos[2]
    assert sole_z == pytest.approx(0.0, abs=1e-12)
    assert max(tops) - sole_z == pytest.approx(1.30, abs=0.05)


def test_joint_order_axes_ranges_limits(robot, built):
    m, _ = built
    axes = {"hip_yaw": (0, 0, 1), "hip_roll": (1, 0, 0), "hip_pitch": (0, 1, 0)}
    axes |= {"knee": (0, 1, 0), "ankle_pitch": (0, 1, 0), "ankle_roll": (1, 0, 0)}
    hinges = [
        m.joint(i).name for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    assert tuple(hinges) == wire.JOINT_NAMES
    assert m.nu == 12
    for i, jt in enumerate(robot.joints):
        j = m.joint(jt.name)
        assert m.actuator(i).name == jt.name
        assert m.actuator_trnid[i, 0] == j.id
        assert m.jnt_limited[j.id]
        assert tuple(m.jnt_range[j.id]) == jt.range
        assert tuple(m.actuator_forcerange[i]) == (-jt.torque_limit, jt.torque_limit)
        assert m.actuator_forcelimited[i]
        assert m.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_FIXED
        assert m.actuator_gainprm[i, 0] == 1.0
        assert m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE
        assert tuple(m.jnt_axis[j.id]) == axes[jt.name.split("_", 1)[1]]
        dof = m.jnt_dofadr[j.id]
        assert m.dof_armature[dof] == robot.drive.armature
        assert m.dof_damping[dof] == robot.drive.damping


def test_intersecting_hip_and_ankle_axes(robot, built):
    m, d = built
    g = robot.geometry
    for side, sy in (("left", 1), ("right", -1)):
        hip = [d.xanchor[m.joint(f"{side}_{n}").id] for n in ("hip_yaw", "hip_roll", "hip_pitch")]
        ankle = [d.xanchor[m.joint(f"{side}_{n}").id] for n in ("ankle_pitch", "ankle_roll")]
        pelvis = d.xpos[m.body("pelvis").id]
        for a in hip:
            np.testing.assert_allclose(a - pelvis, [0, sy * g.hip_offset_y, 0], atol=1e-12)
        for a in ankle:
            np.testing.assert_allclose(
                a - pelvis, [0, sy * g.hip_offset_y, -g.thigh_length - g.shank_length], atol=1e-12
            )
        knee = d.xanchor[m.joint(f"{side}_knee").id]
        np.testing.assert_allclose(knee - pelvis, [0, sy * g.hip_offset_y, -g.thigh_length])


def test_sole_sites_and_foot_box(robot, built):
    m, d = built
    g = robot.geometry
    for side in ("left", "right"):
        foot = m.body(f"{side}_foot").id
        site = m.site(f"{side}_sole")
        assert m.site_bodyid[site.id] == foot
        np.testing.assert_allclose(m.site_pos[site.id], [0, 0, -g.ankle_height])
        box = m.geom(f"{side}_foot")
        centre, half = m.geom_pos[box.id], m.geom_size[box.id]
        assert centre[2] - half[2] == pytest.approx(-g.ankle_height)  # bottom face = sole
        np.testing.assert_allclose(2 * half, [g.foot_length, g.foot_width, g.foot_thickness])
        assert centre[0] == pytest.approx(g.foot_centre_x)
        # The touch site covers the whole sole and reaches below it.
        touch = m.site(f"{side}_touch")
        tp, ts = m.site_pos[touch.id], m.site_size[touch.id]
        assert np.all(tp[:2] - ts[:2] <= centre[:2] - half[:2])
        assert np.all(tp[:2] + ts[:2] >= centre[:2] + half[:2])
        assert tp[2] - ts[2] < -g.ankle_height
        # World: the sole point is directly below the ankle centre, at ankle_height.
        np.testing.assert_allclose(
            d.site_xpos[site.id], d.xpos[foot] - [0, 0, g.ankle_height], atol=1e-12
        )


def test_sensors_and_camera(built):
    m, _ = built
    kinds = {m.sensor(i).name: m.sensor_type[i] for i in range(m.nsensor)}
    assert kinds["imu_gyro"] == mujoco.mjtSensor.mjSENS_GYRO
    assert kinds["imu_accelerometer"] == mujoco.mjtSensor.mjSENS_ACCELEROMETER
    assert kinds["left_foot_touch"] == kinds["right_foot_touch"] == mujoco.mjtSensor.mjSENS_TOUCH
    imu = m.site("imu")
    assert m.site_bodyid[imu.id] == m.body("pelvis").id
    np.testing.assert_allclose(m.site_pos[imu.id], 0)
    assert m.camera("track").id >= 0


def test_flat_terrain_is_a_floor_only(robot):
    m = mdl.compile_model(robot)
    assert m.geom("floor").id >= 0
    assert not [m.geom(i).name for i in range(m.ngeom) if m.geom(i).name.startswith("terrain_")]


def test_platform_terrain_box():
    setup = load_config(SIM_CONFIGS / "platform_3cm.toml")
    m = mdl.compile_model(setup.robot, setup.config.terrain)
    names = [m.geom(i).name for i in range(m.ngeom) if m.geom(i).name.startswith("terrain_")]
    assert names == ["terrain_0"]
    g = m.geom("terrain_0").id
    pos, size = m.geom_pos[g], m.geom_size[g]
    assert pos[0] - size[0] == pytest.approx(1.5)  # up at x = 1.5
    assert pos[0] + size[0] == pytest.approx(2.5)  # down at x = 2.5
    assert pos[2] + size[2] == pytest.approx(0.03)  # 3 cm high
    assert pos[2] - size[2] == pytest.approx(0.0)
    assert m.geom_pos[m.geom("floor").id][2] == 0.0
    assert setup.config.terrain.height_at(2.0) == pytest.approx(0.03)
    assert setup.config.terrain.height_at(2.6) == 0.0


def test_drop_terrain_lowers_the_floor():
    setup = load_config(SIM_CONFIGS / "drop_3cm.toml")
    m = mdl.compile_model(setup.robot, setup.config.terrain)
    assert m.geom_pos[m.geom("floor").id][2] == pytest.approx(-0.03)
    g = m.geom("terrain_0").id
    pos, size = m.geom_pos[g], m.geom_size[g]
    assert pos[0] + size[0] == pytest.approx(1.5)  # the start level ends at the drop
    assert pos[2] + size[2] == pytest.approx(0.0)  # and is at z = 0
    assert pos[2] - size[2] == pytest.approx(-0.03)


def test_stairs_add_up(write_config):
    body = (
        "[[terrain.steps]]\nx = 1.0\nheight = 0.02\n"
        "[[terrain.steps]]\nx = 1.3\nheight = 0.02\nlength = 0.5\n"
        "[[terrain.steps]]\nx = 3.0\nheight = -0.05\n"
    )
    t = load_config(write_config(body)).config.terrain
    assert [(a, b, za) for a, b, za, zb in t.surface() if za == zb] == [
        (-5.0, 1.0, 0.0),
        (1.0, 1.3, 0.02),
        (1.3, 1.8, 0.04),
        (1.8, 3.0, 0.02),
        (3.0, 20.0, pytest.approx(-0.03)),
    ]
    floor, boxes = mdl.terrain_boxes(t)
    assert floor == pytest.approx(-0.03)
    spans = [(b.pos[0] - b.size[0], b.pos[0] + b.size[0]) for b in boxes]
    np.testing.assert_allclose(spans, [(-5.0, 1.0), (1.0, 1.3), (1.3, 1.8), (1.8, 3.0)])


def test_model_cli_writes_xml(tmp_path):
    out = tmp_path / "biped.xml"
    platform = SIM_CONFIGS / "platform_3cm.toml"
    assert mdl.main(["--robot", str(ROBOT), "--config", str(platform), "--out", str(out)]) == 0
    text = out.read_text()
    assert '<compiler angle="radian"' in text
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.geom("terrain_0").id >= 0 and m.nu == 12


def test_kinematics_tool(robot):
    g = robot.geometry
    kin = Kinematics(str(ROBOT))
    bent = [0, 0, -0.4, 0.8, -0.4, 0] * 2
    out = io.StringIO()
    serve(kin, [json.dumps([0.0] * 12) + "\n", "\n", json.dumps(bent) + "\n"], out)
    lines = [json.loads(x) for x in out.getvalue().splitlines()]
    assert len(lines) == 2
    straight, knees = lines
    assert set(straight) == {"left_sole", "right_sole", "left_ankle", "right_ankle"}
    leg = g.thigh_length + g.shank_length
    np.testing.assert_allclose(straight["left_ankle"], [0, g.hip_offset_y, -leg], atol=1e-12)
    np.testing.assert_allclose(
        straight["right_sole"], [0, -g.hip_offset_y, -leg - g.ankle_height], atol=1e-12
    )
    z = -(g.thigh_length + g.shank_length) * math.cos(0.4)
    np.testing.assert_allclose(knees["left_ankle"], [0, g.hip_offset_y, z], atol=1e-12)
    # A pitched foot: hip pitch -0.3 alone swings the whole straight leg forward.
    pts = kin.points([0, 0, -0.3, 0, 0, 0] + [0] * 6)
    assert pts["left_sole"][0] == pytest.approx((leg + g.ankle_height) * math.sin(0.3))
    with pytest.raises(ValueError, match="12 finite numbers"):
        serve(kin, ["[1, 2]\n"], io.StringIO())


def test_kinematics_cli_answers_line_by_line(env):
    """The protocol the controller's FK test uses: one JSON line out per JSON line in."""
    p = subprocess.Popen(
        [PYTHON, "-m", "sim_host.simulation.kinematics", "--robot", str(ROBOT)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        p.stdin.write(json.dumps([0.0] * 12) + "\n")
        p.stdin.flush()
        first = json.loads(p.stdout.readline())  # answered before stdin is closed
        assert first["left_sole"] == pytest.approx([0.0, 0.09, -0.67])
        p.stdin.write("[0,0,0,0.5,0,0,0,0,0,0,0,0]\n")
        p.stdin.close()
        second = json.loads(p.stdout.readline())
        assert second["right_ankle"] == pytest.approx([0.0, -0.09, -0.6])
        assert second["left_ankle"][0] < -0.05  # knee flexion moves the shank backwards
        assert p.wait(timeout=30) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stdout.close()
        p.stderr.close()


def test_payload_is_welded_to_the_torso_at_its_offset(write_config):
    from sim_host.simulation.plant import Simulation

    setup = load_config(write_config("[payload]\nmass = 5.0\noffset = [-0.05, 0.02, 0.35]\n"))
    sim = Simulation(setup)
    m, d = sim.model, sim.data
    body = m.body(mdl.PAYLOAD_BODY)
    assert m.body_parentid[body.id] == m.body("torso").id
    assert m.body_jntnum[body.id] == 0  # rigidly attached
    assert body.mass[0] == 5.0
    pelvis = m.body("pelvis").id
    assert m.body_subtreemass[pelvis] == pytest.approx(setup.robot.mass.total() + 5.0)
    np.testing.assert_allclose(
        d.xipos[body.id] - d.xpos[pelvis], [-0.05, 0.02, 0.35], atol=1e-12
    )  # upright at the start: torso frame = world axes
    g = m.geom(mdl.PAYLOAD_BODY).id
    assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    # The contact thresholds stay fractions of the robot's own weight ...
    assert sim.mass == pytest.approx(setup.robot.mass.total())
    # ... and the soles carry both once standing.
    sim.servo_hold(np.zeros(12), 3000.0, 60.0)
    for _ in range(500):
        sim.step()
    assert sum(sim.sample.foot_force) == pytest.approx((sim.mass + 5.0) * 9.81, rel=0.02)


def test_friction_applies_to_every_terrain_geom(write_config):
    body = (
        "[physics]\nfriction = 0.4\n"
        "[[terrain.steps]]\nx = 1.0\nheight = 0.02\n"
        "[[terrain.stairs]]\nx = 2.0\ncount = 3\nrise = 0.02\nrun = 0.3\nlanding = 0.6\n"
        "[[terrain.ramps]]\nx = 5.0\nlength = 1.0\nslope = 5.0\n"
        "[[terrain.rough]]\nx = 7.0\nlength = 1.0\namplitude = 0.01\ncell = 0.1\nseed = 3\n"
    )
    setup = load_config(write_config(body))
    m = mdl.compile_model(setup.robot, setup.config.terrain, setup.config.physics)
    world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
    assert len(world) > 100  # floor, level boxes, ramp, the rough blocks
    for g in world:
        assert m.geom_friction[g][0] == 0.4, m.geom(g).name
    for name in mdl.FOOT_GEOMS:
        assert m.geom_friction[m.geom(name).id][0] == 0.4
