"""The sim host's config (``configs/sim/*.toml``): strict TOML into frozen dataclasses.

Every field is listed below with its unit, range and default; an unknown field, a wrong type or
an out-of-range value stops the sim host with one message naming the file, the dotted field and
what is allowed (exit code 2), before anything starts.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from .. import wire
from .robot import Robot, load_robot
from .strict_toml import ConfigError, bounded, load_toml

if TYPE_CHECKING:
    from .user_model import ImportedRobot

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
    """What the joints do when commands stop (after ``pacing.command_timeout``), as a robot's
    drives do on a lost command stream: first hold the last command's joint positions with its
    gains (the velocity feed-forward dropped: a position hold, not a motion), then fade those
    gains linearly into pure damping, torque = −kd·qd, which stays until commands return.

    The position hold keeps a robot that was walking on its feet through a stop of its
    controller of a few hundred ms (issue 16: 300 ms; pure damping at once let it sag 4-8 cm and
    drift sideways, and about one stand-up in five fell afterwards); the fade bounds how long a
    controller that is gone for good leaves the robot stiff in whatever pose it last commanded.
    """

    #: Damping of the final hold (N·m·s/rad).
    kd: float = bounded(0.0, 1000.0, unit="N·m·s/rad", default=20.0)
    #: How long the last command's positions are held with its gains (s of sim time; 0: the
    #: fade starts at once).
    position_time: float = bounded(0.0, 60.0, unit="s", default=1.0)
    #: How long the gains then fade into the damping (s of sim time; 0: a switch).
    fade_time: float = bounded(0.0, 60.0, unit="s", default=0.5)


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
class Stairs:
    """A flight of ``count`` equal steps: edges ``run`` apart from x, each ``rise`` up (or down,
    if negative). With ``landing`` the flight comes back the same way after a landing of that
    length, to the level it started from (up, across, down; or down, across, up)."""

    #: The first edge (m).
    x: float = bounded(START_AREA_END, 100.0, unit="m")
    #: Steps in the flight.
    count: int = bounded(1, 100)
    #: Each step's level change (m): positive up, negative down.
    rise: float = bounded(-0.3, 0.3, unit="m")
    #: Tread: the distance between consecutive edges (m).
    run: float = bounded(0.05, 10.0, unit="m")
    #: Length of the top (or bottom) level before the flight returns (m); default: it does not.
    landing: float | None = bounded(0.0, 100.0, lo_open=True, unit="m", default=None)

    def check(self) -> list[tuple[str, str]]:
        if self.rise == 0.0:
            return [("rise", "0 is no step; use a rise (> 0) or a drop (< 0)")]
        return []

    def steps(self, end: float) -> list[tuple[float, float, float]]:
        """The flight as level changes (x_start, x_end, height), each to ``end`` or to its mirror
        edge on the way back."""
        n, r = self.count, self.run
        if self.landing is None:
            return [(self.x + i * r, end, self.rise) for i in range(n)]
        top_end = self.x + (n - 1) * r + self.landing
        return [(self.x + i * r, top_end + (n - 1 - i) * r, self.rise) for i in range(n)]

    def last_edge(self) -> float:
        """Where the flight's last edge is (m)."""
        n, r = self.count, self.run
        if self.landing is None:
            return self.x + (n - 1) * r
        return self.x + (n - 1) * r + self.landing + (n - 1) * r


#: Steepest ramp allowed (deg).
MAX_SLOPE = 8.0


@dataclass(frozen=True)
class Ramp:
    """A plane slope from x over ``length`` (along x); beyond it the ground keeps the level it
    reached (length · tan(slope) above or below the level before). Two ramps make a hill or a
    valley; ramps add to steps like steps add to each other, but may not overlap each other."""

    x: float = bounded(START_AREA_END, 100.0, unit="m")
    #: Horizontal length of the slope (m).
    length: float = bounded(0.0, 100.0, lo_open=True, unit="m")
    #: Slope (deg): positive climbs in +x, negative descends.
    slope: float = bounded(-MAX_SLOPE, MAX_SLOPE, unit="deg")

    def check(self) -> list[tuple[str, str]]:
        if self.slope == 0.0:
            return [("slope", "0 is no ramp; use a climb (> 0) or a descent (< 0)")]
        return []

    def rise(self) -> float:
        """The level change from the ramp's foot to its top (m, negative for a descent)."""
        return self.length * math.tan(math.radians(self.slope))


#: Most blocks one rough patch may have (the model compiles and renders them all).
MAX_ROUGH_CELLS = 20_000


