"""The Ray executor's task and connection checks, without a cluster (tests/sweeps.rs runs the
whole executor against a real local Ray head)."""

from __future__ import annotations

import json
import os
import socket
import stat
import subprocess
import sys
from pathlib import Path

from sim_host.lab import ray_sweep


def job(tmp_path: Path, exe: Path, **over: object) -> dict:
    j = {
        "index": 7,
        "exe": str(exe),
        "cwd": str(tmp_path),
        "dir": str(tmp_path / "trials" / "t1"),
        "prefix": "p-7",
        "spec": '{\n  "name": "t1"\n}',
    }
    j.update(over)
    return j


def fake_trial(tmp_path: Path, body: str) -> Path:
    """An executable standing in for ``dmpwalk``: a shell script given its arguments."""
    exe = tmp_path / "dmpwalk"
    exe.write_text("#!/bin/sh\n" + body)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


def test_a_trial_runs_with_its_spec_prefix_and_parent_and_returns_its_record(tmp_path: Path):
    # The stand-in checks its arguments and the spec text, then writes a record as the real one.
    exe = fake_trial(
        tmp_path,
        'test "$1" = trial && test "$2" = --spec && test "$4" = --out\n'
        'test "$6" = --service-prefix && test "$7" = p-7 && test "$8" = --parent-pid\n'
        'test "$9" = "$PPID" || exit 9\n'
        'grep -q \'"name": "t1"\' "$3" || exit 8\n'
        'echo "trial log line"\n'
        'printf \'{"ok": true}\' > "$5/record.json"\n',
    )
    reply = ray_sweep.run_trial(job(tmp_path, exe))
    assert reply["error"] is None, reply
    assert reply["exit"] == 0, (tmp_path / "trials/t1/trial.log").read_text()
    assert reply["index"] == 7
    assert json.loads(reply["record"]) == {"ok": True}
    assert socket.gethostname() in reply["node"]
    assert "trial log line" in (tmp_path / "trials/t1/trial.log").read_text()


def test_a_stale_record_is_not_returned_for_a_trial_that_wrote_none(tmp_path: Path):
    out = tmp_path / "trials" / "t1"
    out.mkdir(parents=True)
    (out / "record.json").write_text("{}")
    reply = ray_sweep.run_trial(job(tmp_path, fake_trial(tmp_path, "exit 1\n")))
    assert reply["exit"] == 1
    assert reply["record"] is None


def test_a_missing_binary_or_working_directory_is_named(tmp_path: Path):
    reply = ray_sweep.run_trial(job(tmp_path, tmp_path / "nowhere" / "dmpwalk"))
    assert reply["exit"] is None
    assert "the dmpwalk binary" in reply["error"] and "nowhere" in reply["error"]
    exe = fake_trial(tmp_path, "exit 0\n")
    reply = ray_sweep.run_trial(job(tmp_path, exe, cwd=str(tmp_path / "gone")))
    assert "working directory" in reply["error"] and "gone" in reply["error"]


def test_addresses_are_probed_before_ray_is_asked(tmp_path: Path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # Released: nothing listens there.
    assert "no Ray head answers" in ray_sweep.probe(f"127.0.0.1:{port}", 2.0)
    assert "not an address" in ray_sweep.probe("localhost", 2.0)
    assert ray_sweep.probe("auto", 2.0) is None
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        assert ray_sweep.probe(f"127.0.0.1:{s.getsockname()[1]}", 2.0) is None


def test_the_driver_reports_an_unreachable_address_on_its_protocol_and_exits_3(tmp_path: Path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = subprocess.run(
        [sys.executable, "-m", "sim_host.lab.ray_sweep", "--address", f"127.0.0.1:{port}"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"},
    )
    assert p.returncode == ray_sweep.EXIT_UNREACHABLE, p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 1, p.stdout
    message = json.loads(lines[0])
    assert message["event"] == "error" and "no Ray head answers" in message["message"]
