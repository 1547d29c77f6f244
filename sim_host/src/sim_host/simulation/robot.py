"""The robot description, ``configs/robot.toml``, as typed and validated dataclasses.

robot.toml is the single source of truth for the biped (its header comment gives the frames and
sign conventions); the MJCF is built from it (:mod:`.model`) and the controller's leg
kinematics read the same file. Its rules are the controller's: every numeric range comes from
:mod:`.robot_limits`, generated from the Rust robot model (``make wire``), so a file the
controller accepts loads here and one it refuses is refused here too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import wire
from . import robot_limits
from .strict_toml import bounded, load_toml

FORMAT_VERSION = robot_limits.FORMAT_VERSION


def _rule(field: str) -> Any:
    """A dataclass field with the controller's bounds of ``field`` (its TOML path)."""
    lo, hi, lo_open, hi_open, unit = robot_limits.FIELDS[field]
    return bounded(lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit)


def _in(bounds: tuple[float, float, bool, bool, str], x: float) -> bool:
    lo, hi, lo_open, hi_open, _ = bounds
    above = x > lo if lo_open else x >= lo
    below = x < hi if hi_open else x <= hi
    return above and below


# Every joint range lies within the widest of the per-joint bounds (checked per joint below).
_RANGE_LO = min(b[0] for b in robot_limits.JOINT_RANGES.values())
_RANGE_HI = max(b[1] for b in robot_limits.JOINT_RANGES.values())


@dataclass(frozen=True)
class Geometry:
    """Link lengths and body sizes (m)."""

    hip_offset_y: float = _rule("geometry.hip_offset_y")
    thigh_length: float = _rule("geometry.thigh_length")
    shank_length: float = _rule("geometry.shank_length")
    ankle_height: float = _rule("geometry.ankle_height")
    foot_length: float = _rule("geometry.foot_length")
    foot_width: float = _rule("geometry.foot_width")
    foot_thickness: float = _rule("geometry.foot_thickness")
    foot_centre_x: float = _rule("geometry.foot_centre_x")
    torso_height: float = _rule("geometry.torso_height")
    torso_width: float = _rule("geometry.torso_width")
    torso_depth: float = _rule("geometry.torso_depth")
    head_height: float = _rule("geometry.head_height")

    def check(self) -> list[tuple[str, str]]:
        if self.foot_thickness >= self.ankle_height:
            return [
                (
                    "foot_thickness",
                    f"{self.foot_thickness:g} must be below ankle_height ({self.ankle_height:g})",
                )
            ]
        if abs(self.foot_centre_x) >= self.foot_length / 2:
            return [
                (
                    "foot_centre_x",
                    "the ankle must lie above the sole: |foot_centre_x| < foot_length/2 "
                    f"({self.foot_length / 2:g})",
                )
            ]
        return []


@dataclass(frozen=True)
class Masses:
    """Body masses (kg); torso includes arms and head."""

    pelvis: float = _rule("mass.pelvis")
    torso: float = _rule("mass.torso")
    thigh: float = _rule("mass.thigh")
    shank: float = _rule("mass.shank")
    foot: float = _rule("mass.foot")

    def total(self) -> float:
        return self.pelvis + self.torso + 2 * (self.thigh + self.shank + self.foot)


@dataclass(frozen=True)
class Joint:
    """One actuated joint: its wire name, range (rad) and torque limit (N·m)."""

    name: str
    range: tuple[float, float] = bounded(_RANGE_LO, _RANGE_HI, unit="rad")
    torque_limit: float = _rule("joint.torque_limit")

    def check(self) -> list[tuple[str, str]]:
        lo, hi = self.range
        bounds = robot_limits.JOINT_RANGES.get(self.name)
        if bounds is not None and not (_in(bounds, lo) and _in(bounds, hi)):
            return [
                (
                    "range",
                    f"[{lo:g}, {hi:g}]: both ends must lie within [{bounds[0]:g}, {bounds[1]:g}] "
                    f"rad for {self.name} (the leg IK's range)",
                )
            ]
        if not lo < hi:
            return [("range", f"[{lo:g}, {hi:g}] is empty; need lo < hi")]
        if not lo <= 0.0 <= hi:
            return [("range", f"[{lo:g}, {hi:g}] must contain 0 (the straight-leg pose)")]
        return []


@dataclass(frozen=True)
class Drive:
    """Joint drive properties, the same for every joint."""

    armature: float = _rule("drive.armature")
    damping: float = _rule("drive.damping")


@dataclass(frozen=True)
class Robot:
    """The whole robot description (robot.toml)."""

    format_version: int
    name: str
    geometry: Geometry
    mass: Masses
    joint: tuple[Joint, ...]
    drive: Drive

    def check(self) -> list[tuple[str, str]]:
        if self.format_version != FORMAT_VERSION:
            return [
                (
                    "format_version",
                    f"{self.format_version} unsupported; expected {FORMAT_VERSION}",
                )
            ]
        if not self.name.strip():
            return [("name", "must be a non-empty string")]
        names = tuple(j.name for j in self.joint)
        if len(names) != wire.JOINT_COUNT:
            return [
                (
                    "joint",
                    f"{len(names)} joints; expected {wire.JOINT_COUNT} in the order "
                    f"{', '.join(wire.JOINT_NAMES)}",
                )
            ]
        for i, (got, want) in enumerate(zip(names, wire.JOINT_NAMES, strict=True)):
            if got != want:
                return [
                    (
                        f"joint[{i}].name",
                        f"{got!r}; expected {want!r} (the wire order of ipc_schema::JOINT_NAMES)",
                    )
                ]
        return []

    @property
    def joints(self) -> tuple[Joint, ...]:
        return self.joint

    @property
    def standing_hip_height(self) -> float:
        """Pelvis origin above the sole with straight legs (m)."""
        g = self.geometry
        return g.thigh_length + g.shank_length + g.ankle_height

    @property
    def height(self) -> float:
        """Overall height standing with straight legs (m): sole to the top of the head."""
        g = self.geometry
        return self.standing_hip_height + g.torso_height + g.head_height


def load_robot(path: str | Path) -> Robot:
    """Load and validate robot.toml; raises ConfigError naming the file and field."""
    return load_toml(Path(path), Robot)