@dataclass(frozen=True)
class Rough:
    """Rough ground: a patch of square-ish blocks whose tops lie at random heights, uniform in
    [−amplitude, +amplitude] about the level ground under the patch, drawn from ``seed`` (the
    same seed gives the same ground). The patch's cells fit its length and width exactly (as
    many as ``cell`` allows, each at most ``cell`` on a side). It must lie on level ground."""

    #: Where the patch starts along x (m).
    x: float = bounded(START_AREA_END, 100.0, unit="m")
    #: Its length along x (m).
    length: float = bounded(0.0, 100.0, lo_open=True, unit="m")
    #: Largest deviation of a block's top from the level (m).
    amplitude: float = bounded(0.0, 0.05, lo_open=True, unit="m")
    #: Largest side of a block (m).
    cell: float = bounded(0.02, 1.0, unit="m")
    #: Seed of the heights (numpy's default generator, PCG64).
    seed: int = bounded(0, 2**63 - 1)
    #: Its width across, centred on y = 0 (m); the terrain outside it stays level.
    width: float = bounded(0.1, 100.0, unit="m", default=1.0)

    def cells(self) -> tuple[int, int]:
        """Blocks along x and across."""
        return (
            math.ceil(self.length / self.cell - 1e-9),
            math.ceil(self.width / self.cell - 1e-9),
        )

    def check(self) -> list[tuple[str, str]]:
        nx, ny = self.cells()
        if nx * ny > MAX_ROUGH_CELLS:
            return [
                (
                    "cell",
                    f"{self.cell:g} m makes {nx} × {ny} = {nx * ny} blocks; at most "
                    f"{MAX_ROUGH_CELLS} (use larger cells or a smaller patch)",
                )
            ]
        return []


@dataclass(frozen=True)
class Terrain:
    """Flat ground plus steps, a platform, stairs, ramps and rough patches. The controller is
    never told any of it.

    Level changes add up: the ground height at x is the sum of the heights of the steps (the
    platform, the stairs' steps) that cover x, plus what the ramps before x have climbed. The
    lowest level is the floor plane; higher ground is static boxes (rotated boxes for ramps,
    blocks for rough ground). :mod:`sim_host.simulation.terrain` builds the geometry.
    """

    #: Extent of the raised ground across the walking direction, centred on y = 0 (m).
    width: float = bounded(0.5, 100.0, unit="m", default=4.0)
    #: x range that the terrain's boxes cover (m); the start area [x0, 0.3) is always at z = 0.
    extent: tuple[float, float] = bounded(-100.0, 200.0, unit="m", default=(-5.0, 20.0))
    steps: tuple[Step, ...] = ()
    platform: Platform | None = None
    stairs: tuple[Stairs, ...] = ()
    ramps: tuple[Ramp, ...] = ()
    rough: tuple[Rough, ...] = ()

    def check(self) -> list[tuple[str, str]]:
        x0, x1 = self.extent
        if not x0 < 0.0 < START_AREA_END < x1:
            return [("extent", f"[{x0:g}, {x1:g}] must contain [0, {START_AREA_END:g}]")]
        for i, s in enumerate(self.steps):
            if s.x >= x1:
                return [(f"steps[{i}].x", f"{s.x:g} is beyond the terrain's end ({x1:g})")]
        if self.platform is not None and self.platform.x >= x1:
            return [("platform.x", f"{self.platform.x:g} is beyond the terrain's end ({x1:g})")]
        for i, st in enumerate(self.stairs):
            if st.last_edge() >= x1:
                return [
                    (
                        f"stairs[{i}]",
                        f"the flight's last edge at x = {st.last_edge():g} m is beyond the "
                        f"terrain's end ({x1:g})",
                    )
                ]
        from .terrain import problems  # the geometry's own rules (ramps, rough patches)

        return problems(self)

    def level_changes(self) -> list[tuple[float, float, float]]:
        """Every step, the platform and the stairs' steps as (x_start, x_end, height), clipped
        to the extent."""
        x1 = self.extent[1]
        out = [
            (s.x, x1 if s.length is None else min(s.x + s.length, x1), s.height) for s in self.steps
        ]
        if self.platform is not None:
            p = self.platform
            out.append((p.x, min(p.x + p.length, x1), p.height))
        for st in self.stairs:
            out.extend((a, min(b, x1), h) for a, b, h in st.steps(x1))
        return out

    def surface(self) -> list[tuple[float, float, float, float]]:
        """The ground as consecutive straight segments (x_start, x_end, z_start, z_end) over the
        whole extent (without the rough patches' blocks)."""
        from .terrain import surface

        return surface(self)

    def height_at(self, x: float) -> float:
        """Ground height at x (m), on the segments of :meth:`surface`; the floor's level
        outside the extent."""
        segs = self.surface()
        for a, b, za, zb in segs:
            if a <= x < b:
                return za if za == zb else za + (zb - za) * (x - a) / (b - a)
        return min(min(za, zb) for _, _, za, zb in segs)


