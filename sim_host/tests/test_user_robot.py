"""Bring your own robot (issue 18): the importer on robots/mini, bad maps, and the sim host
simulating mini's own MJCF."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
from helpers import PYTHON, REPO

from sim_host import wire
from sim_host.simulation.config import load_config
from sim_host.simulation.importer import Imported
from sim_host.simulation.plant import Simulation
from sim_host.simulation.robot_map import load_map
from sim_host.simulation.strict_toml import ConfigError

MINI = REPO / "robots" / "mini"
MJCF = MINI / "mini.xml"
MAP = MINI / "map.toml"
BAD = MINI / "bad"

LEFT = ["l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ankle_pitch", "l_ankle_roll"]
RIGHT = ["r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee", "r_ankle_pitch", "r_ankle_roll"]


def run_importer(*args: str, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PYTHON, "-m", "sim_host.simulation.importer", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )


@pytest.fixture(scope="module")
def report() -> dict:
    return Imported(MJCF, load_map(MAP)).report(fk_samples=200, seed=7)


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """mini compiled by MuJoCo with the pelvis at the origin and every joint at 0: its world
    frame is the pelvis frame."""
    m = mujoco.MjModel.from_xml_path(str(MJCF))
    d = mujoco.MjData(m)
    d.qpos[:] = 0.0
    d.qpos[3] = 1.0
    mujoco.mj_kinematics(m, d)
    return m, d


# ---- the importer ------------------------------------------------------------------------------


def test_the_command_prints_the_report_as_json(env):
    r = run_importer("--mjcf", str(MJCF), "--map", str(MAP), "--fk-samples", "3", env=env)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["schema"] == "dmpwalk.robot_import/1"
    assert out["name"] == "mini" and out["pelvis"] == "pelvis"
    assert len(out["fk_samples"]) == 6
    src = out["source"]
    assert src["mjcf"] == str(MJCF.resolve()) and src["map"] == str(MAP.resolve())
    import hashlib

    assert src["sha256"] == hashlib.sha256(MJCF.read_bytes()).hexdigest()
    assert src["map_sha256"] == hashlib.sha256(MAP.read_bytes()).hexdigest()


def test_masses_and_standing_heights(report):
    # mini.xml's masses by hand: pelvis, torso, head, two arms, two legs (six links each).
    leg = 0.04 + 0.05 + 0.25 + 0.2 + 0.03 + (0.06 + 0.02 + 0.03)
    assert report["total_mass"] == pytest.approx(0.5 + 0.7 + 0.15 + 2 * (0.12 + 0.08) + 2 * leg)
    assert report["leg_mass"] == pytest.approx(leg)
    # Pelvis to sole: 15 + 20 mm of hip offsets, two 110 mm links, 35 mm ankle to sole.
    assert report["standing"]["pelvis_height"] == pytest.approx(0.29)
    assert 0.2 < report["standing"]["com_height"] < report["standing"]["pelvis_height"]


def test_axes_keep_the_models_signs(report):
    axes = {
        j["name"]: j["axis"] for side in ("left", "right") for j in report["legs"][side]["joints"]
    }
    assert [j["name"] for j in report["legs"]["left"]["joints"]] == LEFT
    assert [j["name"] for j in report["legs"]["right"]["joints"]] == RIGHT
    expect = {
        "l_hip_yaw": [0, 0, 1],
        "r_hip_yaw": [0, 0, -1],
        "l_hip_roll": [1, 0, 0],
        "r_hip_roll": [-1, 0, 0],
        "l_hip_pitch": [0, 1, 0],
        "l_knee": [0, -1, 0],
        "r_knee": [0, 1, 0],
        "l_ankle_roll": [1, 0, 0],
        "r_ankle_roll": [-1, 0, 0],
    }
    for name, axis in expect.items():
        assert axes[name] == pytest.approx(axis, abs=1e-12), name


def test_anchors_ranges_and_torque_limits_are_mujocos(report, mj):
    m, d = mj
    for side in ("left", "right"):
        for j in report["legs"][side]["joints"]:
            jid = m.joint(j["name"]).id
            assert j["anchor"] == pytest.approx(d.xanchor[jid], abs=1e-12)
            assert j["axis"] == pytest.approx(d.xaxis[jid], abs=1e-12)
            assert j["range"] == pytest.approx(m.jnt_range[jid])
    # The yaw-roll offset written into mini.xml: 4 mm forward, 3 mm out, 20 mm down.
    left = {j["name"]: j for j in report["legs"]["left"]["joints"]}
    right = {j["name"]: j for j in report["legs"]["right"]["joints"]}
    assert left["l_hip_roll"]["anchor"] == pytest.approx([0.004, 0.048, -0.035])
    assert right["r_hip_roll"]["anchor"] == pytest.approx([0.004, -0.048, -0.035])
    # motor ctrlrange × gear, actuator forcerange, joint actuatorfrcrange (no actuator, and a
    # position servo without a force range): what mini.xml declares.
    limits = [j["torque_limit"] for j in report["legs"]["left"]["joints"]]
    assert limits == pytest.approx([2.0, 4.0, 5.0, 6.0, 4.0, 3.0])


def test_soles(report):
    for side, y in (("left", 0.048), ("right", -0.048)):
        s = report["legs"][side]["sole"]
        assert s["geoms"] == [f"{side[0]}_sole_heel", f"{side[0]}_sole_toe"]
        assert s["reference"] == pytest.approx([0.004, y, -0.29])
        # Heel box from x = −0.045, toe box to x = 0.075 (ankle-link frame, 4 mm ahead).
        assert s["centre"] == pytest.approx([0.004 + 0.015, y, -0.29])
        assert s["length"] == pytest.approx(0.12) and s["width"] == pytest.approx(0.06)


def test_held_joints_and_postures(report):
    held = {h["name"]: h["posture"] for h in report["held"]}
    assert set(held) == {
        "head_yaw",
        "head_pitch",
        "l_shoulder_pitch",
        "l_shoulder_roll",
        "l_elbow",
        "r_shoulder_pitch",
        "r_shoulder_roll",
        "r_elbow",
    }
    assert held["l_shoulder_pitch"] == -0.2 and held["r_elbow"] == -0.4 and held["head_yaw"] == 0


def test_fk_samples_are_mujocos_sole_reference(report, mj):
    """Each sample's reference and foot frame against a site placed at the reference point in
    the foot body of a separately compiled mini, at the sample's joint angles."""
    spec = mujoco.MjSpec.from_file(str(MJCF))
    for side in ("left", "right"):
        ref = report["legs"][side]["sole"]["reference"]
        foot = spec.body(f"{side[0]}_foot")
        d0 = mj[1]
        b = mj[0].body(f"{side[0]}_foot").id
        local = d0.xmat[b].reshape(3, 3).T @ (np.array(ref) - d0.xpos[b])
        foot.add_site(name=f"{side}_ref", pos=local.tolist())
    m = spec.compile()
    d = mujoco.MjData(m)
    samples = report["fk_samples"]
    assert [s["leg"] for s in samples] == ["left"] * 200 + ["right"] * 200
    worst = 0.0
    for s in samples:
        names = LEFT if s["leg"] == "left" else RIGHT
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        for n, q in zip(names, s["q"], strict=True):
            lo, hi = m.jnt_range[m.joint(n).id]
            assert lo <= q <= hi
            d.qpos[m.jnt_qposadr[m.joint(n).id]] = q
        mujoco.mj_kinematics(m, d)
        site = m.site(f"{s['leg']}_ref").id
        worst = max(worst, float(np.max(np.abs(d.site_xpos[site] - s["reference"]))))
        assert np.array(s["rotation"]) == pytest.approx(d.site_xmat[site].reshape(3, 3), abs=1e-12)
    assert worst < 1e-12
    # Seeded: the same draws again, others with another seed.
    again = Imported(MJCF, load_map(MAP)).fk_samples(200, 7)
    assert again == samples
    assert Imported(MJCF, load_map(MAP)).fk_samples(200, 8)[0]["q"] != samples[0]["q"]


