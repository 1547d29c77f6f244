"""Sole load cells: the four corners add up to the sole's force and give its centre of pressure."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from helpers import SIM_CONFIGS

from sim_host.simulation import model as mdl
from sim_host.simulation.config import Initial, load_config
from sim_host.simulation.plant import Simulation
from sim_host.simulation.sole import CONTACT_SLOTS

#: Stand-in PD hold of the joints (the gains the prototype walked with).
KP, KD = 3000.0, 60.0
#: Corner positions in the sole frame as multiples of (hx, hy), wire order FL, FR, RL, RR.
CORNER_SIGNS = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)


def reference_corners(sim: Simulation, foot: int) -> tuple[np.ndarray, np.ndarray]:
    """The corners computed the slow, obvious way: every contact of the foot's geom through
    mj_contactForce, its point in the sole frame, clamped, shared bilinearly. Also returns the
    force-weighted centre of the clamped contact points (the centre of pressure)."""
    m, d = sim.model, sim.data
    g = m.geom(mdl.FOOT_GEOMS[foot]).id
    hx, hy = m.geom_size[g][:2]
    frame = d.geom_xmat[g].reshape(3, 3)
    corners = np.zeros(4)
    moment = np.zeros(2)
    total = 0.0
    wrench = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if g not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(m, d, i, wrench)
        f = wrench[0]
        x, y, _ = frame.T @ (c.pos - d.geom_xpos[g])
        x, y = min(max(x, -hx), hx), min(max(y, -hy), hy)
        u, v = (hx + x) / (2 * hx), (hy + y) / (2 * hy)
        corners += f * np.array([u * v, u * (1 - v), (1 - u) * v, (1 - u) * (1 - v)])
        moment += f * np.array([x, y])
        total += f
    cop = moment / total if total > 0 else np.full(2, np.nan)
    return corners, cop


def contact_xs(sim: Simulation, foot: int) -> list[float]:
    """x of each of the foot's contact points in the sole frame."""
    m, d = sim.model, sim.data
    g = m.geom(mdl.FOOT_GEOMS[foot]).id
    frame = d.geom_xmat[g].reshape(3, 3)
    return [
        float((frame.T @ (c.pos - d.geom_xpos[g]))[0])
        for c in (d.contact[i] for i in range(d.ncon))
        if g in (c.geom1, c.geom2)
    ]


def corners_of(sim: Simulation, foot: int) -> np.ndarray:
    return np.array(sim.sample.foot_corner_force[4 * foot : 4 * foot + 4])


def cop_of_corners(sim: Simulation, corners: np.ndarray) -> np.ndarray:
    g = sim.model.geom(mdl.FOOT_GEOMS[0]).id
    half = sim.model.geom_size[g][:2]
    return (corners @ (CORNER_SIGNS * half)) / corners.sum()


def standing(setup, x: float = 0.0, lift: float = 0.0, steps: int = 400) -> Simulation:
    """The robot with straight legs at pelvis x, ``lift`` above its soles' ground, under the
    stand-in hold, after ``steps`` steps. The last step stops before the next step's first half
    (mj_step1), so MjData's contacts are still those the sample's forces came from."""
    sim = Simulation(setup)
    d = sim.data
    d.qpos[0], d.qpos[2] = x, sim.setup.robot.standing_hip_height + lift
    mujoco.mj_forward(sim.model, d)
    sim.servo_hold(np.zeros(12), KP, KD)
    for _ in range(steps - 1):
        sim.step()
    sim.advance()
    sim.fill()
    return sim


def check_against_reference(sim: Simulation) -> None:
    for foot in (0, 1):
        ref, _ = reference_corners(sim, foot)
        got = corners_of(sim, foot)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)
        assert got.sum() == pytest.approx(sim.sample.foot_force[foot], rel=1e-12, abs=1e-9)


def test_flat_feet_corners_sum_to_the_sole_force_and_give_the_cop():
    sim = standing(load_config(SIM_CONFIGS / "flat.toml"))
    assert not sim.load_cells.overflow()
    check_against_reference(sim)
    s = sim.sample
    assert sum(s.foot_force) == pytest.approx(sim.weight, rel=0.02)  # at rest
    for foot in (0, 1):
        c = corners_of(sim, foot)
        assert np.all(c > 0.1 * c.sum() / 4)  # every corner bears load
        _, ref_cop = reference_corners(sim, foot)
        cop = cop_of_corners(sim, c)
        np.testing.assert_allclose(cop, ref_cop, atol=1e-12)
        # The body stands over the ankles, which sit 2 cm behind the sole's centre
        # (foot_centre_x): the pressure centre lies behind the sole's centre, near the ankle.
        fx = sim.setup.robot.geometry.foot_centre_x
        assert -fx - 0.01 < cop[0] < 0.0
        assert abs(cop[1]) < 0.01


