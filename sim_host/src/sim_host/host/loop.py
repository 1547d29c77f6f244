"""The sim host's stepping loop against a controller (the host's protocol layer).

:class:`SimHost` runs a :class:`sim_host.simulation.plant.Simulation` against a controller over
iceoryx2 (:mod:`sim_host.host.ipc`), in lockstep or realtime pacing, with the damping hold when
commands stop.

Lockstep protocol (the Rust controller implements the other half):

1. publish sensor sample ``seq = k`` (0 is the initial state);
2. wait for the command with ``seq == k`` (older ones are discarded), republishing sample k
   every 10 ms of wall time so that a late-joining or restarted controller gets it;
3. apply it, step once (1 ms), publish ``seq = k + 1``.

If the awaited command does not come within ``pacing.command_timeout`` of wall time, the
joints go into the damping hold and the sim keeps stepping at realtime pace until a command
answers the latest published sample; then lockstep resumes. In realtime mode the sim steps at
1 kHz by the wall clock with zero-order hold of the latest command, and goes into the hold when
no new command has come for ``command_timeout``. Before the first command the sim does not step.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from .. import wire
from ..simulation.config import TIMESTEP
from ..simulation.plant import Simulation

log = logging.getLogger("sim_host")

#: Republish the awaited sample this often while waiting for its command (s, wall).
REPUBLISH_INTERVAL = 0.010
#: Poll ``receive()`` in a tight loop for at most this long before sleeping (s).
SPIN = 100e-6
#: Sleep this long between polls once the spin is over (s); the kernel adds its timer slack.
POLL_SLEEP = 50e-6
#: With the controller's wake-ups (lockstep), block this long at most per wait before looking
#: at the deadline, the stop flag and the republish timer again (s; the kernel may round it up
#: to a few ms).
WAKE_WAIT = 1e-3
#: In realtime pacing, sleep until this long before the deadline, then spin to it (s).
SPIN_MARGIN = 100e-6


class Accepted:
    """Outcomes of checking a received command."""

    OK = 0
    REJECTED = 1


@dataclass
class Counters:
    """What the exit summary reports."""

    steps: int = 0
    holds: int = 0
    rejected: int = 0
    stale: int = 0
    missed_slots: int = 0
    republished: int = 0
    t_physics: float = 0.0  # wall time in mj_step
    t_host: float = 0.0  # wall time in the sim host's own work per step (fill, publish, apply)
    t_wait: float = 0.0  # wall time waiting for the controller or the clock
    reject_reasons: dict[str, int] = field(default_factory=dict)


def install_stop_handlers() -> Callable[[], bool]:
    """SIGTERM and SIGINT ask the loop to stop (the sim host exits 0 after releasing its ports)."""
    flag = {"stop": False}

    def handler(signum: int, _frame: object) -> None:
        if not flag["stop"]:
            log.info("%s: stopping", signal.Signals(signum).name)
        flag["stop"] = True

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return lambda: flag["stop"]


class NoControllerError(Exception):
    """No command arrived within connect_timeout."""


class SimHost:
    """The stepping loop against a controller, over a :class:`sim_host.host.ipc.Link`."""

    def __init__(
        self,
        sim: Simulation,
        link: object,
        *,
        realtime: bool,
        duration: float | None = None,
        stop: Callable[[], bool] = lambda: False,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        viewer: object | None = None,
    ) -> None:
        pacing = sim.setup.config.pacing
        self.sim = sim
        self.link = link
        self.realtime = realtime
        self.timeout = pacing.command_timeout
        self.connect_timeout = pacing.connect_timeout
        self.max_steps = None if duration is None else round(duration / TIMESTEP)
        self.stop = stop
        self.clock = clock
        self.sleep = sleep
        self.viewer = viewer
        self.n = Counters()
        self.wall = 0.0
        self._last_reject_log = -math.inf
        self._rejects_since_log = 0
        self._next_view = 0.0
        self._hold_since = 0.0

    # ---- commands --------------------------------------------------------------------------

    def _reject(self, why: str) -> None:
        n = self.n
        n.rejected += 1
        n.reject_reasons[why] = n.reject_reasons.get(why, 0) + 1
        self._rejects_since_log += 1
        now = self.clock()
        if now - self._last_reject_log >= 1.0:
            c = self.sim.command
            log.warning(
                "rejected %d command(s) (last: seq %d, %s); keeping the previous command",
                self._rejects_since_log,
                c.seq,
                why,
            )
            self._last_reject_log = now
            self._rejects_since_log = 0

    def _take(self, seq: int | None) -> int | None:
        """Check the command just received; None if it is not the one awaited (seq) or stale."""
        c = self.sim.command
        if seq is not None and c.seq != seq:
            self.n.stale += 1
            return None
        why = self.sim.check_command()
        if why is not None:
            self._reject(why)
            return Accepted.REJECTED
        return Accepted.OK

    def _publish(self) -> None:
        self.link.publish(self.sim.sample_addr)

    def _await(self, seq: int, deadline: float, spin: float = SPIN) -> int | None:
        """Wait for the command answering ``seq`` until ``deadline`` (wall): poll for ``spin``
        seconds, then between short sleeps; republish the sample every 10 ms while waiting.
        Returns the outcome (Accepted.*) or None on timeout or stop."""
        receive = self.link.receive_into
        addr = self.sim.command_addr
        clock = self.clock
        wakes = self.link.peer_notifies()
        now = clock()
        spin_end = now + (0.0 if wakes else spin)
        next_republish = now + REPUBLISH_INTERVAL
        while True:
            while receive(addr):
                r = self._take(seq)
                if r is not None:
                    return r
            now = clock()
            if now >= deadline or self.stop():
                return None
            if now >= next_republish:
                self._publish()
                self.n.republished += 1
                next_republish = now + REPUBLISH_INTERVAL
            if wakes:
                self.link.wait(min(WAKE_WAIT, max(deadline - now, 0.0)))
            elif now >= spin_end:
                self.sleep(POLL_SLEEP)

    def _drain(self) -> bool:
        """Apply every valid command waiting (realtime: the newest wins); True if any."""
        sim = self.sim
        fresh = False
        while self.link.receive_into(sim.command_addr):
            if self._take(None) == Accepted.OK:
                sim.apply_command(sim.command.seq)
                fresh = True
        return fresh

    # ---- the damping hold ------------------------------------------------------------------

    def _enter_hold(self, since: float) -> None:
        sim = self.sim
        sim.begin_hold()
        sim.status |= wire.SensorStatus.DAMPING_HOLD | wire.SensorStatus.REALTIME
        self.n.holds += 1
        self._hold_since = since
        hold = sim.setup.config.damping_hold
        log.warning(
            "no command for %.0f ms: damping hold (the last positions for %g s, then fading "
            "over %g s into kd %g N·m·s/rad)",
            self.timeout * 1e3,
            hold.position_time,
            hold.fade_time,
            hold.kd,
        )

    def _exit_hold(self) -> None:
        sim = self.sim
        sim.status &= ~wire.SensorStatus.DAMPING_HOLD
        if not self.realtime:
            sim.status &= ~wire.SensorStatus.REALTIME
        log.info(
            "commands resumed after %.0f ms: damping hold released",
            (self.clock() - self._hold_since) * 1e3,
        )

    # ---- loops -----------------------------------------------------------------------------

    def _done(self) -> bool:
        return self.stop() or (self.max_steps is not None and self.n.steps >= self.max_steps)

    def _step(self) -> None:
        sim, clock = self.sim, self.clock
        t0 = clock()
        sim.advance()
        t1 = clock()
        sim.fill()
        self._publish()
        t2 = clock()
        sim.prepare()
        t3 = clock()
        self.n.steps += 1
        self.n.t_physics += (t1 - t0) + (t3 - t2)
        self.n.t_host += t2 - t1
        if self.viewer is not None:
            self._view(t1)

    def _view(self, now: float) -> None:
        """Refresh the viewer at about 60 Hz of wall time."""
        if now >= self._next_view:
            self.viewer.sync()
            self._next_view = now + 1 / 60

    def _wait_first(self) -> None:
        """Publish sample 0 and wait, without stepping, for the first valid command."""
        start = self.clock()
        deadline = start + self.connect_timeout
        self._publish()
        log.info(
            "waiting for the controller (sample 0 published; up to %g s)", self.connect_timeout
        )
        if self.realtime:
            ok = self._wait_first_realtime(deadline)
        else:
            while (r := self._await(0, deadline)) == Accepted.REJECTED:
                pass
            ok = r == Accepted.OK
            if ok:
                self.sim.apply_command(0)
        if not ok and not self.stop():
            raise NoControllerError(
                f"no command from a controller within {self.connect_timeout:g} s "
                f"(on {self.link.in_name}); giving up"
            )
        if ok:
            log.info("controller connected after %.3f s", self.clock() - start)

    def _wait_first_realtime(self, deadline: float) -> bool:
        """Realtime: any valid command starts the run, whatever sample it answers."""
        clock = self.clock
        next_republish = clock() + REPUBLISH_INTERVAL
        while not self.stop():
            if self._drain():
                return True
            now = clock()
            if now >= deadline:
                return False
            if now >= next_republish:
                self._publish()
                self.n.republished += 1
                next_republish = now + REPUBLISH_INTERVAL
            self.sleep(POLL_SLEEP)
        return False

    def run(self) -> Counters:
        """Run until the duration is reached or a stop is asked; raises NoControllerError."""
        sim = self.sim
        if self.realtime:
            sim.status |= wire.SensorStatus.REALTIME
            sim.sample.status = sim.status
        gc_was = gc.isenabled()
        gc.disable()  # the loop makes no cycles; a collection would be a millisecond stall
        t0 = self.clock()
        try:
            self._wait_first()
            t0 = self.clock()
            if not self.stop():
                (self._realtime_loop if self.realtime else self._lockstep_loop)()
        finally:
            self.wall = self.clock() - t0
            if gc_was:
                gc.enable()
        return self.n

    def _lockstep_loop(self) -> None:
        """Step, publish, wait for the answer, apply: the hot path of the HIL benchmarks.

        The usual case, the answer arriving while we spin, runs on local names and local
        counters only (each attribute access saved is ~50 ns of a per-step budget of a few µs;
        the sim host's own time is what remains of the wall time after physics and waiting);
        anything else (a stale or refused command, a late controller, a stop) goes through
        :meth:`_await`.
        """
        sim, n = self.sim, self.n
        clock, stop, timeout = self.clock, self.stop, self.timeout
        advance, fill, prepare = sim.advance, sim.fill, sim.prepare
        check, apply = sim.check_command, sim.apply_command
        publish, receive = self.link.publish, self.link.receive_into
        sample_addr, cmd_addr, cmd = sim.sample_addr, sim.command_addr, sim.command
        viewer = self.viewer
        ok = Accepted.OK
        # A controller that sends wake-ups (the Rust one's LockstepWake) is waited for in the
        # kernel, not spun for: the two processes then take turns on one core.
        spin = 0.0 if self.link.peer_notifies() else SPIN
        left = -1 if self.max_steps is None else self.max_steps - n.steps
        steps = stale = 0
        t_physics = t_wait = 0.0
        t_start = clock()
        try:
            while left != 0 and not stop():
                left -= 1
                t0 = clock()
                advance()
                t1 = clock()
                fill()
                publish(sample_addr)
                t2 = clock()
                prepare()  # overlaps the controller's tick
                t3 = clock()
                steps += 1
                seq = sim.seq
                if viewer is not None:
                    self._view(t1)
                t_physics += (t1 - t0) + (t3 - t2)
                spin_end = t3 + spin
                while True:
                    if receive(cmd_addr):
                        if cmd.seq == seq:
                            why = check()
                            if why is None:
                                r = ok
                            else:
                                self._reject(why)
                                r = Accepted.REJECTED
                            break
                        stale += 1
                    elif clock() >= spin_end:
                        r = self._await(seq, t2 + timeout, spin=0.0)
                        break
                t_wait += clock() - t3
                if r == ok:
                    apply(seq)
                elif r is None:
                    if stop():
                        return
                    self._flush(steps, stale, t_physics, t_wait, clock() - t_start)
                    steps = stale = 0
                    t_physics = t_wait = 0.0
                    self._hold_lockstep(t2)
                    left = -1 if self.max_steps is None else self.max_steps - n.steps
                    t_start = clock()
        finally:
            self._flush(steps, stale, t_physics, t_wait, clock() - t_start)

    def _flush(self, steps: int, stale: int, t_physics: float, t_wait: float, wall: float) -> None:
        """Add a stretch of the fast loop's local counters to the run's."""
        n = self.n
        n.steps += steps
        n.stale += stale
        n.t_physics += t_physics
        n.t_wait += t_wait
        n.t_host += wall - t_physics - t_wait

    def _hold_lockstep(self, since: float) -> None:
        """Damping hold at realtime pace until a command answers the latest sample."""
        self._enter_hold(since)
        clock = self.clock
        deadline = clock()
        while not self._done():
            self.sim.hold_step()
            self._step()
            deadline = self._next_slot(deadline)
            r = self._await(self.sim.seq, deadline)
            if r == Accepted.OK:
                self._exit_hold()
                self.sim.apply_command(self.sim.seq)
                return
            if r is None:
                self._sleep_until(deadline)

    def _next_slot(self, deadline: float) -> float:
        """The next 1 ms slot after ``deadline``; skipped slots (no catch-up) are counted."""
        deadline += TIMESTEP
        late = self.clock() - deadline
        if late > 0:
            missed = math.ceil(late / TIMESTEP)
            self.n.missed_slots += missed
            deadline += missed * TIMESTEP
        return deadline

    def _sleep_until(self, deadline: float) -> None:
        clock = self.clock
        t = clock()
        remaining = deadline - t
        if remaining > SPIN_MARGIN:
            self.sleep(remaining - SPIN_MARGIN)
        while clock() < deadline:
            pass
        self.n.t_wait += clock() - t

    def _realtime_loop(self) -> None:
        clock = self.clock
        last_fresh = clock()
        hold = False
        deadline = clock()
        while not self._done():
            t = clock()
            if self._drain():
                last_fresh = t
                if hold:
                    hold = False
                    self._exit_hold()
            elif not hold and t - last_fresh > self.timeout:
                hold = True
                self._enter_hold(last_fresh)
            if hold:
                self.sim.hold_step()
            self.n.t_host += clock() - t
            self._step()
            deadline = self._next_slot(deadline)
            self._sleep_until(deadline)

    def summary(self) -> str:
        n = self.n
        sim_time = n.steps * TIMESTEP
        rtf = sim_time / self.wall if self.wall > 0 else float("nan")
        per = 1e6 / n.steps if n.steps else float("nan")
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(n.reject_reasons.items()))
        return (
            f"{n.steps} steps, {sim_time:.3f} s simulated in {self.wall:.3f} s wall "
            f"(real-time factor {rtf:.2f}); holds {n.holds}, rejected commands {n.rejected}"
            f"{f' ({reasons})' if reasons else ''}, stale commands {n.stale}, "
            f"missed slots {n.missed_slots}; per step: physics {n.t_physics * per:.1f} µs, "
            f"sim host {n.t_host * per:.1f} µs, waiting {n.t_wait * per:.1f} µs"
        )


def open_viewer(sim: Simulation) -> object | None:
    """The passive MuJoCo viewer, or None (with a warning) where there is no display."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        log.warning("--viewer: no display (DISPLAY is not set); running headless")
        return None
    try:
        import mujoco.viewer

        return mujoco.viewer.launch_passive(sim.model, sim.data)
    except Exception as e:  # noqa: BLE001 - any viewer failure falls back to headless
        log.warning("--viewer: cannot open the viewer (%s); running headless", e)
        return None
