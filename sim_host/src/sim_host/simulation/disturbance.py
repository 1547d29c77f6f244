"""Pushes on the pelvis: the config's impulses as windows of physics steps.

A push of impulse J (N·s) in direction θ over a window of n steps (window = n · 1 ms) is the force
J / window · (cos θ, sin θ, 0) in MuJoCo's ``xfrc_applied`` of the pelvis (world frame, at its
centre of mass) during exactly those n steps, so it adds J to the robot's momentum. The force of
a step goes into ``disturbance_force`` of the sample that step produces (zero otherwise): the
samples ``start + 1 .. start + n`` of a window that opens at step ``start`` (the step from sample
``start`` to ``start + 1``), in the sensor stream's own time base.

A timed push opens at the first step that starts at or after its ``time``. A phased push waits
for its touchdown (see :class:`.config.PushPhase`): at the sample where the debounced
detector reports the ``k``-th touchdown of its foot at or after ``after``, with T the steps since
that foot's previous touchdown, the window opens at that sample's step plus round(fraction · T).
If that foot has no earlier touchdown (no period measured yet), a push with fraction 0 opens at
once and any other waits for the foot's next touchdown.

Everything is decided in steps (integers), at the few steps where something starts or ends; the
per-step cost is one comparison in :meth:`sim_host.simulation.plant.Simulation.advance`.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from .config import TIMESTEP, Push

log = logging.getLogger("sim_host")

#: "No event ahead": a step number no run reaches.
NO_EVENT = 2**64 - 1
#: Tolerance when turning a time in seconds into a step number.
_EPS_STEPS = 1e-9


def first_step_at(t: float) -> int:
    """The first step that starts at or after sim time t (s)."""
    return math.ceil(t / TIMESTEP - _EPS_STEPS)


def push_force(p: Push) -> np.ndarray:
    """The force (N, world frame) of a push during its window: impulse / window along θ."""
    theta = math.radians(p.direction)
    return p.impulse / (p.steps() * TIMESTEP) * np.array([math.cos(theta), math.sin(theta), 0.0])


class Pushes:
    """The windows of the configured pushes and the force they put on the pelvis now."""

    def __init__(self, pushes: tuple[Push, ...], xfrc: np.ndarray, record: np.ndarray) -> None:
        """``xfrc``: the pelvis's row of ``xfrc_applied`` (6); ``record``: the sample's
        ``disturbance_force`` (3). Both are written only when a window opens or closes."""
        self.pushes = pushes
        self._xfrc = xfrc
        self._record = record
        self._force = [push_force(p) for p in pushes]
        self.reset()

    def reset(self) -> None:
        """Back to the start of a run: no force, the timed windows scheduled, phases armed."""
        #: (start step, end step, push index) of every scheduled window.
        self.windows: list[tuple[int, int, int]] = []
        #: Windows opened so far.
        self.applied = 0
        self._armed = [i for i, p in enumerate(self.pushes) if p.phase is not None]
        self._counted = [0] * len(self.pushes)
        self._last_touchdown: list[int | None] = [None, None]
        for i, p in enumerate(self.pushes):
            if p.time is not None:
                start = first_step_at(p.time)
                self.windows.append((start, start + p.steps(), i))
        self._xfrc[0:3] = 0.0
        self._record[:] = 0.0
        self.next_event = self._next_after(-1)

    def _next_after(self, step: int) -> int:
        """The first step after ``step`` at which a window opens or closes."""
        ahead = [s for w in self.windows for s in w[:2] if s > step]
        return min(ahead, default=NO_EVENT)

    def at_step(self, step: int) -> None:
        """Set the force for the step from sample ``step`` (called where a window opens or
        closes, i.e. when ``step == next_event``)."""
        force = np.zeros(3)
        for start, end, i in self.windows:
            if start <= step < end:
                force += self._force[i]
            if start == step:
                self.applied += 1
                p = self.pushes[i]
                log.info(
                    "push %d: %g N·s toward %g° over %g ms (%.0f N) from t = %.3f s",
                    i,
                    p.impulse,
                    p.direction,
                    p.window * 1e3,
                    np.linalg.norm(self._force[i]),
                    step * TIMESTEP,
                )
        self._xfrc[0:3] = force
        self._record[:] = force
        self.next_event = self._next_after(step)

    def touchdown(self, foot: int, step: int) -> None:
        """A touchdown of ``foot`` (0 left, 1 right) reported in sample ``step``."""
        previous = self._last_touchdown[foot]
        self._last_touchdown[foot] = step
        side = ("left", "right")[foot]
        for i in list(self._armed):
            ph = self.pushes[i].phase
            if ph is None or ph.foot != side or step < first_step_at(ph.after):
                continue
            self._counted[i] += 1
            if self._counted[i] < ph.touchdown:
                continue
            if previous is None and ph.fraction > 0.0:
                log.warning(
                    "push %d: no %s-to-%s period measured yet at t = %.3f s; waiting for the "
                    "next %s touchdown",
                    i,
                    side,
                    side,
                    step * TIMESTEP,
                    side,
                )
                continue
            period = 0 if previous is None else step - previous
            start = step + round(ph.fraction * period)
            self.windows.append((start, start + self.pushes[i].steps(), i))
            self._armed.remove(i)
            self.next_event = min(self.next_event, start)
