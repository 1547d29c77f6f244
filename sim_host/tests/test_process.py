"""The sim host as a process: signals, SIGKILL and restart, schema mismatch, timeouts."""

from __future__ import annotations

import ctypes
import json
import queue
import signal
import subprocess
import threading
import time

import iceoryx2 as iox2
import pytest
from helpers import PYTHON, SIM_CONFIGS

from sim_host import wire
from sim_host.bench.standin import StandIn
from sim_host.host import ipc

FLAT = str(SIM_CONFIGS / "flat.toml")


class Proc:
    """A sim host subprocess whose stderr lines are collected as they come."""

    def __init__(self, args: list[str], env: dict[str, str]):
        self.p = subprocess.Popen(
            [PYTHON, "-m", "sim_host", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.err: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.p.stderr:
            self.lines.put(line)
        self.p.stderr.close()

    def wait_for(self, text: str, timeout: float = 30.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.p.poll() is not None and self.lines.empty():
                    break
                continue
            self.err.append(line)
            if text in line:
                return line
        raise AssertionError(f"no {text!r} in the sim host's log: {''.join(self.err)}")

    def finish(self, timeout: float = 30.0) -> tuple[int, str, str]:
        try:
            self.p.wait(timeout=timeout)
        finally:
            if self.p.poll() is None:
                self.p.kill()
                self.p.wait()
        out = self.p.stdout.read()
        self.p.stdout.close()
        self._reader.join(5)  # stderr is at EOF: the reader has queued every line
        while not self.lines.empty():
            self.err.append(self.lines.get())
        return self.p.returncode, out, "".join(self.err)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_exits_0_and_releases_the_services(prefix, env, sig):
    p = Proc(["--config", FLAT, "--service-prefix", prefix], env)
    p.wait_for("waiting for the controller")
    p.p.send_signal(sig)
    code, out, err = p.finish()
    assert code == 0, err
    assert f"{sig.name}: stopping" in err
    assert json.loads(out)["exit_code"] == 0
    # The prefix fixture checks that the services are gone.


def test_restart_after_sigkill(prefix, env):
    p = Proc(["--config", FLAT, "--service-prefix", prefix], env)
    p.wait_for("waiting for the controller")
    p.p.kill()
    p.finish()
    # The dead node's resources are left behind; the next start cleans them up and runs.
    p2 = Proc(["--config", FLAT, "--service-prefix", prefix, "--duration", "0.2"], env)
    p2.wait_for("waiting for the controller")
    ctl = StandIn(prefix)
    try:
        end = time.monotonic() + 30
        while p2.p.poll() is None and time.monotonic() < end:
            if not ctl.poll():
                time.sleep(50e-6)
    finally:
        ctl.close()
    code, out, err = p2.finish()
    assert code == 0, err
    # Which process removes the dead node's resources is not ours to say: any iceoryx2 node
    # created on the machine in between (another test, a controller) cleans them. What must
    # hold is that nothing the killed process left blocks this run.
    summary = json.loads(out)
    assert summary["steps"] == 200 and summary["holds"] == 0


class WrongCommand(ctypes.Structure):
    """A peer built against another schema: other type name and size."""

    _fields_ = [("seq", ctypes.c_uint64), ("q_des", ctypes.c_double * 12)]

    @staticmethod
    def type_name() -> str:
        return "dmpwalk.CommandSample.v0"


def test_schema_mismatch_names_both_types_exit_1(prefix, env):
    node = ipc.create_node("wrong_peer")
    svc = ipc.open_service(node, f"{prefix}/command", WrongCommand)
    try:
        p = Proc(["--config", FLAT, "--service-prefix", prefix], env)
        code, _, err = p.finish()
    finally:
        del svc, node
    assert code == 1, err
    assert "wire schema mismatch" in err
    assert f"{wire.CommandSample.type_name()} (400 bytes, align 8)" in err
    assert "dmpwalk.CommandSample.v0 (104 bytes, align 8)" in err


def test_no_controller_gives_up_exit_3(prefix, env, write_config):
    cfg = write_config("[pacing]\nconnect_timeout = 0.3\n")
    t0 = time.monotonic()
    code, out, err = Proc(["--config", str(cfg), "--service-prefix", prefix], env).finish()
    assert code == 3, err
    assert time.monotonic() - t0 >= 0.3
    assert "no command from a controller within 0.3 s" in err
    assert json.loads(out)["steps"] == 0


def test_lockstep_run_with_a_standin_process(prefix, env):
    """Two processes, as in the product: the sim host and a stand-in controller."""
    sim = Proc(["--config", FLAT, "--service-prefix", prefix, "--duration", "1.0"], env)
    ctl = subprocess.Popen(
        [PYTHON, "-m", "sim_host.bench.standin", "--service-prefix", prefix, "--duration", "1.0"],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    code, out, err = sim.finish(timeout=60)
    assert ctl.wait(timeout=30) == 0, ctl.stderr.read()
    ctl.stderr.close()
    assert code == 0, err
    s = json.loads(out)
    assert s["steps"] == 1000 and s["holds"] == 0 and s["rejected"] == 0
    assert "model 49.0 kg, 1.30 m" in err
    assert "real-time factor" in err


def test_sim_alone_prints_real_time_factor(env):
    p = Proc(["--config", FLAT, "--sim-alone", "--duration", "0.5"], env)
    code, out, err = p.finish()
    assert code == 0, err
    r = json.loads(out)
    assert r["steps"] == 500 and r["physics_rtf"] > 1.0
    assert "real-time factor" in err


def test_open_wrong_type_directly_raises_ipc_error(prefix):
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    keep = ipc.open_service(node, f"{prefix}/sensor", wire.SensorSample)
    try:
        with pytest.raises(ipc.IpcError, match=wire.SensorSample.type_name()):
            ipc.open_service(node, f"{prefix}/sensor", wire.CommandSample)
    finally:
        del keep, node


def test_push_reaches_the_wire_in_its_window(prefix, env, write_config):
    """Over iceoryx2, as a controller sees it: the samples 51..70 carry the force of a 20 ms
    push that opens at 50 ms, the others none; the corner forces add up to the foot forces; the
    exit summary counts the push."""
    cfg = write_config(
        "[pacing]\ncommand_timeout = 1.0\n"
        "[[pushes]]\nimpulse = 2.0\ndirection = 90.0\nwindow = 0.02\ntime = 0.05\n"
    )
    p = Proc(["--config", str(cfg), "--service-prefix", prefix, "--duration", "0.1"], env)
    p.wait_for("waiting for the controller")
    ctl = StandIn(prefix)
    seen: dict[int, tuple[list[float], list[float], list[float]]] = {}
    try:
        end = time.monotonic() + 30
        while p.p.poll() is None and time.monotonic() < end:
            if ctl.poll():
                s = ctl.sample
                seen[s.seq] = (
                    list(s.disturbance_force),
                    list(s.foot_corner_force),
                    list(s.foot_force),
                )
            else:
                time.sleep(50e-6)
    finally:
        ctl.close()
    code, out, err = p.finish()
    assert code == 0, err
    assert json.loads(out)["pushes_applied"] == 1
    assert "push 0: 2 N·s toward 90°" in err
    assert len(seen) >= 95
    for seq, (force, corners, feet) in seen.items():
        if 51 <= seq <= 70:
            assert force[1] == pytest.approx(100.0) and force[2] == 0.0, seq
        else:
            assert force == [0.0, 0.0, 0.0], seq
        assert sum(corners[0:4]) == pytest.approx(feet[0], rel=1e-9, abs=1e-9)
        assert sum(corners[4:8]) == pytest.approx(feet[1], rel=1e-9, abs=1e-9)
