"""The terrain's geometry: the ground profile along x and the static geoms that make it.

The ground is a profile z(x) of straight segments (level ground, steps, ramps) across the
terrain's width, plus rough patches of blocks. MuJoCo gets:

- the floor plane at the lowest level (of the profile, and of the rough blocks' bottoms);
- one box per level segment above the floor, from the floor up to the segment (as before);
- one rotated box per sloped segment, its top face exactly on the segment. A box's end faces are
  square to its top, so at the low end of a ramp, where the next ground is at least as high
  (a ramp's foot on level ground, a V between two ramps), the face leans away under the surface
  and would leave a crack below it; there the ramp's box reaches on under the neighbouring
  ground, hidden by it, far enough to close the crack to the floor. At a ramp's high end the
  face leans under the neighbour, which hides it, unless the neighbour is lower: a ramp whose top
  meets a drop would overhang the drop, and is refused (leave level ground between them);
- per rough patch, a block per cell (top at the level plus its random height, bottom at the
  floor) and, if the patch is narrower than the terrain, level boxes beside it.

All of them carry the ``terrain`` default class, so the contact parameters (friction, solref,
condim) are those of the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import Rough, Terrain

#: Two heights or slopes closer than this are the same (m, or m/m).
EPS = 1e-12
#: A ramp's box reaches this far below the floor (m), so no part of its bottom shows.
RAMP_DEPTH_MARGIN = 0.05
#: ... and this much further under the neighbour than the crack it closes needs (m).
RAMP_OVERLAP_MARGIN = 0.001

Segment = tuple[float, float, float, float]  # x_start, x_end, z_start, z_end


@dataclass(frozen=True)
class Box:
    """One static box geom: centre, half sizes, orientation (w, x, y, z; None: axis-aligned)."""

    name: str
    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    quat: tuple[float, float, float, float] | None = None


def _slope(seg: Segment) -> float:
    a, b, za, zb = seg
    return (zb - za) / (b - a)


def surface(terrain: Terrain) -> list[Segment]:
    """The profile as consecutive straight segments over the whole extent, merged where the
    ground goes on straight."""
    x0, x1 = terrain.extent
    changes = terrain.level_changes()
    ramps = [(r.x, r.x + r.length, r.rise()) for r in terrain.ramps]
    cuts = sorted(
        {
            x0,
            x1,
            *(a for a, _, _ in changes),
            *(b for _, b, _ in changes),
            *(a for a, _, _ in ramps),
            *(b for _, b, _ in ramps),
        }
    )

    def climbed(x: float) -> float:
        return sum(h * min(max((x - a) / (b - a), 0.0), 1.0) for a, b, h in ramps)

    segments: list[Segment] = []
    for a, b in zip(cuts, cuts[1:], strict=False):
        mid = 0.5 * (a + b)
        z = sum(h for s, e, h in changes if s <= mid < e)
        za, zb = (z, z) if not ramps else (z + climbed(a), z + climbed(b))
        if segments:
            pa, _, pza, pzb = segments[-1]
            level = abs(pza - pzb) < EPS and abs(za - zb) < EPS
            if abs(pzb - za) < EPS and (
                level or abs(_slope(segments[-1]) - (zb - za) / (b - a)) < EPS
            ):
                segments[-1] = (pa, b, za, zb) if level else (pa, b, pza, zb)
                continue
        segments.append((a, b, za, zb))
    return segments


def is_level(seg: Segment) -> bool:
    return abs(seg[2] - seg[3]) < EPS


def floor_level(terrain: Terrain, segments: list[Segment] | None = None) -> float:
    """The floor plane's height: the lowest ground there is."""
    segs = surface(terrain) if segments is None else segments
    lows = [za for _, _, za, _ in segs] + [zb for _, _, _, zb in segs]
    lows += [_rough_base(segs, r) - r.amplitude for r in terrain.rough]
    return min(0.0, *lows)


def _rough_base(segments: list[Segment], r: Rough) -> float:
    """The level under a rough patch (checked to be one level segment by :func:`problems`)."""
    for a, b, za, _ in segments:
        if a <= r.x < b:
            return za
    return 0.0


