"""The figure scripts' spec files: typed, validated (errors name the field), drawn end to end."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest
from helpers import PYTHON, REPO, SIM_CONFIGS

from sim_host import wire
from sim_host.figures.spec import KINDS, Fig3, Strip, load_spec, parse_spec
from sim_host.simulation.strict_toml import ConfigError

PNG = b"\x89PNG\r\n\x1a\n"


def write(path: Path, spec: dict) -> Path:
    path.write_text(json.dumps(spec))
    return path


def strip_spec(**over) -> dict:
    spec = {
        "format": 1,
        "kind": "strip",
        "out": "fig4.png",
        "width": 64,
        "height": 48,
        "rows": [
            {
                "label": "poses",
                "telemetry": "poses.csv",
                "sim_config": str(SIM_CONFIGS / "flat.toml"),
                "snapshots": [{"time": 0.0, "caption": "first"}, {"time": 1.0}],
            }
        ],
    }
    spec.update(over)
    return spec


def test_a_spec_parses_into_its_kind_with_paths_relative_to_the_file(tmp_path):
    spec = load_spec(write(tmp_path / "fig4.spec.json", strip_spec()))
    assert isinstance(spec, Strip)
    assert spec.out == str(tmp_path / "fig4.png")
    row = spec.rows[0]
    assert row.telemetry == str(tmp_path / "poses.csv")
    assert row.sim_config == str(SIM_CONFIGS / "flat.toml")  # absolute stays
    assert [s.time for s in row.snapshots] == [0.0, 1.0]
    assert [s.caption for s in row.snapshots] == ["first", ""]
    assert spec.camera == "above"


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (lambda s: s.pop("kind"), "kind", "missing required field"),
        (lambda s: s.update(kind="pie"), "kind", '"strip"'),
        (lambda s: s.update(format=2), "format", "format 1"),
        (lambda s: s.update(colour="red"), "colour", "unknown field"),
        (lambda s: s.update(width=8), "width", "out of range"),
        (lambda s: s.update(rows=[]), "rows", "at least one row"),
        (lambda s: s["rows"][0].pop("sim_config"), "rows[0].sim_config", "missing required"),
        (
            lambda s: s["rows"][0]["snapshots"][1].update(time="1.0"),
            "rows[0].snapshots[1].time",
            "expected a number, got a string",
        ),
        (
            lambda s: s["rows"][0]["snapshots"][0].update(time=float("nan")),
            "rows[0].snapshots[0].time",
            "finite",
        ),
    ],
)
def test_a_bad_spec_names_the_file_and_the_field(tmp_path, change, field, words):
    spec = strip_spec()
    change(spec)
    path = write(tmp_path / "bad.spec.json", spec)
    with pytest.raises(ConfigError) as e:
        load_spec(path)
    assert e.value.field == field, str(e.value)
    assert words in str(e.value) and str(path) in str(e.value)


def test_not_json_and_not_an_object_are_errors(tmp_path):
    (tmp_path / "a.json").write_text("{format: 1")
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_spec(tmp_path / "a.json")
    with pytest.raises(ConfigError, match="expected a JSON object"):
        parse_spec([1], "b.json")
    with pytest.raises(ConfigError, match="file not found"):
        load_spec(tmp_path / "missing.json")


def test_every_kind_requires_its_output():
    for kind in KINDS:
        with pytest.raises(ConfigError) as e:
            parse_spec({"format": 1, "kind": kind}, "x.json")
        assert (e.value.field, e.value.message) == ("out", "missing required field"), kind


def run_spec(path: Path) -> subprocess.CompletedProcess:
    env = {"PYTHONPATH": str(REPO / "sim_host" / "src"), "MUJOCO_GL": "egl", "PATH": "/usr/bin"}
    return subprocess.run(
        [PYTHON, "-m", "sim_host.figures", "--spec", str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def test_the_entry_point_draws_fig3_and_refuses_a_bad_spec_with_exit_2(tmp_path):
    errors = tmp_path / "errors.csv"
    with open(errors, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step_length", "speed", "kin_rmse_mean"])
        for s in (0.1, 0.2):
            for v in (0.2, 0.3):
                w.writerow([s, v, 0.01 * s / v])
    spec = {
        "format": 1,
        "kind": "fig3",
        "out": "fig3.png",
        "errors": "errors.csv",
        "base_step": 0.2,
        "base_speed": 0.3,
    }
    assert isinstance(parse_spec(spec, "x"), Fig3)
    r = run_spec(write(tmp_path / "fig3.spec.json", spec))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fig3.png").read_bytes().startswith(PNG)
    spec["scale"] = "big"
    r = run_spec(write(tmp_path / "bad.spec.json", spec))
    assert r.returncode == 2
    assert "bad.spec.json: scale: expected a number, got a string" in r.stderr, r.stderr


def test_a_strip_renders_one_picture_per_snapshot(tmp_path):
    from PIL import Image

    header = ["t", "pelvis_x", "pelvis_y", "pelvis_z", "roll", "pitch", "yaw"]
    header += [f"q_{n}" for n in wire.JOINT_NAMES]
    with open(tmp_path / "poses.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for t in (0, 1):
            w.writerow([t, 0.1 * t, 0, 0.7, 0, 0, 0] + [0.0] * wire.JOINT_COUNT)
    r = run_spec(write(tmp_path / "fig4.spec.json", strip_spec()))
    assert r.returncode == 0, r.stderr
    with Image.open(tmp_path / "fig4.png") as img:
        assert img.size == (2 * 64, 48)
