"""In-process round trips through iceoryx2: the sim host in a thread, a Python stand-in
controller in the test, each with its own node, on a service prefix of the test's own."""

from __future__ import annotations

import ctypes
import dataclasses
import math
import sys
import threading
import time

import pytest
from helpers import SIM_CONFIGS

from sim_host import wire
from sim_host.bench.modes import run_echo
from sim_host.bench.standin import StandIn
from sim_host.host.ipc import controller_link, sim_link
from sim_host.host.loop import SimHost
from sim_host.simulation.config import load_config, with_mode
from sim_host.simulation.contact import NEVER
from sim_host.simulation.plant import Simulation

HOLD = wire.SensorStatus.DAMPING_HOLD
REALTIME = wire.SensorStatus.REALTIME


@pytest.fixture(autouse=True)
def fast_thread_switching():
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the GIL changes hands quickly between the two loops
    yield
    sys.setswitchinterval(old)


class HostThread:
    """The sim host (its node, ports and loop) on a thread of its own."""

    def __init__(
        self, prefix: str, realtime: bool = False, duration: float | None = None, **pacing
    ):
        setup = load_config(SIM_CONFIGS / "flat.toml")
        cfg = setup.config
        cfg = dataclasses.replace(cfg, pacing=dataclasses.replace(cfg.pacing, **pacing))
        self.setup = dataclasses.replace(setup, config=cfg)
        if realtime:
            self.setup = with_mode(self.setup, "realtime")
        self.prefix, self.realtime, self.duration = prefix, realtime, duration
        self.stop = threading.Event()
        self.ready = threading.Event()
        self.error: BaseException | None = None
        self.host: SimHost | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        assert self.ready.wait(30), "sim host thread did not start"

    def _run(self):
        try:
            sim = Simulation(self.setup)
            with sim_link(self.prefix) as link:
                self.host = SimHost(
                    sim, link, realtime=self.realtime, duration=self.duration, stop=self.stop.is_set
                )
                self.ready.set()
                self.host.run()
        except BaseException as e:  # noqa: BLE001 - re-raised in the test thread
            self.error = e
        finally:
            self.ready.set()

    def join(self):
        self.stop.set()
        self.thread.join(10)
        assert not self.thread.is_alive(), "sim host thread did not stop"
        if self.error is not None:
            raise self.error
        return self.host.n


