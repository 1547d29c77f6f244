"""Forward kinematics of the built model, for checking the controller's own FK against MuJoCo.

``python -m sim_host.simulation.kinematics --robot configs/robot.toml`` reads lines from stdin,
each a JSON array of the 12 joint angles in wire order (rad), and for each writes one JSON line::

    {"left_sole": [x, y, z], "right_sole": [...], "left_ankle": [...], "right_ankle": [...]}

in the pelvis frame (pelvis at the origin with identity orientation), computed by MuJoCo's
``mj_kinematics`` on the model built from robot.toml. The sole points are the ``*_sole`` sites
(directly below each ankle centre, in the foot frame); the ankles are the foot bodies' origins
(the ankle centres). Output is flushed per line. A malformed line ends the tool with a message on
stderr and exit code 1; a bad robot.toml with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable, Sequence
from typing import TextIO

import mujoco

from .. import wire
from . import model as mdl
from .robot import load_robot
from .strict_toml import ConfigError


class Kinematics:
    """mj_kinematics on the biped with the pelvis fixed at the origin."""

    def __init__(self, robot_path: str) -> None:
        self.model = mdl.compile_model(load_robot(robot_path))
        self.data = mujoco.MjData(self.model)
        self._sites = [self.model.site(n).id for n in mdl.SOLE_SITES]
        self._feet = [self.model.body(n).id for n in mdl.FOOT_BODIES]

    def points(self, q: Sequence[float]) -> dict[str, list[float]]:
        d = self.data
        d.qpos[0:7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        d.qpos[7:19] = q
        mujoco.mj_kinematics(self.model, d)
        return {
            "left_sole": d.site_xpos[self._sites[0]].tolist(),
            "right_sole": d.site_xpos[self._sites[1]].tolist(),
            "left_ankle": d.xpos[self._feet[0]].tolist(),
            "right_ankle": d.xpos[self._feet[1]].tolist(),
        }


def _parse(line: str, lineno: int) -> list[float]:
    try:
        v = json.loads(line)
    except json.JSONDecodeError as e:
        raise ValueError(f"line {lineno}: not JSON: {e}") from None
    if (
        not isinstance(v, list)
        or len(v) != wire.JOINT_COUNT
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
        or not all(math.isfinite(x) for x in v)
    ):
        raise ValueError(
            f"line {lineno}: expected a JSON array of {wire.JOINT_COUNT} finite numbers "
            f"(joint angles in wire order), got {line.strip()[:80]!r}"
        )
    return [float(x) for x in v]


def serve(kin: Kinematics, lines: Iterable[str], out: TextIO) -> None:
    """Answer each non-empty line of joint angles with one JSON line of points."""
    for lineno, line in enumerate(lines, 1):
        if not line.strip():
            continue
        out.write(json.dumps(kin.points(_parse(line, lineno))) + "\n")
        out.flush()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sim_host.simulation.kinematics",
        description="Sole and ankle positions in the pelvis frame for joint angles on stdin.",
    )
    p.add_argument("--robot", required=True, help="robot.toml")
    args = p.parse_args(argv)
    try:
        kin = Kinematics(args.robot)
    except ConfigError as e:
        print(f"sim_host.simulation.kinematics: {e}", file=sys.stderr)
        return 2
    try:
        serve(kin, sys.stdin, sys.stdout)
    except ValueError as e:
        print(f"sim_host.simulation.kinematics: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
