"""Offscreen rendering of a recorded run: ``python -m sim_host.figures.render ...``.

A run's ``telemetry.csv`` holds, per tick, the pelvis position and orientation (roll, pitch,
yaw) and the measured joint angles, which is the whole configuration of the robot. This module
replays it in the same model (built from the same robot.toml and sim config) and renders frames
with MuJoCo's offscreen renderer, headless (``MUJOCO_GL=egl``, set here if unset), so the
realtime loop never pays for rendering.

Kinds:

- ``video``: an animated GIF of the run (default 25 frames per second of sensor time).
- :func:`strip`: a picture strip of snapshots at given times of one or more runs (the paper's
  Fig. 4), drawn from a spec file (``python -m sim_host.figures --spec FILE``, kind ``strip``).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

from .. import wire  # noqa: E402
from ..simulation.config import load_config  # noqa: E402
from ..simulation.model import CAMERA  # noqa: E402
from ..simulation.plant import plant_model  # noqa: E402
from .spec import Strip  # noqa: E402


def read_poses(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times and qpos rows (pelvis position, quaternion, 12 joints) from a telemetry CSV."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        col = {name: i for i, name in enumerate(header)}
        need = ["t", "pelvis_x", "pelvis_y", "pelvis_z", "roll", "pitch", "yaw"]
        need += [f"q_{n}" for n in wire.JOINT_NAMES]
        missing = [n for n in need if n not in col]
        if missing:
            raise SystemExit(f"{path}: missing columns {', '.join(missing)}")
        times, poses = [], []
        for row in reader:
            v = [float(row[col[n]]) for n in need]
            roll, pitch, yaw = v[4], v[5], v[6]
            cr, sr = math.cos(roll / 2), math.sin(roll / 2)
            cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
            cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
            quat = [
                cr * cp * cy + sr * sp * sy,
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
            ]
            times.append(v[0])
            poses.append(v[1:4] + quat + v[7:])
    return np.array(times), np.array(poses)


class Scene:
    """A model, its data and an offscreen renderer."""

    def __init__(self, sim_config: str, robot: str | None, width: int, height: int) -> None:
        setup = load_config(sim_config, robot)
        self.model, self.wiring = plant_model(setup)
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.data = mujoco.MjData(self.model)
        self.data.qpos[self.wiring.held_qpos] = self.wiring.held_posture
        self.renderer = mujoco.Renderer(self.model, height=height, width=width)

    def frame(self, qpos: np.ndarray, camera: str = CAMERA) -> np.ndarray:
        """The robot in pose `qpos` (pelvis position, quaternion, the 12 joints in wire order),
        seen by the model's camera `camera`, or with "above" from the side and slightly above,
        following the pelvis (small steps in the ground show)."""
        w = self.wiring
        self.data.qpos[w.free_qpos : w.free_qpos + 7] = qpos[:7]
        self.data.qpos[w.qpos] = qpos[7:]
        mujoco.mj_forward(self.model, self.data)
        if camera == "above":
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = (qpos[0], 0.0, 0.5)
            cam.distance = 3.4
            cam.azimuth = 90.0
            cam.elevation = -12.0
            self.renderer.update_scene(self.data, camera=cam)
        else:
            self.renderer.update_scene(self.data, camera=camera)
        return self.renderer.render()


def video(args: argparse.Namespace) -> None:
    times, poses = read_poses(Path(args.telemetry))
    scene = Scene(args.sim_config, args.robot, args.width, args.height)
    step = 1.0 / args.fps
    frames = []
    t = times[0] + args.start
    end = times[-1] if args.length is None else min(times[-1], t + args.length)
    while t <= end:
        i = int(np.searchsorted(times, t))
        i = min(i, len(times) - 1)
        img = Image.fromarray(scene.frame(poses[i]))
        ImageDraw.Draw(img).text((8, 8), f"t = {times[i]:6.2f} s", fill=(255, 255, 255))
        frames.append(img.convert("P", palette=Image.Palette.ADAPTIVE, colors=128))
        t += step / args.speedup
    if not frames:
        raise SystemExit("no frames in the requested time range")
    frames[0].save(
        args.out,
        save_all=True,
        append_images=frames[1:],
        duration=int(1000 * step),
        loop=0,
        optimize=True,
    )


def strip(spec: Strip) -> None:
    """Snapshots (the spec's rows, one per run): each snapshot captioned with its own caption,
    or with the row's label and its time."""
    rows = []
    w, h = spec.width, spec.height
    for row in spec.rows:
        times, poses = read_poses(Path(row.telemetry))
        scene = Scene(row.sim_config, spec.robot, w, h)
        imgs = []
        for snap in row.snapshots:
            i = min(int(np.searchsorted(times, snap.time)), len(times) - 1)
            img = Image.fromarray(scene.frame(poses[i], spec.camera))
            text = snap.caption or f"{row.label}  t = {times[i]:.1f} s"
            ImageDraw.Draw(img).text((8, 8), text, fill=(255, 255, 255))
            imgs.append(img)
        rows.append(imgs)
    cols = max(len(r) for r in rows)
    sheet = Image.new("RGB", (cols * w, len(rows) * h), (255, 255, 255))
    for r, imgs in enumerate(rows):
        for c, img in enumerate(imgs):
            sheet.paste(img, (c * w, r * h))
    sheet.save(spec.out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_host.figures.render")
    p.add_argument("--robot", help="robot.toml (default: the sim config's)")
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--height", type=int, default=360)
    sub = p.add_subparsers(dest="kind", required=True)
    v = sub.add_parser("video", help="animated GIF of a run")
    v.add_argument("--telemetry", required=True)
    v.add_argument("--sim-config", required=True)
    v.add_argument("--out", required=True)
    v.add_argument("--fps", type=float, default=20.0)
    v.add_argument("--speedup", type=float, default=1.0, help="sensor seconds per video second")
    v.add_argument("--start", type=float, default=0.0)
    v.add_argument("--length", type=float)
    a = p.parse_args(argv)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    video(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