def _ramp_of(terrain: Terrain, seg: Segment) -> int:
    """Index of the ramp a sloped segment belongs to."""
    mid = 0.5 * (seg[0] + seg[1])
    return next(i for i, r in enumerate(terrain.ramps) if r.x <= mid < r.x + r.length)


def problems(terrain: Terrain) -> list[tuple[str, str]]:
    """What the geometry cannot build, as (field, message) pairs for the config's check."""
    x1 = terrain.extent[1]
    ramps = sorted(enumerate(terrain.ramps), key=lambda ir: ir[1].x)
    for i, r in ramps:
        if r.x + r.length > x1:
            return [
                (
                    f"ramps[{i}].length",
                    f"the ramp ends at x = {r.x + r.length:g} m, beyond the terrain's end ({x1:g})",
                )
            ]
    for (i, r), (j, q) in zip(ramps, ramps[1:], strict=False):
        if q.x < r.x + r.length - EPS:
            return [(f"ramps[{j}].x", f"{q.x:g} m is on ramps[{i}] (ramps may not overlap)")]
    segs = surface(terrain)
    for k, seg in enumerate(segs):
        if is_level(seg):
            continue
        a, b, za, zb = seg
        up = zb > za
        if up and k + 1 < len(segs) and segs[k + 1][2] < zb - EPS:
            i = _ramp_of(terrain, seg)
            return [
                (
                    f"ramps[{i}]",
                    f"its top at x = {b:g} m meets lower ground (a drop); its box would overhang "
                    "the drop: leave level ground between a ramp and a drop",
                )
            ]
        if not up and k > 0 and segs[k - 1][3] < za - EPS:
            i = _ramp_of(terrain, seg)
            return [
                (
                    f"ramps[{i}]",
                    f"its top at x = {a:g} m meets lower ground (a rise onto the ramp); its box "
                    "would overhang it: leave level ground between a rise and a ramp",
                )
            ]
    patches = sorted(enumerate(terrain.rough), key=lambda ir: ir[1].x)
    for i, r in patches:
        end = r.x + r.length
        if end > x1:
            return [(f"rough[{i}].length", f"the patch ends at x = {end:g} m, beyond {x1:g}")]
        if r.width > terrain.width:
            return [
                (
                    f"rough[{i}].width",
                    f"{r.width:g} m is wider than the terrain ({terrain.width:g} m)",
                )
            ]
        under = [s for s in segs if s[0] < end - EPS and s[1] > r.x + EPS]
        if len(under) != 1 or not is_level(under[0]):
            return [
                (
                    f"rough[{i}]",
                    f"x from {r.x:g} to {end:g} m is not level ground (a step, stair or ramp "
                    "lies under the patch); rough patches lie on level ground",
                )
            ]
    for (i, r), (j, q) in zip(patches, patches[1:], strict=False):
        if q.x < r.x + r.length - EPS:
            return [(f"rough[{j}].x", f"{q.x:g} m is on rough[{i}] (patches may not overlap)")]
    return []


def rough_heights(r: Rough) -> np.ndarray:
    """The patch's block heights about its level (m), nx × ny, from its seed alone."""
    nx, ny = r.cells()
    return np.random.default_rng(r.seed).uniform(-r.amplitude, r.amplitude, size=(nx, ny))


def _room(x: float, direction: float, seg: Segment, patches: list[Rough]) -> float:
    """How far from x (a junction) into the level segment ``seg`` a ramp's box may reach
    without showing between a rough patch's blocks: to the segment's middle or the nearest
    patch, whichever is nearer."""
    room = 0.5 * (seg[1] - seg[0])
    for r in patches:
        near = r.x + r.length if direction < 0 else r.x
        gap = (x - near) if direction < 0 else (near - x)
        if gap >= -EPS and seg[0] - EPS <= near <= seg[1] + EPS:
            room = min(room, max(gap, 0.0))
    return room