@dataclass(frozen=True)
class Payload:
    """Extra mass carried rigidly by the torso (a compact load, e.g. a backpack or a battery)."""

    #: The load's mass (kg).
    mass: float = bounded(0.0, 50.0, lo_open=True, unit="kg")
    #: Where its centre of mass sits in the torso frame (m): the pelvis frame, origin midway
    #: between the hip centres, x forward, y left, z up (the torso starts 9 cm above it).
    offset: tuple[float, float, float] = bounded(-1.0, 1.0, unit="m")


@dataclass(frozen=True)
class PushPhase:
    """A push timed by the gait, as the contact sensors see it (the sim host does not know the
    controller's oscillator): the window opens at the ``touchdown``-th touchdown of ``foot``
    at or after sim time ``after``, plus ``fraction`` of that foot's last measured
    touchdown-to-touchdown period (one gait cycle; 0 is the touchdown, about 0.5 the other
    foot's). A touchdown is the debounced event of the sample stream (``touchdown_seq``)."""

    #: Count touchdowns from this sim time on (s).
    after: float = bounded(0.0, 1e6, unit="s", default=0.0)
    #: Which of them (1 = the first at or after ``after``).
    touchdown: int = bounded(1, 100_000, default=1)
    #: Fraction of the last measured period of ``foot`` after that touchdown.
    fraction: float = bounded(0.0, 1.0, hi_open=True, default=0.0)
    foot: Literal["left", "right"] = "left"


@dataclass(frozen=True)
class Push:
    """An impulse on the pelvis in a horizontal direction, spread over a short window: a force
    of impulse / window through MuJoCo's ``xfrc_applied`` (world frame, at the pelvis's centre of
    mass), at a given sim time or gait phase. Each sample whose step carried it reports the force
    in ``disturbance_force``."""

    #: The impulse (N·s): the momentum the push gives the robot, beyond what gravity and the
    #: ground do meanwhile.
    impulse: float = bounded(0.0, 200.0, lo_open=True, unit="N·s")
    #: Its horizontal direction (deg): 0 pushes forward (+x), 90 to the left (+y), ±180 back.
    direction: float = bounded(-180.0, 180.0, unit="deg", default=0.0)
    #: How long the force acts (s); a whole number of 1 ms steps.
    window: float = bounded(0.001, 0.5, unit="s", default=0.1)
    #: Sim time at which the window opens (s): at the first step that starts at or after it.
    time: float | None = bounded(0.0, 1e6, unit="s", default=None)
    #: ... or the gait phase at which it opens (instead of ``time``).
    phase: PushPhase | None = None

    def steps(self) -> int:
        """The window in physics steps."""
        return round(self.window / TIMESTEP)

    def check(self) -> list[tuple[str, str]]:
        if (self.time is None) == (self.phase is None):
            return [("time", "give exactly one of time (s) and phase (a table) for a push")]
        if abs(self.window / TIMESTEP - self.steps()) > 1e-6:
            return [("window", f"{self.window:g} s is not a whole number of 1 ms steps")]
        return []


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
    payload: Payload | None = None
    pushes: tuple[Push, ...] = ()


@dataclass(frozen=True)
class Setup:
    """A loaded config with its robot: everything the sim host needs to start."""

    config_path: Path
    robot_path: Path
    config: SimConfig
    #: The parametric robot (robot.toml), or a user's MJCF robot (a robot file with [source]).
    robot: Robot | ImportedRobot


def load_any_robot(path: str | Path) -> Robot | ImportedRobot:
    """A robot file: one written by ``dmpwalk robot import`` (it has a [source] table naming
    the user's MJCF), or the parametric robot.toml."""
    from .user_model import imported_table, load_imported

    table = imported_table(path)
    if table is not None:
        return load_imported(path, table)
    return load_robot(path)


def load_config(path: str | Path, robot_override: str | Path | None = None) -> Setup:
    """Load a sim config and the robot it names (or ``robot_override``), cross-checked.

    Raises ConfigError naming the file and the field.
    """
    path = Path(path)
    cfg = load_toml(path, SimConfig)
    robot_path = Path(robot_override) if robot_override is not None else path.parent / cfg.robot
    robot = load_any_robot(robot_path)
    for i, (qi, j) in enumerate(zip(cfg.initial.q, robot.joints, strict=True)):
        if j.range is None:
            continue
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
