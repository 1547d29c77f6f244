"""Stairs, ramps and rough ground: they compile, sit where configured (ray casts onto the
compiled model), join the level ground without a gap, and the rough ground follows its seed."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from helpers import SIM_CONFIGS

from sim_host.simulation import model as mdl
from sim_host.simulation import terrain as ground
from sim_host.simulation.config import load_config
from sim_host.simulation.plant import Simulation

#: Ray casts must find the configured height to this (m): the geoms are placed from the same
#: floats, so only rounding in MuJoCo's ray-box test remains.
RAY_TOL = 1e-9


def compiled(setup):
    cfg = setup.config
    m = mdl.compile_model(setup.robot, cfg.terrain, cfg.physics, cfg.payload)
    d = mujoco.MjData(m)
    d.qpos[0:3] = (-4.0, 0.0, 3.0)  # the robot out of the rays' way
    mujoco.mj_forward(m, d)
    return m, d


def ground_z(m, d, x: float, y: float = 0.0) -> float:
    """Height of the first static surface straight below (x, y, 2)."""
    geom = np.zeros(1, dtype=np.int32)
    dist = mujoco.mj_ray(m, d, np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geom)
    assert dist >= 0, f"no ground at x = {x}"
    assert m.geom_bodyid[geom[0]] == 0, "the ray hit the robot"
    return 2.0 - dist


def probe_xs(terrain, step: float = 0.01, near: float = 0.004) -> np.ndarray:
    """x positions along the profile, with a fine comb around every junction."""
    x0, x1 = 0.31, terrain.extent[1] - 0.01
    xs = list(np.arange(x0, x1, step))
    for a, _, _, _ in terrain.surface():
        if x0 < a < x1:
            xs.extend(a + np.linspace(-near, near, 17))
    return np.array(sorted(xs))


def check_profile(setup, ys=(0.0, 0.6, -1.2)) -> None:
    m, d = compiled(setup)
    t = setup.config.terrain
    edges = [a for a, _, _, _ in t.surface()]
    for y in ys:
        for x in probe_xs(t):
            if min(abs(x - e) for e in edges) < 1e-7:
                continue  # exactly on a step's edge the ray may hit either level
            assert ground_z(m, d, x, y) == pytest.approx(t.height_at(x), abs=RAY_TOL), (x, y)


def test_stairs_up_landing_down(write_config):
    body = "[[terrain.stairs]]\nx = 1.0\ncount = 3\nrise = 0.02\nrun = 0.3\nlanding = 0.6\n"
    setup = load_config(write_config(body))
    t = setup.config.terrain
    z = pytest.approx
    assert t.surface() == [
        (-5.0, 1.0, 0.0, 0.0),
        (1.0, 1.3, 0.02, 0.02),
        (1.3, 1.6, z(0.04), z(0.04)),
        (1.6, z(2.2), z(0.06), z(0.06)),  # the landing
        (z(2.2), z(2.5), z(0.04), z(0.04)),
        (z(2.5), z(2.8), 0.02, 0.02),
        (z(2.8), 20.0, 0.0, 0.0),
    ]
    check_profile(setup)


def test_stairs_down_to_the_end(write_config):
    body = "[[terrain.stairs]]\nx = 1.2\ncount = 4\nrise = -0.025\nrun = 0.25\n"
    setup = load_config(write_config(body))
    t = setup.config.terrain
    assert t.height_at(1.1) == 0.0
    assert t.height_at(1.3) == pytest.approx(-0.025)
    assert t.height_at(5.0) == pytest.approx(-0.1)
    floor, _ = ground.boxes(t)
    assert floor == pytest.approx(-0.1)
    check_profile(setup)


def test_several_flights_and_steps_add_up(write_config):
    body = (
        "[[terrain.steps]]\nx = 0.8\nheight = 0.01\n"
        "[[terrain.stairs]]\nx = 1.5\ncount = 2\nrise = 0.03\nrun = 0.4\n"
        "[[terrain.stairs]]\nx = 4.0\ncount = 2\nrise = -0.03\nrun = 0.4\n"
    )
    setup = load_config(write_config(body))
    t = setup.config.terrain
    assert t.height_at(3.0) == pytest.approx(0.07)
    assert t.height_at(6.0) == pytest.approx(0.01)
    check_profile(setup)


@pytest.mark.parametrize(
    "ramps",
    [
        [(1.0, 1.0, 5.0)],  # up, then level at the top to the end
        [(1.0, 1.0, -8.0)],  # down to the end
        [(1.0, 1.0, 8.0), (2.5, 1.0, -8.0)],  # a hill with a level top
        [(1.0, 0.8, -6.0), (1.8, 0.8, 6.0)],  # a V: down, straight up again
        [(1.0, 0.8, 4.0), (1.8, 0.8, 7.0)],  # steeper: a valley between two slopes
    ],
)
def test_ramps_join_the_level_ground(write_config, ramps):
    body = "".join(f"[[terrain.ramps]]\nx = {x}\nlength = {n}\nslope = {s}\n" for x, n, s in ramps)
    setup = load_config(write_config(body))
    t = setup.config.terrain
    x, length, slope = ramps[0]
    top = length * math.tan(math.radians(slope))
    assert t.height_at(x + length / 2) == pytest.approx(top / 2)
    check_profile(setup)


def test_ramp_beside_steps(write_config):
    """A rise, level ground, a ramp up, level ground, a drop: each piece where configured."""
    body = (
        "[[terrain.steps]]\nx = 0.8\nheight = 0.03\nlength = 3.0\n"
        "[[terrain.ramps]]\nx = 1.5\nlength = 1.0\nslope = 5.0\n"
        "[[terrain.steps]]\nx = 3.0\nheight = -0.05\n"
    )
    setup = load_config(write_config(body))
    t = setup.config.terrain
    assert t.height_at(1.0) == pytest.approx(0.03)
    assert t.height_at(2.8) == pytest.approx(0.03 + math.tan(math.radians(5)))
    check_profile(setup)


def test_ramp_box_top_lies_on_the_slope(write_config):
    setup = load_config(write_config("[[terrain.ramps]]\nx = 1.0\nlength = 1.0\nslope = 6.0\n"))
    m, _ = compiled(setup)
    ramp = [i for i in range(m.ngeom) if m.geom_bodyid[i] == 0 and np.any(m.geom_quat[i][1:])]
    assert len(ramp) == 1
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[ramp[0]])
    normal = rot.reshape(3, 3)[:, 2]
    assert math.degrees(math.atan2(-normal[0], normal[2])) == pytest.approx(6.0, abs=1e-12)


def test_rough_ground_follows_its_seed(write_config):
    patch = "[[terrain.rough]]\nx = 1.0\nlength = 1.0\nwidth = 0.6\namplitude = 0.01\ncell = 0.1\n"
    a = load_config(write_config(patch + "seed = 7\n", name="a.toml"))
    b = load_config(write_config(patch + "seed = 7\n", name="b.toml"))
    c = load_config(write_config(patch + "seed = 8\n", name="c.toml"))
    xml = [mdl.build_mjcf(s.robot, s.config.terrain) for s in (a, b, c)]
    assert xml[0] == xml[1]
    assert xml[0] != xml[2]
    r = a.config.terrain.rough[0]
    h = ground.rough_heights(r)
    assert h.shape == (10, 6)
    assert np.all(np.abs(h) <= 0.01) and h.max() > 0.005 and h.min() < -0.005
    m, d = compiled(a)
    assert m.geom_pos[m.geom("floor").id][2] == pytest.approx(-0.01)  # room for the low blocks
    for i in range(10):
        for j in range(6):
            x, y = 1.0 + (i + 0.5) * 0.1, -0.3 + (j + 0.5) * 0.1
            assert ground_z(m, d, x, y) == pytest.approx(h[i, j], abs=RAY_TOL)
    # Level beside the patch, before and after it, and the start area as it was.
    for x, y in [(1.5, 0.5), (1.5, -1.9), (0.9, 0.0), (2.1, 0.2), (0.0, 0.0)]:
        assert ground_z(m, d, x, y) == pytest.approx(0.0, abs=RAY_TOL), (x, y)


def test_rough_ground_on_a_raised_level(write_config):
    body = (
        "[[terrain.steps]]\nx = 0.5\nheight = 0.04\n"
        "[[terrain.rough]]\nx = 1.0\nlength = 0.5\nwidth = 4.0\namplitude = 0.02\ncell = 0.05\n"
        "seed = 1\n"
    )
    setup = load_config(write_config(body))
    m, d = compiled(setup)
    h = ground.rough_heights(setup.config.terrain.rough[0])
    assert h.shape == (10, 80)
    assert ground_z(m, d, 1.025, -1.975) == pytest.approx(0.04 + h[0, 0], abs=RAY_TOL)
    assert ground_z(m, d, 1.475, 1.975) == pytest.approx(0.04 + h[9, 79], abs=RAY_TOL)
    assert ground_z(m, d, 0.9, 0.0) == pytest.approx(0.04, abs=RAY_TOL)
    assert not [m.geom(i).name for i in range(m.ngeom) if "side" in m.geom(i).name]


@pytest.mark.parametrize("cell", [0.05, 0.02])
def test_standing_on_rough_ground_keeps_every_contact(cell):
    """The sole load cells see every contact on rough ground, down to the finest blocks allowed
    (2 cm: dozens of contacts under a sole as it lands)."""
    setup = load_config(SIM_CONFIGS / "rough.toml")
    r = dataclasses.replace(setup.config.terrain.rough[0], cell=cell, seed=2)
    cfg = dataclasses.replace(
        setup.config, terrain=dataclasses.replace(setup.config.terrain, rough=(r,))
    )
    sim = Simulation(dataclasses.replace(setup, config=cfg))
    d = sim.data
    d.qpos[0] = r.x + r.length / 2
    d.qpos[2] += 0.03
    mujoco.mj_forward(sim.model, d)
    sim.servo_hold(np.zeros(12), 3000.0, 60.0)
    most = 0
    for _ in range(600):
        sim.step()
        assert not sim.load_cells.overflow()
        most = max(most, *(int(d.sensordata[a]) for a in sim.load_cells._found))
    s = sim.sample
    assert most > 4  # more than a flat sole's four corners
    for foot in (0, 1):
        assert sum(s.foot_corner_force[4 * foot : 4 * foot + 4]) == pytest.approx(
            s.foot_force[foot], rel=1e-9
        )
    assert sum(s.foot_force) > 0.8 * sim.weight


@pytest.mark.parametrize("name", ["stairs.toml", "ramp.toml", "rough.toml", "push.toml"])
def test_example_configs_compile(name):
    setup = load_config(SIM_CONFIGS / name)
    Simulation(setup)


def test_rough_patch_at_a_ramps_foot(write_config):
    """The ramp's box reaches under the level ground at its foot, but not into the blocks of a
    rough patch that ends there: every block shows its own height."""
    body = (
        "[[terrain.rough]]\nx = 1.0\nlength = 0.5\nwidth = 0.4\namplitude = 0.02\ncell = 0.05\n"
        "seed = 4\n[[terrain.ramps]]\nx = 1.5\nlength = 1.0\nslope = 8.0\n"
    )
    setup = load_config(write_config(body))
    m, d = compiled(setup)
    h = ground.rough_heights(setup.config.terrain.rough[0])
    for j in range(h.shape[1]):
        y = -0.2 + (j + 0.5) * 0.05
        for x in (1.476, 1.499):  # the last block, up to the ramp's foot
            assert ground_z(m, d, x, y) == pytest.approx(h[-1, j], abs=RAY_TOL), (x, y)
    for x in np.linspace(1.5005, 2.49, 50):
        assert ground_z(m, d, x, 0.0) == pytest.approx(
            setup.config.terrain.height_at(x), abs=RAY_TOL
        )
