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
MuJoCo in the acceleration stage of the step, like the touch sensors), in fixed slots of
MjData's sensordata. The per-step work is a small C kernel (``sole.c``, built into ``_sole.so``
by ``make venv``) called through ctypes with pointers fixed at start-up: a few tenths of a
microsecond, where the same arithmetic as numpy operations on the fixed views cost about 12 µs a
step (seven calls of ~1.5 µs fixed overhead each), more than half the physics step. The sensors
and the kernel read the physics; they do not change it.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

#: Corner order on the wire, per foot.
CORNERS = ("front_left", "front_right", "rear_left", "rear_right")

#: Contacts reported per foot. A sole on a plane has 4, on one box up to 8 (MuJoCo's box-box
#: collider), across an edge or on rough ground several boxes' worth: standing on the finest
#: rough ground allowed (2 cm blocks) up to 32 were seen at landing. Contacts beyond this many
#: would be left out of the cells (`overflow` tells); the kernel visits only the filled slots.
CONTACT_SLOTS = 48

#: Numbers per slot in the sensor's data: how many contacts matched, the force in the contact
#: frame (normal first), the contact position in the world frame.
_SLOT = 7
_FOUND = 0
_NORMAL = 1
_POS = 4

#: The compiled kernel, next to this file.
KERNEL = Path(__file__).with_name("_sole.so")


class _Cells(ctypes.Structure):
    """``sole_cells`` of sole.c."""

    _fields_ = [
        ("contacts", ctypes.c_void_p * 2),
        ("origin", ctypes.c_void_p * 2),
        ("frame", ctypes.c_void_p * 2),
        ("out", ctypes.c_void_p),
        ("hx", ctypes.c_double),
        ("hy", ctypes.c_double),
        ("slots", ctypes.c_int),
        ("slot_size", ctypes.c_int),
        ("found", ctypes.c_int),
        ("normal", ctypes.c_int),
        ("pos", ctypes.c_int),
    ]


_kernel = None


def _load_kernel():
    global _kernel
    if _kernel is None:
        if not KERNEL.exists():
            raise RuntimeError(
                f"{KERNEL} is missing: build it with `make venv` "
                f"(cc -O2 -shared -fPIC -o {KERNEL} {KERNEL.with_name('sole.c')})"
            )
        # PyDLL: the call keeps the GIL. The kernel takes a fraction of a microsecond; releasing
        # and retaking the GIL around it would cost more, and could hand the interpreter to
        # another thread for a whole switch interval (5 ms) in the middle of a step.
        lib = ctypes.PyDLL(str(KERNEL))
        fn = lib.sole_update
        fn.argtypes = [ctypes.c_void_p]
        fn.restype = None
        _kernel = fn
    return _kernel


def sensor_xml(foot_geoms: tuple[str, str], names: tuple[str, str]) -> str:
    """The two contact sensors, one per foot geom, in the order the load cells read them."""
    return "\n    ".join(
        f'<contact name="{n}" geom1="{g}" data="found force pos" num="{CONTACT_SLOTS}"/>'
        for g, n in zip(foot_geoms, names, strict=True)
    )


class SoleLoadCells:
    """Fills ``out`` (2 × 4: per foot, the corners in :data:`CORNERS` order) from the contacts."""

    __slots__ = ("_ctx", "_keep", "_found", "_sensordata", "update")

    def __init__(
        self,
        model,
        data,
        foot_geoms: tuple[str, str],
        sensors: tuple[str, str],
        out: np.ndarray,
        frame_kind: str = "geom",
    ) -> None:
        """``foot_geoms`` name the two sole boxes, or with ``frame_kind="site"`` two box sites
        whose frame and half sizes are the sole rectangle's (a sole of several boxes)."""
        if frame_kind == "geom":
            ids = [int(model.geom(n).id) for n in foot_geoms]
            sizes, xpos, xmat = model.geom_size, data.geom_xpos, data.geom_xmat
        elif frame_kind == "site":
            ids = [int(model.site(n).id) for n in foot_geoms]
            sizes, xpos, xmat = model.site_size, data.site_xpos, data.site_xmat
        else:
            raise ValueError(f"frame_kind {frame_kind!r}: expected 'geom' or 'site'")
        adr = [int(model.sensor_adr[model.sensor(n).id]) for n in sensors]
        dims = [int(model.sensor_dim[model.sensor(n).id]) for n in sensors]
        if dims != [CONTACT_SLOTS * _SLOT] * 2:
            raise RuntimeError("the feet's contact sensors are not the load cells' layout")
        half = [sizes[i][:2] for i in ids]
        if not np.array_equal(half[0], half[1]):
            raise RuntimeError("the two soles differ in size")
        if out.shape != (2, 4) or not out.flags["C_CONTIGUOUS"] or out.dtype != np.float64:
            raise ValueError("out must be a contiguous 2 × 4 float64 array")
        sd = data.sensordata
        for a in (sd, xpos, xmat):
            if not a.flags["C_CONTIGUOUS"] or a.dtype != np.float64:
                raise RuntimeError("MjData's arrays are not contiguous float64")
        c = _Cells()
        for f in (0, 1):
            c.contacts[f] = sd.ctypes.data + 8 * adr[f]
            c.origin[f] = xpos.ctypes.data + 8 * 3 * ids[f]
            c.frame[f] = xmat.ctypes.data + 8 * 9 * ids[f]
        c.out = out.ctypes.data
        c.hx, c.hy = (float(v) for v in half[0])
        c.slots, c.slot_size = CONTACT_SLOTS, _SLOT
        c.found, c.normal, c.pos = _FOUND, _NORMAL, _POS
        self._ctx = c
        # The pointers are into these: keep them alive as long as the cells.
        self._keep = (data, out)
        self._sensordata = sd
        self._found = (adr[0] + _FOUND, adr[1] + _FOUND)  # slot 0's count; see overflow()
        #: Recompute the corners from the contacts of the step just taken (a few tenths of a µs).
        self.update = functools.partial(_load_kernel(), ctypes.addressof(c))

    def overflow(self) -> bool:
        """Whether either foot had more contacts than the sensor reports (then cells miss some).

        Not checked per step; the tests check it on the terrain that makes the most contacts.
        """
        sd = self._sensordata
        return any(sd[a] > CONTACT_SLOTS for a in self._found)