@pytest.mark.parametrize(
    ("bad", "field", "words"),
    [
        ("missing_joint", "legs.left.joints[3]", ["'l_knee_pitch'", "not found in mini.xml"]),
        ("free_joint", "legs.right.joints[0]", ["'floating_base'", "free joint", "hinge"]),
        ("wrong_order", "legs.left.joints[3]", ["'l_hip_pitch'", "not a descendant of 'l_knee'"]),
        ("arm_as_leg", "legs.left.joints[1]", ["'l_hip_roll'", "'l_shoulder_pitch'"]),
        ("swapped_legs", "legs.left", ["swapped"]),
        ("five_joints", "legs.right.joints", ["5 joints, expected 6", "ankle roll"]),
        ("sole_not_box", "legs.left.soles[1]", ["'l_shin'", "capsule", "box"]),
        ("sole_off_foot", "legs.right.soles[0]", ["'pelvis'", "'r_foot'", "'r_ankle_roll'"]),
        ("unknown_key", "legs.left.sole", ["unknown key", "soles"]),
        ("hold_leg_joint", "hold.l_knee", ["leg joint"]),
    ],
)
def test_bad_maps_are_refused_by_name(bad, field, words):
    path = BAD / f"{bad}.toml"
    with pytest.raises(ConfigError) as e:
        Imported(MJCF, load_map(path))
    assert e.value.file == str(path)
    assert e.value.field == field
    for w in words:
        assert w in e.value.message, (w, str(e.value))


