"""What the controller needs to know of a user's biped MJCF, as JSON (the Python half of
``dmpwalk robot import``).

``python -m sim_host.simulation.importer --mjcf FILE --map MAP.toml [--fk-samples N --seed S]``
compiles the model with MuJoCo, checks the map against it (:mod:`.robot_map`) and prints one
JSON object (schema ``dmpwalk.robot_import/1``) on stdout: per leg its six joints (axis with the
model's sign, anchor, range, torque limit) and its sole (reference point below the ankle-roll
anchor, centre and size of the sole rectangle), the masses, the standing heights, the held
joints, and optionally ``fk_samples``: MuJoCo's forward kinematics of the sole at seeded random
joint angles, for the controller's FK test. Everything is in the pelvis frame with every joint at
q = 0 (the centre of mass with the held joints at their posture), angles in the model's own sign
(m, rad, kg). A structural error exits 2 with one line on stderr naming the file, the map
field, the joint, body or geom and what was expected; a model MuJoCo cannot compile exits 2 too.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .robot_map import (
    SIDES,
    Pose0,
    RobotMap,
    Sole,
    Structure,
    compile_mjcf,
    load_map,
    resolve,
    sha256,
    sole_at_zero,
    torque_limit,
)
from .strict_toml import ConfigError

SCHEMA = "dmpwalk.robot_import/1"
EXIT_OK = 0
EXIT_ERROR = 2
#: Joint angles drawn for an unlimited joint's FK samples (rad).
UNLIMITED_DRAW = (-1.0, 1.0)


class Imported:
    """A compiled model with its map resolved, and its geometry at q = 0."""

    def __init__(self, mjcf: Path, rmap: RobotMap) -> None:
        self.mjcf = mjcf
        self.map = rmap
        self.spec, self.model = compile_mjcf(mjcf)
        self.structure: Structure = resolve(self.model, rmap, mjcf)
        self.pose = Pose0(self.model, self.structure.pelvis)
        self.soles: tuple[Sole, Sole] = tuple(  # type: ignore[assignment]
            sole_at_zero(self.pose, leg.soles, rmap.path, f"legs.{side}")
            for side, leg in zip(SIDES, self.structure.legs, strict=True)
        )
        self._check_sides()

    def _check_sides(self) -> None:
        """The left leg's hip must be to the left (+y) of the right leg's."""
        y = [self.anchor(leg.joints[0])[1] for leg in self.structure.legs]
        if not y[0] > y[1]:
            raise ConfigError(
                self.map.path,
                "legs.left",
                f"its hip yaw joint is at y = {y[0]:.4g} m, not left of legs.right's "
                f"(y = {y[1]:.4g} m); are the legs swapped?",
            )

    def anchor(self, joint: int) -> np.ndarray:
        return self.pose.point(self.pose.data.xanchor[joint])

    def axis(self, joint: int) -> np.ndarray:
        v = self.pose.direction(self.pose.data.xaxis[joint])
        return v / np.linalg.norm(v)

    def reference(self, side: int) -> np.ndarray:
        """The sole point directly below the ankle-roll anchor, at q = 0."""
        a = self.anchor(self.structure.legs[side].joints[-1])
        return np.array([a[0], a[1], self.soles[side].plane])

    @property
    def lowest(self) -> float:
        return min(s.plane for s in self.soles)

    def name(self, obj: mujoco.mjtObj, i: int) -> str:
        return mujoco.mj_id2name(self.model, obj, i)

    def report(self, fk_samples: int = 0, seed: int = 0) -> dict[str, Any]:
        """The import's JSON object."""
        m, st = self.model, self.structure
        legs = {}
        for k, (side, leg) in enumerate(zip(SIDES, st.legs, strict=True)):
            joints = []
            for j in leg.joints:
                joints.append(
                    {
                        "name": self.name(mujoco.mjtObj.mjOBJ_JOINT, j),
                        "axis": _list(self.axis(j)),
                        "anchor": _list(self.anchor(j)),
                        "range": _list(m.jnt_range[j]) if m.jnt_limited[j] else None,
                        "torque_limit": torque_limit(m, j),
                    }
                )
            s = self.soles[k]
            legs[side] = {
                "joints": joints,
                "sole": {
                    "geoms": [self.name(mujoco.mjtObj.mjOBJ_GEOM, g) for g in leg.soles],
                    "reference": _list(self.reference(k)),
                    "centre": [s.centre[0], s.centre[1], s.plane],
                    "length": s.length,
                    "width": s.width,
                },
            }
        com = self.standing_com()
        out: dict[str, Any] = {
            "schema": SCHEMA,
            "source": {
                "mjcf": str(self.mjcf.resolve()),
                "sha256": sha256(self.mjcf),
                "map": str(self.map.path.resolve()),
                "map_sha256": sha256(self.map.path),
            },
            "name": self.spec.modelname,
            "pelvis": self.name(mujoco.mjtObj.mjOBJ_BODY, st.pelvis),
            "total_mass": float(m.body_subtreemass[0]),
            "leg_mass": float(m.body_subtreemass[m.jnt_bodyid[st.legs[0].joints[0]]]),
            "standing": {
                "pelvis_height": -self.lowest,
                "com_height": float(com[2] - self.lowest),
            },
            "legs": legs,
            "held": [
                {"name": self.name(mujoco.mjtObj.mjOBJ_JOINT, j), "posture": p} for j, p in st.held
            ],
        }
        if fk_samples > 0:
            out["fk_samples"] = self.fk_samples(fk_samples, seed)
        return out

    def standing_com(self) -> np.ndarray:
        """The whole model's centre of mass standing: legs at q = 0, held joints at posture."""
        m, pose = self.model, self.pose
        for j, posture in self.structure.held:
            pose.data.qpos[m.jnt_qposadr[j]] = posture
        mujoco.mj_kinematics(m, pose.data)
        mujoco.mj_comPos(m, pose.data)
        com = pose.point(pose.data.subtree_com[0])
        pose.set_zero()
        return com

    def fk_samples(self, n: int, seed: int) -> list[dict[str, Any]]:
        """MuJoCo's FK of each leg's sole at ``n`` random joint angles within the ranges: the
        reference point and the foot frame (the frame fixed to the ankle-roll joint's body that
        is the pelvis frame at q = 0), in the pelvis frame. numpy's default generator from
        ``seed``; all left samples, then all right."""
        m, d, pose = self.model, self.pose.data, self.pose
        rng = np.random.default_rng(seed)
        out = []
        for k, (side, leg) in enumerate(zip(SIDES, self.structure.legs, strict=True)):
            pose.set_zero()
            foot = int(m.jnt_bodyid[leg.joints[-1]])
            o0, r0 = d.xpos[foot].copy(), d.xmat[foot].reshape(3, 3).copy()
            op, rp = pose.frame
            ref_world = op + rp @ self.reference(k)
            ref_local = r0.T @ (ref_world - o0)  # fixed in the foot body
            bounds = [
                tuple(m.jnt_range[j]) if m.jnt_limited[j] else UNLIMITED_DRAW for j in leg.joints
            ]
            for _ in range(n):
                q = [float(rng.uniform(lo, hi)) for lo, hi in bounds]
                pose.set_zero()
                for j, qj in zip(leg.joints, q, strict=True):
                    d.qpos[m.jnt_qposadr[j]] = qj
                mujoco.mj_kinematics(m, d)
                ob, rb = d.xpos[foot], d.xmat[foot].reshape(3, 3)
                ref = pose.point(ob + rb @ ref_local)
                rot = rp.T @ rb @ r0.T @ rp
                out.append({"leg": side, "q": q, "reference": _list(ref), "rotation": rot.tolist()})
        pose.set_zero()
        return out


def _list(v: Any) -> list[float]:
    return [float(x) for x in np.asarray(v).ravel()]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sim_host.simulation.importer",
        description="Print, as JSON, what the controller needs of a biped MJCF and its map.",
    )
    p.add_argument("--mjcf", required=True, help="the robot's MJCF file")
    p.add_argument("--map", required=True, help="the map file (legs, soles, pelvis, hold)")
    p.add_argument("--fk-samples", type=int, default=0, help="FK samples per leg (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the FK samples (default 0)")
    args = p.parse_args(argv)
    if not 0 <= args.fk_samples <= 100_000:
        p.error(f"--fk-samples {args.fk_samples}: allowed 0..100000")
    if args.seed < 0:
        p.error(f"--seed {args.seed}: must be >= 0")
    try:
        rmap = load_map(args.map)
        imported = Imported(Path(args.mjcf), rmap)
        report = imported.report(args.fk_samples, args.seed)
    except ConfigError as e:
        print(f"{e}", file=sys.stderr)
        return EXIT_ERROR
    json.dump(report, sys.stdout)
    sys.stdout.write("\n")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
