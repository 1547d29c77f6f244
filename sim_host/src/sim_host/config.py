"""The sim host's config (``configs/sim/*.toml``): strict TOML into frozen dataclasses.

Every field is listed below with its unit, range and default; an unknown field, a wrong type or
an out-of-range value stops the sim host with one message naming the file, the dotted field and
what is allowed (exit code 2), before anything starts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from . import wire
from .robot import Robot, load_robot
from .strict_toml import ConfigError, bounded, load_toml

#: Physics timestep (s). Fixed: the wire's tick is one physics step and the controller runs at
#: 1 kHz.
TIMESTEP = 0.001

#: The start area, x below this (m), is flat ground at z = 0 so the robot starts on it.
START_AREA_END = 0.3


@dataclass(frozen=True)
class Pacing:
    """How the sim host paces its steps."""

    #: "lockstep": step when the command for the last sample has arrived (deterministic, as fast
    #: as both sides go). "realtime": 1 kHz by the wall clock, zero-order hold of the last
    #: command. `--realtime` on the command line overrides it.
    mode: Literal["lockstep", "realtime"] = "lockstep"
    #: Wall time without a fresh command before the joints go into the damping hold (s); until
    #: then the last command is kept. The same bound as the controller's ride-through
    #: (`[loop] ride_through_ms`), so a gap it rides through meets a robot still servoing.
    command_timeout: float = bounded(0.001, 10.0, unit="s", default=0.050)
    #: Wall time to wait for the controller's first command before giving up (s).
    connect_timeout: float = bounded(0.0, 3600.0, lo_open=True, unit="s", default=30.0)


@dataclass(frozen=True)
class Contact:
    """Debounced foot contact from the sole touch sensors."""

    #: Touchdown when the normal force exceeds this fraction of body weight ...
    threshold: float = bounded(0.0, 2.0, lo_open=True, default=0.15)
    #: ... and release when it falls below this fraction of body weight ...
    release: float = bounded(0.0, 2.0, default=0.05)
    #: ... for this many consecutive physics steps.
    debounce: int = bounded(1, 100, default=3)

    def check(self) -> list[tuple[str, str]]:
        if self.release >= self.threshold:
            return [
                (
                    "release",
                    f"{self.release:g} must be below threshold ({self.threshold:g}) "
                    "for the hysteresis to work",
                )
            ]
        return []


@dataclass(frozen=True)
class DampingHold:
    """What the joints do when commands stop: torque = −kd·qd."""

    kd: float = bounded(0.0, 1000.0, unit="N·m·s/rad", default=20.0)


@dataclass(frozen=True)
class Physics:
    """Contact parameters of the feet and the ground."""

    #: Sliding friction coefficient.
    friction: float = bounded(0.05, 5.0, default=1.0)
    #: MuJoCo contact solref (time constant s, damping ratio); the time constant must be at
    #: least twice the 1 ms timestep.
    solref: tuple[float, float] = bounded(0.0, lo_open=True, default=(0.004, 1.0))
    #: Contact dimensionality: 3 = normal + sliding friction; 4 adds torsional friction (a
    #: resisting moment about the contact normal, so a foot resting on one corner or edge can
    #: still resist yaw); 6 adds rolling friction too. One of 1, 3, 4, 6.
    condim: int = bounded(1, 6, default=3)
    #: Torsional friction coefficient (m: moment = coefficient × normal force per contact);
    #: used with condim 4 or 6. About the radius of a sole's contact patch.
    torsional_friction: float = bounded(0.0, 1.0, unit="m", default=0.005)
    #: Rolling friction coefficient (m); used with condim 6.
    rolling_friction: float = bounded(0.0, 1.0, unit="m", default=0.0001)
    #: Friction cone: "pyramidal" (MuJoCo's default) or "elliptic".
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    #: Ratio of frictional to normal constraint impedance; above 1 makes friction harder (less
    #: creep of a loaded contact). MuJoCo recommends it with the elliptic cone.
    impratio: float = bounded(1.0, 100.0, default=1.0)

    def check(self) -> list[tuple[str, str]]:
        if self.condim not in (1, 3, 4, 6):
            return [
                ("condim", f"{self.condim} is not a contact dimensionality; allowed 1, 3, 4, 6")
            ]
        tc, ratio = self.solref
        if not 2 * TIMESTEP <= tc <= 0.1:
            return [
                (
                    "solref[0]",
                    f"{tc:g} is out of range; allowed [0.002, 0.1] s (at least 2 × timestep)",
                )
            ]
        if ratio > 10.0:
            return [("solref[1]", f"{ratio:g} is out of range; allowed (0, 10]")]
        return []


@dataclass(frozen=True)
class Initial:
    """The pose the robot starts in (and waits in until the first command)."""

    #: Joint angles in wire order (rad); default: legs straight.
    q: tuple[float, ...] = bounded(-3.2, 3.2, unit="rad", default=(0.0,) * wire.JOINT_COUNT)
    #: Pelvis origin height (m); default: the lower sole just on the ground.
    height: float | None = bounded(0.0, 3.0, lo_open=True, unit="m", default=None)

    def check(self) -> list[tuple[str, str]]:
        if len(self.q) != wire.JOINT_COUNT:
            return [("q", f"expected an array of {wire.JOINT_COUNT} values, got {len(self.q)}")]
        return []


@dataclass(frozen=True)
class Step:
    """A change of ground level at x: up (height > 0) or down (height < 0)."""

    #: Where the new level starts along the walking direction (m).
    x: float = bounded(START_AREA_END, 100.0, unit="m")
    #: Level change (m): positive is a rise, negative a drop.
    height: float = bounded(-0.3, 0.3, unit="m")
    #: How far the new level extends along x (m); default: to the end of the terrain.
    length: float | None = bounded(0.0, 100.0, lo_open=True, unit="m", default=None)

    def check(self) -> list[tuple[str, str]]:
        if self.height == 0.0:
            return [("height", "0 is no step; use a rise (> 0) or a drop (< 0)")]
        return []


@dataclass(frozen=True)
class Platform:
    """A raised block: up at x, down again at x + length."""

    x: float = bounded(START_AREA_END, 100.0, unit="m")
    length: float = bounded(0.0, 100.0, lo_open=True, unit="m")
    height: float = bounded(0.0, 0.3, lo_open=True, unit="m")


@dataclass(frozen=True)
class Terrain:
    """Flat ground plus steps and a platform. The controller is never told any of it.

    Steps add up: the ground height at x is the sum of the heights of the steps (and the
    platform) that cover x. The lowest level is the floor plane; higher ground is static boxes.
    """

    #: Extent of the raised ground across the walking direction, centred on y = 0 (m).
    width: float = bounded(0.5, 100.0, unit="m", default=4.0)
    #: x range that the terrain's boxes cover (m); the start area [x0, 0.3) is always at z = 0.
    extent: tuple[float, float] = bounded(-100.0, 200.0, unit="m", default=(-5.0, 20.0))
    steps: tuple[Step, ...] = ()
    platform: Platform | None = None

    def check(self) -> list[tuple[str, str]]:
        x0, x1 = self.extent
        if not x0 < 0.0 < START_AREA_END < x1:
            return [("extent", f"[{x0:g}, {x1:g}] must contain [0, {START_AREA_END:g}]")]
        for i, s in enumerate(self.steps):
            if s.x >= x1:
                return [(f"steps[{i}].x", f"{s.x:g} is beyond the terrain's end ({x1:g})")]
        if self.platform is not None and self.platform.x >= x1:
            return [("platform.x", f"{self.platform.x:g} is beyond the terrain's end ({x1:g})")]
        return []

    def level_changes(self) -> list[tuple[float, float, float]]:
        """Every step and the platform as (x_start, x_end, height), clipped to the extent."""
        x1 = self.extent[1]
        out = [
            (s.x, x1 if s.length is None else min(s.x + s.length, x1), s.height) for s in self.steps
        ]
        if self.platform is not None:
            p = self.platform
            out.append((p.x, min(p.x + p.length, x1), p.height))
        return out

    def profile(self) -> list[tuple[float, float, float]]:
        """The ground as consecutive segments (x_start, x_end, z) over the whole extent."""
        x0, x1 = self.extent
        changes = self.level_changes()
        cuts = sorted({x0, x1, *(a for a, _, _ in changes), *(b for _, b, _ in changes)})
        segments: list[tuple[float, float, float]] = []
        for a, b in zip(cuts, cuts[1:], strict=False):
            mid = 0.5 * (a + b)
            z = sum(h for s, e, h in changes if s <= mid < e)
            if segments and abs(segments[-1][2] - z) < 1e-12:
                segments[-1] = (segments[-1][0], b, z)
            else:
                segments.append((a, b, z))
        return segments

    def height_at(self, x: float) -> float:
        """Ground height at x (m); the floor's level outside the extent."""
        segs = self.profile()
        for a, b, z in segs:
            if a <= x < b:
                return z
        return min(z for _, _, z in segs)