def test_a_bad_map_exits_2_with_one_line(env):
    path = BAD / "missing_joint.toml"
    r = run_importer("--mjcf", str(MJCF), "--map", str(path), env=env)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().count("\n") == 0
    assert "missing_joint.toml: legs.left.joints[3]" in r.stderr and "'l_knee_pitch'" in r.stderr


def test_a_slide_joint_is_refused(tmp_path):
    """mini with its left knee made a slide joint (a copy, meshes and all)."""
    shutil.copytree(MINI / "meshes", tmp_path / "meshes")
    xml = MJCF.read_text()
    knee = '<joint name="l_knee" axis="0 -1 0" range="-2.2 0"/>'
    assert knee in xml
    xml = xml.replace(knee, '<joint name="l_knee" type="slide" axis="0 0 1" range="-0.02 0"/>')
    # Drop the knee's servo (and its force sensor): the slide is passive.
    xml = "\n".join(
        line
        for line in xml.splitlines()
        if 'joint="l_knee"' not in line and "l_knee_force" not in line
    )
    (tmp_path / "mini.xml").write_text(xml)
    with pytest.raises(ConfigError) as e:
        Imported(tmp_path / "mini.xml", load_map(MAP))
    assert e.value.field == "legs.left.joints[3]"
    assert "'l_knee' is a slide joint; expected a hinge (knee)" in e.value.message


# ---- the sim host on mini's own MJCF ----------------------------------------------------------


#: mini's wire signs, wire order: right hip yaw, right hip roll, left knee, right ankle roll are −1.
SIGNS = [1, 1, 1, -1, 1, 1, -1, -1, 1, 1, 1, -1]


def robot_file(tmp_path: Path, sha256: str | None = None, signs: list[int] = SIGNS) -> Path:
    """A robot file as `dmpwalk robot import` writes it: [source] with paths relative to it, and
    the chains' signs (the rest is the controller's, not read by the sim host)."""
    import hashlib
    import os

    sha = sha256 or hashlib.sha256(MJCF.read_bytes()).hexdigest()
    rel = lambda p: os.path.relpath(p, tmp_path)  # noqa: E731
    text = f'name = "mini"\n[source]\nmjcf = "{rel(MJCF)}"\nmap = "{rel(MAP)}"\nsha256 = "{sha}"\n'
    for k, (side, names) in enumerate((("left", LEFT), ("right", RIGHT))):
        text += f"[chain.{side}]\nsole_length = 0.12\n"
        for i, n in enumerate(names):
            text += f'[[chain.{side}.joint]]\nname = "{n}"\nsign = {signs[6 * k + i]}\n'
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


@pytest.fixture
def mini_sim(tmp_path, write_config):
    return Simulation(load_config(write_config(robot=robot_file(tmp_path))))


def set_hold(sim: Simulation, q: np.ndarray, kp: float, kd: float) -> None:
    c = sim.command
    c.seq, c.mode, c.schema_version = 0, wire.CommandMode.HOLD, wire.SCHEMA_VERSION
    for i in range(12):
        c.q_des[i], c.qd_des[i], c.kp[i], c.kd[i] = q[i], 0.0, kp, kd
    assert sim.check_command() is None
    sim.apply_command(0)