@pytest.mark.parametrize(
    ("height", "edge_in_sole", "supported"),
    [
        # A rise at x = 1: the soles stand on the upper level with 6 cm of heel overhanging.
        (0.05, -0.05, "front"),
        # A drop at x = 1: the soles stand on the upper level with 10 cm of toe overhanging.
        (-0.05, 0.01, "rear"),
    ],
)
def test_sole_on_an_edge(write_config, height, edge_in_sole, supported):
    edge = 1.0
    setup = load_config(write_config(f"[[terrain.steps]]\nx = {edge}\nheight = {height}\n"))
    g = setup.robot.geometry
    # Pelvis x that puts the edge at edge_in_sole in the sole frame (sole centre = pelvis x +
    # foot_centre_x with straight legs).
    x = edge - edge_in_sole - g.foot_centre_x
    upper = max(height, 0.0)
    sim = standing(setup, x=x, lift=upper, steps=600)
    assert abs(sim.data.qpos[0] - x) < 0.01, "the robot did not stay where it was put"
    check_against_reference(sim)
    for foot in (0, 1):
        c = corners_of(sim, foot)
        assert c.sum() > 0.3 * sim.weight
        cop = cop_of_corners(sim, c)
        _, ref_cop = reference_corners(sim, foot)
        np.testing.assert_allclose(cop, ref_cop, atol=1e-12)
        # The centre of pressure lies on the supported part of the sole, and off the centre
        # it has when standing flat (about the ankle, 2 cm behind the sole's centre).
        hx = sim.model.geom_size[sim.model.geom(mdl.FOOT_GEOMS[foot]).id][0]
        xs = contact_xs(sim, foot)
        if supported == "front":  # heel in the air: the load is ahead of the edge
            assert edge_in_sole < cop[0] <= hx
            assert min(xs) > edge_in_sole - 1e-3  # no contact on the overhanging heel
        else:  # toe in the air: the load is behind the edge
            assert -hx <= cop[0] < edge_in_sole
            assert max(xs) < edge_in_sole + 1e-3


def test_feet_in_the_air_read_zero():
    setup = load_config(SIM_CONFIGS / "flat.toml")
    cfg = dataclasses.replace(setup.config, initial=Initial(height=0.75))
    sim = Simulation(dataclasses.replace(setup, config=cfg))
    assert list(sim.sample.foot_corner_force) == [0.0] * 8
    sim.servo_hold(np.zeros(12), KP, KD)
    for _ in range(20):
        sim.step()
        assert list(sim.sample.foot_corner_force) == [0.0] * 8
        assert list(sim.sample.foot_force) == [0.0, 0.0]


def test_one_foot_lifted_reads_zero_on_that_foot():
    sim = standing(load_config(SIM_CONFIGS / "flat.toml"), steps=300)
    q = np.zeros(12)
    q[2], q[3], q[4] = -0.3, 0.6, -0.3  # left hip, knee, ankle pitch: the left foot lifts
    sim.servo_hold(q, KP, KD)
    for _ in range(120):
        sim.step()
    assert sim.sample.foot_force[0] == 0.0
    assert list(sim.sample.foot_corner_force[0:4]) == [0.0] * 4
    assert sum(sim.sample.foot_corner_force[4:8]) == pytest.approx(sim.sample.foot_force[1])


def test_contact_outside_the_sole_is_clamped_to_it():
    """Synthetic contacts written into the sensor block: one beyond the toe and left of the sole
    goes wholly to the front-left cell; one at the sole's centre is shared equally."""
    sim = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    m, d = sim.model, sim.data
    g = m.geom(mdl.FOOT_GEOMS[0]).id
    hx, hy = m.geom_size[g][:2]
    frame, centre = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
    adr = m.sensor_adr[m.sensor(mdl.CONTACT_SENSORS[0]).id]
    d.sensordata[adr : adr + 2 * 7 * CONTACT_SLOTS] = 0.0
    slot = d.sensordata[adr : adr + 7 * CONTACT_SLOTS].reshape(CONTACT_SLOTS, 7)
    slot[0, 0], slot[0, 1], slot[0, 4:7] = 2, 100.0, centre + frame @ [hx + 0.05, hy + 0.02, 0]
    slot[1, 0], slot[1, 1], slot[1, 4:7] = 2, 40.0, centre
    sim.load_cells.update()
    np.testing.assert_allclose(corners_of(sim, 0), [110.0, 10.0, 10.0, 10.0], atol=1e-9)
    assert list(sim.sample.foot_corner_force[4:8]) == [0.0] * 4


def test_corner_forces_do_not_change_the_physics():
    """The sim host's state trajectory with the load cells filled equals mj_step's alone."""
    a = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    b = Simulation(load_config(SIM_CONFIGS / "flat.toml"))
    for sim in (a, b):
        sim.servo_hold(np.zeros(12), KP, KD)
    for k in range(800):
        q = np.full(12, 0.04 * np.sin(k * 0.02))
        for sim in (a, b):
            sim.servo_hold(q, KP, KD)
        mujoco.mj_step(a.model, a.data)
        b.step()
    assert any(v != 0.0 for v in b.sample.foot_corner_force)
    assert np.array_equal(a.data.qpos, b.data.qpos)
    assert np.array_equal(a.data.qvel, b.data.qvel)


def test_the_contact_sensors_do_not_change_the_physics():
    """The same model without the two contact sensors steps bit for bit alike."""
    setup = load_config(SIM_CONFIGS / "drop_3cm.toml")
    xml = mdl.build_mjcf(setup.robot, setup.config.terrain, setup.config.physics)
    lines = [ln for ln in xml.splitlines() if "<contact name=" in ln]
    assert len(lines) == 2
    bare = "\n".join(ln for ln in xml.splitlines() if "<contact name=" not in ln)
    runs = []
    for text in (xml, bare):
        m = mujoco.MjModel.from_xml_string(text)
        d = mujoco.MjData(m)
        d.qpos[2] = setup.robot.standing_hip_height + 0.01
        m.actuator_biasprm[:, 1], m.actuator_biasprm[:, 2] = -KP, -KD
        traj = []
        for k in range(1500):
            d.ctrl[:] = KP * 0.05 * np.sin(k * 0.01)
            mujoco.mj_step(m, d)
            traj.append(d.qpos.copy())
        assert d.ncon > 0
        runs.append(np.array(traj))
    assert np.array_equal(runs[0], runs[1])
