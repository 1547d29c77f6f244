"""Sole load cells: each sole's normal force shared among four corner cells.

A sole is the bottom face of its foot box, a rectangle of half sizes (hx, hy) about the box's
centre in the foot frame (x forward, y left). Its four cells sit at the corners, in wire order
front-left, front-right, rear-left, rear-right (+x +y, +x −y, −x +y, −x −y). Every contact of
the foot's geom carries its normal force f to the corners bilinearly by where it acts in the
sole frame, (x, y), clamped to the rectangle::

    front-left  = f (hx + x)(hy + y) / (4 hx hy)      front-right = f (hx + x)(hy − y) / (4 hx hy)
    rear-left   = f (hx − x)(hy + y) / (4 hx hy)      rear-right  = f (hx − x)(hy − y) / (4 hx hy)

So the four cells add up to the sole's normal force (what the touch sensor reads: the scalar
normal forces of the foot's contacts), and the force-weighted corner positions give back the
centre of pressure of the (clamped) contact points. With the sole flat on the ground MuJoCo's box
contacts lie at the sole's corners and each cell reads its corner's force; on an edge the whole
load goes to the cells on the supported side.

The contacts come from one MuJoCo contact sensor per foot (``data="found force pos"``, computed by
MuJoCo in the acceleration stage of the step, like the touch sensors), so every array here is a
fixed view made once: a step costs a handful of small numpy operations and no Python loop. The
sensors read the physics; they do not change it.
"""

from __future__ import annotations

import numpy as np

#: Corner order on the wire, per foot.
CORNERS = ("front_left", "front_right", "rear_left", "rear_right")

#: Contacts reported per foot. A sole on a plane has 4, on one box up to 8 (MuJoCo's box-box
#: collider), across an edge or on rough ground several boxes' worth: standing on the finest
#: rough ground allowed (2 cm blocks) up to 32 were seen at landing. Contacts beyond this many
#: would be left out of the cells (`overflow` tells); the cost hardly depends on it (the numpy
#: operations' fixed overhead dominates).
CONTACT_SLOTS = 48

#: Numbers per slot in the sensor's data: how many contacts matched, the force in the contact
#: frame (normal first), the contact position in the world frame.
_SLOT = 7
_FOUND = 0
_NORMAL = 1
_POS = slice(4, 7)


def sensor_xml(foot_geoms: tuple[str, str], names: tuple[str, str]) -> str:
    """The two contact sensors, one per foot geom, in the order the load cells read them."""
    return "\n    ".join(
        f'<contact name="{n}" geom1="{g}" data="found force pos" num="{CONTACT_SLOTS}"/>'
        for g, n in zip(foot_geoms, names, strict=True)
    )


def corner_map(hx: float, hy: float) -> np.ndarray:
    """The 4×4 matrix taking a sole's load moments (Σf, Σf·x, Σf·y, Σf·x·y) to its corners."""
    k = 1.0 / (4.0 * hx * hy)
    return k * np.array(
        [
            [hx * hy, hx * hy, hx * hy, hx * hy],
            [hy, hy, -hy, -hy],
            [hx, -hx, hx, -hx],
            [1.0, -1.0, -1.0, 1.0],
        ]
    )


class SoleLoadCells:
    """Fills ``out`` (2 × 4: per foot, the corners in :data:`CORNERS` order) from the contacts."""

    __slots__ = (
        "_force",
        "_pos",
        "_origin",
        "_axes",
        "_rel",
        "_g",
        "_xy",
        "_x",
        "_y",
        "_xy_prod",
        "_lo",
        "_hi",
        "_mom",
        "_map",
        "_out",
        "_found",
        "_sensordata",
    )

    def __init__(
        self, model, data, foot_geoms: tuple[str, str], sensors: tuple[str, str], out: np.ndarray
    ) -> None:
        ids = [int(model.geom(n).id) for n in foot_geoms]
        stride = ids[1] - ids[0]
        if stride <= 0:
            raise RuntimeError("the left foot's geom must come before the right foot's")
        feet = slice(ids[0], ids[1] + 1, stride)
        # The sole frames, as views of MjData's arrays (they live as long as the data).
        self._origin = data.geom_xpos[feet][:, None, :]  # (2, 1, 3)
        axes = data.geom_xmat[feet].reshape(2, 3, 3)
        if not np.shares_memory(axes, data.geom_xmat):
            raise RuntimeError("cannot view the feet's frames in place")
        self._axes = axes[:, :, 0:2]  # columns: the sole's x and y axes in the world frame

        adr = [int(model.sensor_adr[model.sensor(n).id]) for n in sensors]
        dims = [int(model.sensor_dim[model.sensor(n).id]) for n in sensors]
        if dims != [CONTACT_SLOTS * _SLOT] * 2 or adr[1] != adr[0] + dims[0]:
            raise RuntimeError("the feet's contact sensors are not two adjacent blocks")
        sd = data.sensordata
        block = sd[adr[0] : adr[0] + 2 * dims[0]].reshape(2, CONTACT_SLOTS, _SLOT)
        if not np.shares_memory(block, sd):
            raise RuntimeError("cannot view the contact sensors in place")
        self._sensordata = sd
        self._found = (adr[0] + _FOUND, adr[1] + _FOUND)  # slot 0's count; see overflow()
        self._force = block[:, None, :, _NORMAL]  # (2, 1, N)
        self._pos = block[:, :, _POS]  # (2, N, 3)

        half = [model.geom_size[i][:2] for i in ids]
        if not np.array_equal(half[0], half[1]):
            raise RuntimeError("the two soles differ in size")
        hx, hy = (float(v) for v in half[0])
        n = CONTACT_SLOTS
        # The bounds in the arrays' full shape: broadcasting them costs more than the clamp.
        self._hi = np.broadcast_to(np.array([hx, hy]), (2, n, 2)).copy()
        self._lo = -self._hi
        self._map = corner_map(hx, hy)
        self._rel = np.empty((2, n, 3))
        # Per slot (1, x, y, x·y): the force-weighted sum over slots is a sole's load moments.
        self._g = np.ones((2, n, 4))
        self._xy = self._g[:, :, 1:3]
        self._x, self._y, self._xy_prod = self._g[:, :, 1], self._g[:, :, 2], self._g[:, :, 3]
        self._mom = np.empty((2, 1, 4))
        if out.shape != (2, 4):
            raise ValueError(f"out must be 2 × 4, got {out.shape}")
        self._out = out.reshape(2, 1, 4)
        if not np.shares_memory(self._out, out):
            raise ValueError("out must be reshapeable in place")

    def update(self) -> None:
        """Recompute the corners from the contacts of the step just taken (cheap: 7 ufuncs).

        Empty slots are zero in both force and position, so they add nothing.
        """
        xy = self._xy
        np.subtract(self._pos, self._origin, out=self._rel)
        np.matmul(self._rel, self._axes, out=xy)  # (x, y) of each contact in the sole frame
        np.minimum(xy, self._hi, out=xy)
        np.maximum(xy, self._lo, out=xy)
        np.multiply(self._x, self._y, out=self._xy_prod)
        np.matmul(self._force, self._g, out=self._mom)
        np.matmul(self._mom, self._map, out=self._out)

    def overflow(self) -> bool:
        """Whether either foot had more contacts than the sensor reports (then cells miss some).

        Not checked per step (it costs as much as a tenth of :meth:`update`); the tests check
        it on the terrain that makes the most contacts.
        """
        sd = self._sensordata
        return any(sd[a] > CONTACT_SLOTS for a in self._found)