@dataclass(frozen=True)
class SimConfig:
    """One sim host configuration file."""

    #: robot.toml, relative to this config file.
    robot: str
    pacing: Pacing = field(default_factory=Pacing)
    contact: Contact = field(default_factory=Contact)
    damping_hold: DampingHold = field(default_factory=DampingHold)
    physics: Physics = field(default_factory=Physics)
    initial: Initial = field(default_factory=Initial)
    terrain: Terrain = field(default_factory=Terrain)


@dataclass(frozen=True)
class Setup:
    """A loaded config with its robot: everything the sim host needs to start."""

    config_path: Path
    robot_path: Path
    config: SimConfig
    robot: Robot


def load_config(path: str | Path, robot_override: str | Path | None = None) -> Setup:
    """Load a sim config and the robot it names (or ``robot_override``), cross-checked.

    Raises ConfigError naming the file and the field.
    """
    path = Path(path)
    cfg = load_toml(path, SimConfig)
    robot_path = Path(robot_override) if robot_override is not None else path.parent / cfg.robot
    robot = load_robot(robot_path)
    for i, (qi, j) in enumerate(zip(cfg.initial.q, robot.joints, strict=True)):
        lo, hi = j.range
        if not lo <= qi <= hi:
            raise ConfigError(
                path,
                f"initial.q[{i}]",
                f"{qi:g} is out of {j.name}'s range; allowed [{lo:g}, {hi:g}] rad "
                f"(from {robot_path})",
            )
    return Setup(config_path=path, robot_path=robot_path, config=cfg, robot=robot)


def with_mode(setup: Setup, mode: Literal["lockstep", "realtime"]) -> Setup:
    """The same setup with another pacing mode (for `--realtime`)."""
    pacing = dataclasses.replace(setup.config.pacing, mode=mode)
    return dataclasses.replace(setup, config=dataclasses.replace(setup.config, pacing=pacing))


def with_command_timeout(setup: Setup, timeout: float) -> Setup:
    """The same setup with another command timeout (for `--command-timeout`)."""
    pacing = dataclasses.replace(setup.config.pacing, command_timeout=timeout)
    return dataclasses.replace(setup, config=dataclasses.replace(setup.config, pacing=pacing))