def test_mini_is_wired_to_the_wire(mini_sim):
    sim = mini_sim
    m = sim.model
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    names = [m.actuator(i).name for i in range(m.nu)]
    assert names[:12] == [f"dmpwalk_{n}" for n in wire.JOINT_NAMES]
    assert len(names) == 12 + 8  # the legs, then a hold per arm and head joint
    assert "l_knee" not in names  # the model's own servos are gone
    for i, n in enumerate(LEFT + RIGHT):
        assert m.actuator_trnid[i, 0] == m.joint(n).id
    limits = [2.0, 4.0, 5.0, 6.0, 4.0, 3.0] * 2
    assert [m.actuator_forcerange[i, 1] for i in range(12)] == limits
    assert [j.torque_limit for j in sim.setup.robot.joints] == limits
    assert sim.mass == pytest.approx(3.11)
    assert sim._gather is not None  # the one-gather fill works on a user's layout too
    # Wire signs: the joints whose axes point the other way are turned round in the sim's model,
    # their ranges in the wire's sign.
    joints = sim.setup.robot.joints
    assert [j.sign for j in joints] == SIGNS
    assert joints[3].range == (0.0, 2.2) and joints[9].range == (0.0, 2.2)  # both knees
    assert joints[7].range == (-0.6, 0.4)  # right hip roll: [-0.4, 0.6] about -x
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    canonical = [[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]] * 2
    for n, axis in zip(LEFT + RIGHT, canonical, strict=True):
        assert d.xaxis[m.joint(n).id] == pytest.approx(axis, abs=1e-12), n