def _ramp_box(
    name: str,
    seg: Segment,
    prev: Segment | None,
    nxt: Segment | None,
    floor: float,
    half_w: float,
    patches: list[Rough],
) -> Box:
    a, b, za, zb = seg
    s = (zb - za) / (b - a)
    theta = math.atan(s)
    thick = max(za, zb) - floor + RAMP_DEPTH_MARGIN
    # The crack under the low end is thick · sin θ wide at the box's bottom.
    reach = thick * abs(math.sin(theta)) + RAMP_OVERLAP_MARGIN
    ext_a = ext_b = 0.0
    if s > 0 and prev is not None and prev[3] >= za - EPS:
        e = min(reach, _room(a, -1.0, prev, patches))
        if za - s * e <= prev[3] - _slope(prev) * e + EPS:  # hidden under the neighbour
            ext_a = e
    if s < 0 and nxt is not None and nxt[2] >= zb - EPS:
        e = min(reach, _room(b, 1.0, nxt, patches))
        if zb + s * e <= nxt[2] + _slope(nxt) * e + EPS:
            ext_b = e
    xa, xb = a - ext_a, b + ext_b
    xc = 0.5 * (xa + xb)
    zc = za + s * (xc - a)
    # The top face's normal n = (−sin θ, 0, cos θ); the centre lies thick / 2 below the top.
    cx = xc + math.sin(theta) * thick / 2
    cz = zc - math.cos(theta) * thick / 2
    half_len = 0.5 * (xb - xa) / math.cos(theta)
    # Rotation about y by −θ takes the box's x axis to (cos θ, 0, sin θ): up the slope.
    quat = (math.cos(theta / 2), 0.0, -math.sin(theta / 2), 0.0)
    return Box(name, (cx, 0.0, cz), (half_len, half_w, thick / 2), quat)


def boxes(terrain: Terrain) -> tuple[float, list[Box]]:
    """The floor level and every static box above it, in a fixed order (see the module doc)."""
    segs = surface(terrain)
    floor = floor_level(terrain, segs)
    half_w = terrain.width / 2
    out: list[Box] = []
    patches = sorted(terrain.rough, key=lambda r: r.x)

    def name() -> str:
        return f"terrain_{len(out)}"

    for k, seg in enumerate(segs):
        a, b, za, zb = seg
        if not is_level(seg):
            prev = segs[k - 1] if k > 0 else None
            nxt = segs[k + 1] if k + 1 < len(segs) else None
            out.append(_ramp_box(name(), seg, prev, nxt, floor, half_w, patches))
            continue
        top = za
        if top <= floor + EPS:
            continue
        # Level ground, less the rough patches on it (their own blocks stand there).
        pieces, at = [], a
        for r in patches:
            if a <= r.x < b:
                pieces.append((at, r.x))
                at = r.x + r.length
        pieces.append((at, b))
        for pa, pb in pieces:
            if pb - pa > EPS:
                out.append(
                    Box(
                        name(),
                        ((pa + pb) / 2, 0.0, (top + floor) / 2),
                        ((pb - pa) / 2, half_w, (top - floor) / 2),
                    )
                )
    for p, r in enumerate(terrain.rough):
        out.extend(_rough_boxes(p, r, _rough_base(segs, r), floor, half_w))
    return floor, out


def _rough_boxes(p: int, r: Rough, base: float, floor: float, half_w: float) -> list[Box]:
    heights = rough_heights(r)
    nx, ny = heights.shape
    cx, cy = r.length / nx, r.width / ny
    out = []
    for i in range(nx):
        x = r.x + (i + 0.5) * cx
        for j in range(ny):
            y = -r.width / 2 + (j + 0.5) * cy
            top = base + float(heights[i, j])
            centre, half = (x, y, (top + floor) / 2), (cx / 2, cy / 2, (top - floor) / 2)
            out.append(Box(f"rough{p}_{i}_{j}", centre, half))
    side = half_w - r.width / 2
    if side > EPS:
        xm, zm = r.x + r.length / 2, (base + floor) / 2
        for k, sign in enumerate((1.0, -1.0)):
            out.append(
                Box(
                    f"rough{p}_side_{k}",
                    (xm, sign * (r.width / 2 + side / 2), zm),
                    (r.length / 2, side / 2, (base - floor) / 2),
                )
            )
    return out