def next_sample(ctl: StandIn, timeout: float = 2.0, new: bool = True):
    """Wait for a sample (a new seq if `new`); returns (seq, applied_cmd_seq, status)."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        if ctl.poll(answer=False) or (not new and ctl.samples):
            s = ctl.sample
            return s.seq, s.applied_cmd_seq, s.status
        time.sleep(20e-6)
    raise AssertionError(f"no {'new ' if new else ''}sample within {timeout} s")


def test_lockstep_handshake_hold_and_resume(prefix):
    host = HostThread(prefix, command_timeout=0.02, connect_timeout=10.0)
    ctl = StandIn(prefix, kp=3000.0, kd=60.0)
    try:
        # Sample 0: the initial state, no command applied yet.
        seq, applied, status = next_sample(ctl)
        assert (seq, applied, status) == (0, NEVER, 0)
        assert ctl.sample.schema_version == wire.SCHEMA_VERSION
        assert ctl.sample.time == 0.0
        # No command yet: the sim does not step (and goes into no hold), it republishes 0.
        t0, copies = time.perf_counter(), 0
        while time.perf_counter() - t0 < 0.06:
            while ctl.link.receive_into(ctl.sample_addr):
                assert ctl.sample.seq == 0 and ctl.sample.status == 0
                copies += 1
            time.sleep(1e-3)
        assert copies >= 3  # every 10 ms
        # The handshake: each command answers one sample, each sample names the command.
        for k in range(200):
            ctl.send(k)
            seq, applied, status = next_sample(ctl)
            assert (seq, applied, status) == (k + 1, k, 0)
        # A stale command (an older seq) is discarded, the awaited one is applied.
        ctl.send(150)
        ctl.send(200)
        assert next_sample(ctl)[:2] == (201, 200)
        # Silence: after command_timeout the joints go into the damping hold at realtime pace.
        t_silent = time.perf_counter()
        seq, applied, status = next_sample(ctl, timeout=1.0)
        assert time.perf_counter() - t_silent >= 0.015
        assert status == HOLD | REALTIME and applied == NEVER and seq == 202
        time.sleep(0.05)
        ctl.poll(answer=False)
        assert ctl.sample.seq >= 220  # ~1 kHz while held (50 ms)
        assert ctl.sample.status == HOLD | REALTIME
        # Answering the latest sample releases the hold: lockstep again. (An answer that loses
        # the race with the next held step is stale; then the next one is answered.)
        released, end = None, time.perf_counter() + 2.0
        while released is None and time.perf_counter() < end:
            latest = ctl.sample.seq
            ctl.send(latest)
            seq, applied, status = next_sample(ctl)
            if status != HOLD | REALTIME:
                released = (seq, applied, status, latest)
        assert released is not None, "the hold was not released"
        seq, applied, status, latest = released
        assert (seq, applied, status) == (latest + 1, latest, 0)
        # A command with a NaN answers the sample but is refused: the previous one stays.
        ctl.command.kd[4] = math.nan
        ctl.send(seq)
        assert next_sample(ctl)[:2] == (seq + 1, latest)
        ctl.command.kd[4] = 60.0
        ctl.command.schema_version = 99
        ctl.send(seq + 1)
        assert next_sample(ctl)[:2] == (seq + 2, latest)
        ctl.command.schema_version = wire.SCHEMA_VERSION
        ctl.send(seq + 2)
        assert next_sample(ctl)[:3] == (seq + 3, seq + 2, 0)
        # The robot stood through it all.
        assert ctl.sample.pelvis_position[2] == pytest.approx(0.67, abs=0.02)
    finally:
        ctl.close()
        n = host.join()
    assert n.holds == 1
    assert n.rejected == 2 and n.reject_reasons == {"non-finite": 1, "schema_version": 1}
    assert n.stale >= 1


def test_lockstep_runs_for_the_duration(prefix):
    host = HostThread(prefix, duration=0.5)
    ctl = StandIn(prefix)
    try:
        end = time.perf_counter() + 30
        while host.thread.is_alive() and time.perf_counter() < end:
            if not ctl.poll():
                time.sleep(10e-6)
        ctl.poll()
        assert ctl.sample.seq == 500
        assert ctl.sample.time == pytest.approx(0.5)
    finally:
        ctl.close()
        n = host.join()
    assert n.steps == 500 and n.holds == 0


def test_realtime_paces_at_1khz_and_holds(prefix):
    host = HostThread(prefix, realtime=True, command_timeout=0.02)
    ctl = StandIn(prefix)
    try:
        assert next_sample(ctl)[0] == 0
        ctl.send(0)  # any command starts a realtime run
        t0 = time.perf_counter()
        first = None
        while time.perf_counter() - t0 < 0.3:
            if ctl.poll(answer=False):
                if first is None:
                    first = ctl.sample.seq
                assert ctl.sample.status == REALTIME
                ctl.send(ctl.sample.seq)
            time.sleep(50e-6)
        steps = ctl.sample.seq
        # Paced by the wall clock: never faster than 1 kHz (slower is possible on a busy box).
        assert steps <= 0.3 * 1000 + 10
        assert steps >= 50
        assert ctl.sample.applied_cmd_seq != NEVER
        # Silence: damping hold, still stepping.
        time.sleep(0.1)
        ctl.poll(answer=False)
        assert ctl.sample.status == HOLD | REALTIME
        assert ctl.sample.seq > steps
        ctl.send(0)
        deadline = time.perf_counter() + 1
        while ctl.sample.status != REALTIME and time.perf_counter() < deadline:
            ctl.poll(answer=False)
        assert ctl.sample.status == REALTIME
    finally:
        ctl.close()
        n = host.join()
    assert n.holds == 1


def test_echo_answers_each_command_with_its_seq(prefix):
    result = {}
    ready = threading.Event()

    def echo():
        with sim_link(prefix) as link:
            ready.set()
            result["r"] = run_echo(link, max_echoes=100, connect_timeout=10.0)

    t = threading.Thread(target=echo, daemon=True)
    t.start()
    assert ready.wait(10)
    ctl = StandIn(prefix)
    try:
        time.sleep(0.05)  # both sides' ports connected
        for k in range(100):
            ctl.send(1000 + k)
            assert next_sample(ctl)[0] == 1000 + k
    finally:
        ctl.close()
        t.join(10)
    assert result["r"][0] == 100


def test_lockstep_wake_ups_block_until_the_peer_publishes(prefix):
    """With ``wake``, a wait blocks until the peer's publish and returns at once after it; a
    wait with nothing published times out; a peer without wake-ups is seen as such."""
    with sim_link(prefix, wake=True) as host, controller_link(prefix, "wake_test"):
        # The stand-in sends no wake-ups: the host must poll for it.
        assert not host.peer_notifies()
    with (
        sim_link(prefix, wake=True) as host,
        controller_link(prefix, "wake_test", wake=True) as ctl,
    ):
        assert host.peer_notifies() and ctl.peer_notifies()
        assert not ctl.wait(0.002), "woken with nothing published"
        sample, got = wire.SensorSample(), wire.SensorSample()
        sample.seq = 7
        published = threading.Event()

        def publish_later():
            time.sleep(0.05)
            published.set()
            host.publish(ctypes.addressof(sample))

        threading.Thread(target=publish_later, daemon=True).start()
        woken = ctl.wait(5.0)
        assert woken and published.is_set(), "the wait returned before the publish"
        assert ctl.receive_into(ctypes.addressof(got)) and got.seq == 7
        # And the other way: the command's wake-up reaches the host.
        cmd = wire.CommandSample()
        ctl.publish(ctypes.addressof(cmd))
        assert host.wait(5.0)