def test_the_wire_angle_is_the_signed_model_angle(mini_sim, mj):
    """The sim's turned-round joints at wire angles q put the feet where mini itself puts them
    at sign × q; and the sample reads q back."""
    sim, m0 = mini_sim, mj[0]
    m, d = sim.model, sim.data
    d0 = mujoco.MjData(m0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-0.4, 0.4, 12)
        d.qpos[sim.wiring.free_qpos : sim.wiring.free_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
        d.qpos[sim.wiring.qpos] = q
        mujoco.mj_kinematics(m, d)
        d0.qpos[:] = 0.0
        d0.qpos[3] = 1.0
        for n, qi, s in zip(LEFT + RIGHT, q, SIGNS, strict=True):
            d0.qpos[m0.jnt_qposadr[m0.joint(n).id]] = s * qi
        mujoco.mj_kinematics(m0, d0)
        for foot in ("l_foot", "r_foot"):
            assert d.xpos[m.body(foot).id] == pytest.approx(d0.xpos[m0.body(foot).id], abs=1e-12)
            assert d.xmat[m.body(foot).id] == pytest.approx(d0.xmat[m0.body(foot).id], abs=1e-12)
        sim.fill()
        assert list(sim.sample.q) == pytest.approx(q, abs=0)


def test_mini_stands_still_under_a_hold_command(mini_sim):
    sim = mini_sim
    z0 = sim.sample.pelvis_position[2]
    assert z0 == pytest.approx(0.29)  # the soles just on the ground
    assert list(sim.sample.foot_contact) == [1, 1]
    set_hold(sim, np.zeros(12), kp=30.0, kd=0.5)
    for _ in range(1000):
        sim.step()
    s = sim.sample
    _, x, y, _ = s.pelvis_orientation
    tilt = 2 * math.asin(min(1.0, math.hypot(x, y)))
    assert abs(s.pelvis_position[2] - z0) < 0.005 and tilt < 0.02
    assert math.hypot(s.pelvis_position[0], s.pelvis_position[1]) < 0.005
    assert list(s.foot_contact) == [1, 1] and list(s.touchdown_count) == [0, 0]
    assert sum(s.foot_force) == pytest.approx(sim.weight, rel=0.02)
    for foot in (0, 1):
        assert sum(s.foot_corner_force[4 * foot : 4 * foot + 4]) == pytest.approx(
            s.foot_force[foot]
        )
    assert np.max(np.abs(np.array(s.q))) < 0.01
    assert s.imu_acceleration[2] == pytest.approx(9.81, abs=0.05)
    assert s.time == pytest.approx(1.0)
    held = sim.data.qpos[sim.wiring.held_qpos]
    assert held == pytest.approx(sim.wiring.held_posture, abs=0.02)


def test_mini_holds_seeded_random_crouches(mini_sim):
    """Six crouches drawn from a seeded generator (hip pitch −a, knee 2a, ankle pitch −a with a
    up to 0.5 rad, both legs; hip roll and yaw up to ±0.05): each held for 0.5 s from the
    straight stance, mini stays up on both feet with its pelvis level at the crouch's height."""
    sim = mini_sim
    rng = np.random.default_rng(18)
    for _ in range(6):
        a = rng.uniform(0.0, 0.5)
        q = np.zeros(12)
        for leg in (0, 6):
            q[leg + 0 : leg + 2] = rng.uniform(-0.05, 0.05, 2)
            q[leg + 2], q[leg + 3], q[leg + 4] = -a, 2 * a, -a
        sim.reset()
        set_hold(sim, q, kp=30.0, kd=0.5)
        for _ in range(500):
            sim.step()
        s = sim.sample
        _, x, y, _ = s.pelvis_orientation
        tilt = 2 * math.asin(min(1.0, math.hypot(x, y)))
        assert list(s.foot_contact) == [1, 1], (a, q)
        assert tilt < 0.1, (a, q)
        # Two 110 mm links folded by a: the pelvis lowers by 0.22 (1 − cos a).
        assert s.pelvis_position[2] == pytest.approx(0.29 - 0.22 * (1 - math.cos(a)), abs=0.005)


def test_the_servo_stays_within_minis_torque_limits(mini_sim):
    sim = mini_sim
    set_hold(sim, np.full(12, 0.3), kp=1000.0, kd=1.0)
    sim.step()
    tau = np.abs(np.array(sim.sample.tau))
    limits = np.array([j.torque_limit for j in sim.setup.robot.joints])
    assert np.all(tau <= limits + 1e-9)
    assert np.all(tau >= limits - 1e-9)  # every joint saturates at 300 N·m asked


def test_a_model_with_its_own_ground_is_refused(tmp_path, write_config):
    shutil.copytree(MINI, tmp_path / "mini")
    xml = (tmp_path / "mini" / "mini.xml").read_text()
    xml = xml.replace(
        "<worldbody>", '<worldbody>\n<geom name="ground" type="plane" size="5 5 0.1"/>'
    )
    (tmp_path / "mini" / "mini.xml").write_text(xml)
    import hashlib

    sha = hashlib.sha256(xml.encode()).hexdigest()
    robot = tmp_path / "robot.toml"
    robot.write_text(f'[source]\nmjcf = "mini/mini.xml"\nmap = "mini/map.toml"\nsha256 = "{sha}"\n')
    sim_config = write_config(robot=robot)
    with pytest.raises(ConfigError) as e:
        Simulation(load_config(sim_config))
    assert "own ground (plane 'ground')" in e.value.message


def test_signs_that_disagree_with_the_model_are_refused(tmp_path, write_config):
    bad = robot_file(tmp_path, signs=[1] * 12)
    with pytest.raises(ConfigError) as e:
        load_config(write_config(robot=bad))
    assert e.value.field == "chain.left.joint[3].sign"


def test_a_changed_mjcf_is_refused(tmp_path, write_config):
    bad = robot_file(tmp_path, sha256="0" * 64)
    with pytest.raises(ConfigError) as e:
        load_config(write_config(robot=bad))
    assert e.value.field == "source.sha256" and "dmpwalk robot import" in e.value.message


def test_the_sim_host_process_runs_mini_in_lockstep(tmp_path, write_config, prefix, env):
    """`python -m sim_host --robot <imported robot file>` against a stand-in controller holding
    mini's legs straight: 0.5 s in lockstep, standing at the end."""
    from sim_host.bench.standin import NEVER, StandIn

    sim_config = write_config()  # the built-in robot's config; --robot overrides it, as hil does
    robot = robot_file(tmp_path)
    args = ["--config", str(sim_config), "--robot", str(robot), "--service-prefix", prefix]
    p = subprocess.Popen(
        [PYTHON, "-m", "sim_host", *args, "--duration", "0.5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    ctl = StandIn(prefix, kp=30.0, kd=0.5)
    try:
        deadline = time.monotonic() + 60
        while (ctl.last_seq == NEVER or ctl.last_seq < 500) and time.monotonic() < deadline:
            if not ctl.poll() and p.poll() is not None:
                break
        out, err = p.communicate(timeout=60)
    finally:
        ctl.close()
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    summary = json.loads(out)
    assert summary["steps"] == 500 and summary["holds"] == 0 and summary["rejected"] == 0
    assert "model 3.1 kg" in err
    s = ctl.sample
    assert s.seq == 500 and list(s.foot_contact) == [1, 1]
    assert s.pelvis_position[2] == pytest.approx(0.29, abs=0.005)


def test_a_pelvis_without_joint_and_soles_on_a_welded_plate(tmp_path, write_config):
    """mini varied: no free joint on the pelvis (the sim host adds one) and the left soles in a
    child body welded to the foot (the touch and contact sensors go on that body)."""
    import hashlib

    shutil.copytree(MINI, tmp_path / "mini")
    path = tmp_path / "mini" / "mini.xml"
    xml = path.read_text()
    xml = xml.replace('<freejoint name="floating_base"/>', "")
    start = xml.index('<geom name="l_sole_heel"')
    end = xml.index("</body>", start)
    xml = xml[:start] + '<body name="l_sole_plate">' + xml[start:end] + "</body>" + xml[end:]
    path.write_text(xml)
    robot = tmp_path / "robot.toml"
    sha = hashlib.sha256(xml.encode()).hexdigest()
    robot.write_text(f'[source]\nmjcf = "mini/mini.xml"\nmap = "mini/map.toml"\nsha256 = "{sha}"\n')
    sim = Simulation(load_config(write_config(robot=robot)))
    m = sim.model
    assert m.body(m.site("dmpwalk_left_touch").bodyid[0]).name == "l_sole_plate"
    assert sim.wiring.free_qpos == 0 and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    set_hold(sim, np.zeros(12), kp=30.0, kd=0.5)
    for _ in range(500):
        sim.step()
    s = sim.sample
    assert s.pelvis_position[2] == pytest.approx(0.29, abs=0.005)
    assert s.foot_force[0] == pytest.approx(s.foot_force[1], rel=0.05)
    assert sum(s.foot_force) == pytest.approx(sim.weight, rel=0.02)


def test_a_joint_without_a_model_limit_takes_the_robot_files(tmp_path, write_config):
    """mini with the left ankle pitch's actuatorfrcrange removed: the robot file's [[joint]]
    torque limit (the import's default) applies; without one the actuator is unlimited."""
    import hashlib

    shutil.copytree(MINI, tmp_path / "mini")
    path = tmp_path / "mini" / "mini.xml"
    xml = path.read_text()
    old = 'range="-1.0 0.8" actuatorfrcrange="-4 4"/>'
    assert xml.count(old) == 2
    xml = xml.replace(old, 'range="-1.0 0.8"/>', 1)  # the left leg's comes first
    path.write_text(xml)
    sha = hashlib.sha256(xml.encode()).hexdigest()
    head = f'[source]\nmjcf = "mini/mini.xml"\nmap = "mini/map.toml"\nsha256 = "{sha}"\n'
    joints = "".join(
        f'[[joint]]\nname = "{n}"\ntorque_limit = {7.0 if n == "left_ankle_pitch" else 1.0}\n'
        for n in wire.JOINT_NAMES
    )
    for text, limit in ((head + joints, 7.0), (head, None)):
        robot = tmp_path / "robot.toml"
        robot.write_text(text)
        sim = Simulation(load_config(write_config(robot=robot)))
        assert sim.setup.robot.joints[4].torque_limit == limit
        assert sim.setup.robot.joints[3].torque_limit == 6.0  # the model's wins where it has one
        a = sim.model.actuator("dmpwalk_left_ankle_pitch")
        if limit is None:
            assert not sim.model.actuator_forcelimited[a.id]
        else:
            assert list(sim.model.actuator_forcerange[a.id]) == [-limit, limit]
