"""Bad configs stop the sim host with exit code 2 and a message naming the file and the field."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from helpers import PYTHON, ROBOT, SIM_CONFIGS

from sim_host.__main__ import main
from sim_host.simulation.config import load_config
from sim_host.simulation.robot import load_robot
from sim_host.simulation.strict_toml import ConfigError

RAMP = "[[terrain.ramps]]\n"
STAIRS = "[[terrain.stairs]]\n"
ROUGH = "[[terrain.rough]]\n"
ROUGH_OK = ROUGH + "x = 1.0\nlength = 1.0\namplitude = 0.01\ncell = 0.1\nseed = 1\n"


@pytest.mark.parametrize(
    "name",
    [
        "flat.toml",
        "platform_3cm.toml",
        "drop_3cm.toml",
        "stairs.toml",
        "ramp.toml",
        "rough.toml",
        "push.toml",
        "payload.toml",
    ],
)
def test_shipped_configs_load(name):
    setup = load_config(SIM_CONFIGS / name)
    assert setup.robot.mass.total() == pytest.approx(49.0)
    assert setup.config.pacing.mode == "lockstep"


def test_flat_defaults():
    cfg = load_config(SIM_CONFIGS / "flat.toml").config
    assert cfg.pacing.command_timeout == 0.050
    assert cfg.contact.debounce == 3
    assert cfg.initial.q == (0.0,) * 12
    assert cfg.terrain.surface() == [(-5.0, 20.0, 0.0, 0.0)]


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ("[pacing]\nmode = 'lockstep'\nbogus = 1\n", "pacing.bogus", "unknown field"),
        ("surprise = true\n", "surprise", "unknown field"),
        ("[pacing]\ncommand_timeout = 'fast'\n", "pacing.command_timeout", "expected a number"),
        ("[pacing]\ncommand_timeout = 0.0\n", "pacing.command_timeout", "[0.001, 10] s"),
        ("[pacing]\nmode = 'turbo'\n", "pacing.mode", '"lockstep" | "realtime"'),
        ("[contact]\ndebounce = 2.5\n", "contact.debounce", "expected an integer"),
        ("[contact]\ndebounce = 0\n", "contact.debounce", "[1, 100]"),
        ("[contact]\nthreshold = 0.1\nrelease = 0.2\n", "contact.release", "below threshold"),
        ("[physics]\nsolref = [0.001, 1.0]\n", "physics.solref[0]", "[0.002, 0.1] s"),
        ("[physics]\nsolref = [0.004]\n", "physics.solref", "array of 2 values"),
        ("[initial]\nq = [0.0, 0.0]\n", "initial.q", "12 values"),
        ("[initial]\nq = [0,0,0,-0.5,0,0, 0,0,0,0,0,0]\n", "initial.q[3]", "left_knee"),
        ("[damping_hold]\nkd = -1.0\n", "damping_hold.kd", "[0, 1000]"),
        ("[[terrain.steps]]\nx = 0.1\nheight = 0.02\n", "terrain.steps[0].x", "[0.3, 100] m"),
        ("[[terrain.steps]]\nx = 1.0\nheight = 0.0\n", "terrain.steps[0].height", "no step"),
        ("[[terrain.steps]]\nx = 1.0\nrise = 0.02\n", "terrain.steps[0].rise", "unknown field"),
        ("[terrain.platform]\nx = 1.0\nlength = 1.0\n", "terrain.platform.height", "missing"),
        ("[terrain]\nwidth = true\n", "terrain.width", "expected a number, got a boolean"),
        ("[[pushes]]\nimpulse = 10.0\n", "pushes[0].time", "exactly one of time"),
        (
            "[[pushes]]\nimpulse = 10.0\ntime = 1.0\nphase = { fraction = 0.5 }\n",
            "pushes[0].time",
            "exactly one of time",
        ),
        ("[[pushes]]\nimpulse = 0.0\ntime = 1.0\n", "pushes[0].impulse", "(0, 200] N·s"),
        ("[[pushes]]\nimpulse = 5\ntime = 1\ndirection = 200\n", "pushes[0].direction", "deg"),
        ("[[pushes]]\nimpulse = 5\ntime = 1\nwindow = 0.0015\n", "pushes[0].window", "whole"),
        ("[[pushes]]\nimpulse = 5\ntime = 1\nwindow = 0.8\n", "pushes[0].window", "0.5] s"),
        ("[[pushes]]\nimpulse = 5\ntime = -1\n", "pushes[0].time", "[0, 1e+06] s"),
        (
            "[[pushes]]\nimpulse = 5\nphase = { fraction = 1.0 }\n",
            "pushes[0].phase.fraction",
            "[0, 1)",
        ),
        (
            "[[pushes]]\nimpulse = 5\nphase = { foot = 'middle' }\n",
            "pushes[0].phase.foot",
            '"left" | "right"',
        ),
        ("[[pushes]]\nimpulse = 5\ntime = 1\nangle = 3\n", "pushes[0].angle", "unknown field"),
        ("[payload]\nmass = 0.0\noffset = [0, 0, 0.3]\n", "payload.mass", "(0, 50] kg"),
        ("[payload]\nmass = 5.0\n", "payload.offset", "missing required field"),
        ("[payload]\nmass = 5.0\noffset = [0, 0, 3]\n", "payload.offset[2]", "[-1, 1] m"),
        (RAMP + "x = 1\nlength = 1\nslope = 9\n", "terrain.ramps[0].slope", "[-8, 8] deg"),
        (RAMP + "x = 1\nlength = 1\nslope = 0\n", "terrain.ramps[0].slope", "no ramp"),
        (RAMP + "x = 19.5\nlength = 1\nslope = 3\n", "terrain.ramps[0].length", "terrain's end"),
        (
            RAMP + "x = 1\nlength = 1\nslope = 3\n" + RAMP + "x = 1.5\nlength = 1\nslope = -3\n",
            "terrain.ramps[1].x",
            "may not overlap",
        ),
        (
            RAMP + "x = 1\nlength = 1\nslope = 5\n[[terrain.steps]]\nx = 2\nheight = -0.05\n",
            "terrain.ramps[0]",
            "meets lower ground",
        ),
        (STAIRS + "x = 19\ncount = 5\nrise = 0.02\nrun = 0.3\n", "terrain.stairs[0]", "beyond"),
        (STAIRS + "x = 1\ncount = 3\nrise = 0.0\nrun = 0.3\n", "terrain.stairs[0].rise", "no step"),
        (STAIRS + "x = 1\ncount = 0\nrise = 0.02\nrun = 0.3\n", "terrain.stairs[0].count", "100]"),
        (STAIRS + "x = 1\ncount = 3\nrise = 0.02\nrun = 0.01\n", "terrain.stairs[0].run", "10] m"),
        (STAIRS + "x = 1\ncount = 3\nrise = 0.02\n", "terrain.stairs[0].run", "missing required"),
        (
            "[[terrain.steps]]\nx = 1.5\nheight = 0.02\n" + ROUGH_OK,
            "terrain.rough[0]",
            "not level ground",
        ),
        (ROUGH_OK + "width = 5.0\n", "terrain.rough[0].width", "wider than the terrain"),
        (
            ROUGH + "x = 1\nlength = 10\nwidth = 4\namplitude = 0.01\ncell = 0.02\nseed = 1\n",
            "terrain.rough[0].cell",
            "at most 20000",
        ),
        (
            ROUGH + "x = 1\nlength = 1\namplitude = 0.1\ncell = 0.1\nseed = 1\n",
            "terrain.rough[0].amplitude",
            "(0, 0.05] m",
        ),
        (
            ROUGH + "x = 1\nlength = 1\namplitude = 0.01\ncell = 0.1\nseed = -1\n",
            "terrain.rough[0].seed",
            "out of range",
        ),
        (
            ROUGH + "x = 1\nlength = 1\namplitude = 0.01\ncell = 0.1\n",
            "terrain.rough[0].seed",
            "missing required",
        ),
        (ROUGH_OK + ROUGH_OK, "terrain.rough[1].x", "may not overlap"),
        (ROUGH_OK + "height = 0.1\n", "terrain.rough[0].height", "unknown field"),
    ],
)
def test_bad_field_exit_code_2_names_file_and_field(write_config, capsys, body, field, words):
    path = write_config(body)
    assert main(["--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err
    assert f": {field}:" in err
    assert words in err


def test_missing_robot_field(write_config, capsys):
    path = write_config("[pacing]\nmode = 'lockstep'\n", robot=None)
    assert main(["--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: robot: missing required field" in err


def test_missing_config_file(tmp_path, capsys):
    path = tmp_path / "nope.toml"
    assert main(["--config", str(path)]) == 2
    assert f"{path}: file not found" in capsys.readouterr().err


def test_invalid_toml(write_config, capsys):
    path = write_config("[pacing\n")
    assert main(["--config", str(path)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_missing_robot_file_names_it(write_config, tmp_path, capsys):
    path = write_config("", robot=tmp_path / "robot_missing.toml")
    assert main(["--config", str(path)]) == 2
    assert f"{tmp_path / 'robot_missing.toml'}: file not found" in capsys.readouterr().err


def test_bad_prefix_exit_code_2(write_config, capsys):
    assert main(["--config", str(write_config()), "--service-prefix", "a/b"]) == 2
    assert "--service-prefix" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (("thigh_length = 0.30", "thigh_length = 0.30\nshin = 1.0"), "geometry.shin"),
        (("thigh_length = 0.30", "thigh_length = -0.30"), "geometry.thigh_length"),
        (('name = "left_knee"', 'name = "left_kneecap"'), "joint[3].name"),
        (("torque_limit = 300.0", "torque_limit = 'lots'"), "joint[3].torque_limit"),
        (("range = [0.0, 2.3]", "range = [2.3, 0.0]"), "joint[3].range"),
        (("armature = 0.05 ", "# armature = 0.05 "), "drive.armature"),
    ],
)
def test_bad_robot_toml(tmp_path, edit, field):
    text = ROBOT.read_text()
    old, new = edit
    assert old in text
    bad = tmp_path / "robot.toml"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as e:
        load_robot(bad)
    assert e.value.file == str(bad)
    assert e.value.field == field
    assert str(e.value).startswith(f"{bad}: {field}: ")


def test_config_errors_exit_2_from_the_command_line(write_config, env):
    """The real CLI, as a process: exit code 2 before anything starts."""
    path = write_config("[pacing]\nconnect_timeout = 1e9\n")
    r = subprocess.run(
        [PYTHON, "-m", "sim_host", "--config", str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert f"{path}: pacing.connect_timeout: 1e+09 is out of range; allowed (0, 3600] s" in r.stderr
    assert r.stdout == ""


def test_robot_override(write_config, tmp_path: Path):
    other = tmp_path / "robot2.toml"
    other.write_text(ROBOT.read_text().replace("torso = 22.0", "torso = 25.0"))
    setup = load_config(write_config(), robot_override=other)
    assert setup.robot_path == other
    assert setup.robot.mass.total() == pytest.approx(52.0)
