"""Debounced foot contact and touchdown counting from the soles' normal forces.

A foot touches down when its normal force stays above ``threshold × body weight`` for
``debounce`` consecutive steps, and lifts off when it stays below ``release × body weight``
for ``debounce`` steps. The gap between the two levels and the step count keep contact chatter
(a foot bouncing at impact, a force hovering near the threshold) from giving several
touchdowns. Each touchdown increments the foot's count and stamps it with the sample's seq.
"""

from __future__ import annotations

NEVER = 2**64 - 1

#: What :meth:`TouchdownDetector.update` reports.
NO_CHANGE = 0
TOUCHDOWN = 1
LIFTOFF = 2


class TouchdownDetector:
    """Per-foot contact state with hysteresis and debouncing (plain Python: two feet, per step)."""

    __slots__ = (
        "on_force",
        "off_force",
        "debounce",
        "contact",
        "count",
        "touchdown_seq",
        "_run",
    )

    def __init__(self, on_force: float, off_force: float, debounce: int, feet: int = 2) -> None:
        if not 0.0 <= off_force < on_force:
            raise ValueError(
                f"need 0 <= release force ({off_force}) < touchdown force ({on_force})"
            )
        if debounce < 1:
            raise ValueError(f"debounce must be at least 1 step, got {debounce}")
        self.on_force = on_force
        self.off_force = off_force
        self.debounce = debounce
        self.contact = [False] * feet
        self.count = [0] * feet
        self.touchdown_seq = [NEVER] * feet
        self._run = [0] * feet  # consecutive steps beyond the level that would flip the state

    def update(self, foot: int, force: float, seq: int) -> int:
        """Feed one step's normal force (N); returns TOUCHDOWN, LIFTOFF or NO_CHANGE (0)."""
        if self.contact[foot]:
            if force < self.off_force:
                self._run[foot] += 1
                if self._run[foot] >= self.debounce:
                    self.contact[foot] = False
                    self._run[foot] = 0
                    return LIFTOFF
            else:
                self._run[foot] = 0
            return NO_CHANGE
        if force > self.on_force:
            self._run[foot] += 1
            if self._run[foot] >= self.debounce:
                self.contact[foot] = True
                self._run[foot] = 0
                self.count[foot] += 1
                self.touchdown_seq[foot] = seq
                return TOUCHDOWN
        else:
            self._run[foot] = 0
        return NO_CHANGE

    def reset(self, contact: list[bool] | None = None) -> None:
        """Forget the history; optionally start with the given contact states (no touchdown)."""
        n = len(self.contact)
        self.contact = list(contact) if contact is not None else [False] * n
        self.count = [0] * n
        self.touchdown_seq = [NEVER] * n
        self._run = [0] * n
