"""The robot description, ``configs/robot.toml``, as typed and validated dataclasses.

robot.toml is the single source of truth for the biped (its header comment gives the frames and
sign conventions); the MJCF is built from it (:mod:`sim_host.model`) and the controller's leg
kinematics read the same file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import wire
from .strict_toml import bounded, load_toml

FORMAT_VERSION = 1


@dataclass(frozen=True)
class Geometry:
    """Link lengths and body sizes (m)."""

    hip_offset_y: float = bounded(0.0, 0.5, lo_open=True, unit="m")
    thigh_length: float = bounded(0.0, 1.0, lo_open=True, unit="m")
    shank_length: float = bounded(0.0, 1.0, lo_open=True, unit="m")
    ankle_height: float = bounded(0.0, 0.5, lo_open=True, unit="m")
    foot_length: float = bounded(0.0, 1.0, lo_open=True, unit="m")
    foot_width: float = bounded(0.0, 0.5, lo_open=True, unit="m")
    foot_thickness: float = bounded(0.0, 0.2, lo_open=True, unit="m")
    foot_centre_x: float = bounded(-0.5, 0.5, unit="m")
    torso_height: float = bounded(0.0, 2.0, lo_open=True, unit="m")
    torso_width: float = bounded(0.0, 1.0, lo_open=True, unit="m")
    torso_depth: float = bounded(0.0, 1.0, lo_open=True, unit="m")
    head_height: float = bounded(0.0, 0.5, unit="m")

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

    pelvis: float = bounded(0.0, 200.0, lo_open=True, unit="kg")
    torso: float = bounded(0.0, 200.0, lo_open=True, unit="kg")
    thigh: float = bounded(0.0, 50.0, lo_open=True, unit="kg")
    shank: float = bounded(0.0, 50.0, lo_open=True, unit="kg")
    foot: float = bounded(0.0, 20.0, lo_open=True, unit="kg")

    def total(self) -> float:
        return self.pelvis + self.torso + 2 * (self.thigh + self.shank + self.foot)


@dataclass(frozen=True)
class Joint:
    """One actuated joint: its wire name, range (rad) and torque limit (N·m)."""

    name: str
    range: tuple[float, float] = bounded(-3.2, 3.2, unit="rad")
    torque_limit: float = bounded(0.0, 2000.0, lo_open=True, unit="N·m")

    def check(self) -> list[tuple[str, str]]:
        lo, hi = self.range
        if not lo < hi:
            return [("range", f"[{lo:g}, {hi:g}] is empty; need lo < hi")]
        if not lo <= 0.0 <= hi:
            return [("range", f"[{lo:g}, {hi:g}] must contain 0 (the straight-leg pose)")]
        return []


@dataclass(frozen=True)
class Drive:
    """Joint drive properties, the same for every joint."""

    armature: float = bounded(0.0, 10.0, unit="kg·m²")
    damping: float = bounded(0.0, 100.0, unit="N·m·s/rad")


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
            return [("format_version", f"{self.format_version} unsupported; expected 1")]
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


def load_robot(path: str | Path) -> Robot:
    """Load and validate robot.toml; raises ConfigError naming the file and field."""
    return load_toml(Path(path), Robot)
