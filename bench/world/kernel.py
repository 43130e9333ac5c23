"""ctypes binding of the C world kernels (worldkernel.c, built by ``make -C bench/world``).

The per-tick calls (``World.clearance``, ``SonarRing.scan``) on small numpy
arrays cost mostly numpy's per-call overhead; the C kernels do the same
arithmetic in the same order (equal to the numpy reference to the last bit,
``tests/test_world_kernel.py``) in a few microseconds. The numpy code stays
as the reference (``World.reference_*``, ``SonarRing.reference_scan_with_sources``).
"""

from __future__ import annotations

import ctypes
import threading
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
LIBRARY = HERE / "build" / "libworldkernel.so"

# Mirrors worldkernel.h.
HW_ROW = 5
HW_SIGNED, HW_KIND, HW_INDEX, HW_SUB, HW_T = range(HW_ROW)
HW_CONTACT, HW_CONTACT_OK = 7, 6
HW_MAX_CORNERS = 64
HW_ERR_CORNERS = -1
HW_ERR_CONVEX = -2
HW_ERR_FINITE = -3

_D = ctypes.POINTER(ctypes.c_double)
_I = ctypes.POINTER(ctypes.c_int64)
_N = ctypes.c_int64

_WORLD_FIELDS: list[tuple[str, Any]] = [
    ("n_obst", _N), ("radius", _D),
    ("nv", _N), ("vx", _D), ("vy", _D), ("v_owner", _I),
    ("ne", _N), ("e0x", _D), ("e0y", _D), ("e1x", _D), ("e1y", _D), ("edx", _D), ("edy", _D),
    ("e_inv", _D), ("e_endx", _D), ("e_endy", _D), ("e_owner", _I),
    ("npe", _N), ("poly_edges", _I), ("pe0x", _D), ("pe0y", _D), ("pe1x", _D), ("pe1y", _D),
    ("nseg", _N), ("seg_x", _D), ("seg_y", _D), ("seg_dx", _D), ("seg_dy", _D), ("seg_r", _D),
    ("seg_inv", _D), ("seg_is_circle", _I), ("seg_owner", _I),
    ("ndisc", _N), ("disc_x", _D), ("disc_y", _D), ("disc_r", _D), ("disc_owner", _I),
    ("nside", _N), ("side_x", _D), ("side_y", _D), ("side_dx", _D), ("side_dy", _D),
    ("side_owner", _I),
]


class HwWorld(ctypes.Structure):
    """``struct hw_world``: pointers into a PackedWorld's (contiguous copies of) arrays."""

    _fields_ = _WORLD_FIELDS


class HwRing(ctypes.Structure):
    """``struct hw_ring``: a SonarRing's sensors and cone rays."""

    _fields_ = [
        ("n", _N), ("k", _N), ("circles_only", _N),
        ("mount_x", _D), ("mount_y", _D), ("bearing", _D), ("cos_half", _D), ("offsets", _D),
        ("min_range", ctypes.c_double), ("max_range", ctypes.c_double),
    ]


class WorldKernelMissing(RuntimeError):
    """The shared library is not built."""


_lib: ctypes.CDLL | None = None
_lock = threading.Lock()


def library() -> ctypes.CDLL:
    """The loaded kernel library; a clear error naming the make command if it is not built."""
    global _lib
    if _lib is not None:
        return _lib
    with _lock:
        if _lib is None:
            if not LIBRARY.exists():
                raise WorldKernelMissing(
                    f"{LIBRARY} is missing: build it with `make -C bench/world` "
                    "(or `make` at the top of the repository)"
                )
            lib = ctypes.CDLL(str(LIBRARY))
            vp = ctypes.c_void_p
            lib.hw_clearance.argtypes = [vp, vp, _N, vp, vp, vp, vp]
            lib.hw_clearance.restype = ctypes.c_int
            lib.hw_contact.argtypes = [vp, vp, _N, vp, _N, vp]
            lib.hw_contact.restype = ctypes.c_int
            lib.hw_scan.argtypes = [vp, vp, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                    vp, vp]
            lib.hw_scan.restype = None
            _lib = lib
    return _lib


def _pointer(array: np.ndarray, keep: list, dtype: type) -> Any:
    """A pointer to a contiguous copy of ``array`` (kept alive in ``keep``)."""
    flat = np.ascontiguousarray(array, dtype=dtype)
    if flat.size == 0:
        flat = np.zeros(1, dtype=dtype)  # a valid address the kernel never reads
    keep.append(flat)
    return flat.ctypes.data_as(_I if dtype is np.int64 else _D)


class WorldView:
    """A PackedWorld as the C kernels read it: the struct, its address, and scratch types."""

    def __init__(self, pack: Any) -> None:
        keep: list[np.ndarray] = []

        def f(a: np.ndarray) -> Any:
            return _pointer(a, keep, np.float64)

        def i(a: np.ndarray) -> Any:
            return _pointer(a, keep, np.int64)

        count = len(pack.source)
        v_counts = np.diff(pack.offsets["verts"]).astype(np.intp)
        e_counts = np.diff(pack.offsets["e0"]).astype(np.intp)
        ids = np.arange(count)
        e_owner = np.repeat(ids, e_counts)
        self.struct = HwWorld(
            n_obst=count, radius=f(pack.radius),
            nv=len(pack.vx), vx=f(pack.vx), vy=f(pack.vy), v_owner=i(np.repeat(ids, v_counts)),
            ne=len(pack.e0x), e0x=f(pack.e0x), e0y=f(pack.e0y),
            e1x=f(pack.e1[:, 0]), e1y=f(pack.e1[:, 1]), edx=f(pack.edx), edy=f(pack.edy),
            e_inv=f(pack.e_inv), e_endx=f(pack.e_endx), e_endy=f(pack.e_endy),
            e_owner=i(e_owner),
            npe=len(pack.poly_edges), poly_edges=i(pack.poly_edges),
            pe0x=f(pack.poly_e0[:, 0]), pe0y=f(pack.poly_e0[:, 1]),
            pe1x=f(pack.poly_e1[:, 0]), pe1y=f(pack.poly_e1[:, 1]),
            nseg=len(pack.seg_x), seg_x=f(pack.seg_x), seg_y=f(pack.seg_y),
            seg_dx=f(pack.seg_dx), seg_dy=f(pack.seg_dy), seg_r=f(pack.seg_r),
            seg_inv=f(pack.seg_inv), seg_is_circle=i(pack.seg_is_circle),
            seg_owner=i(pack.seg_owner),
            ndisc=len(pack.disc_x), disc_x=f(pack.disc_x), disc_y=f(pack.disc_y),
            disc_r=f(pack.disc_r), disc_owner=i(pack.disc_owner),
            nside=len(pack.side_x), side_x=f(pack.side_x), side_y=f(pack.side_y),
            side_dx=f(pack.side_dx), side_dy=f(pack.side_dy), side_owner=i(pack.side_owner),
        )
        self._keep = keep
        self.address = ctypes.addressof(self.struct)
        self.count = count
        # Per call, fresh output buffers (nodes on other threads may share the pack).
        self.rows_type = ctypes.c_double * (HW_ROW * max(count, 1))
        self.flags_type = ctypes.c_int8 * max(count, 1)
        self.contact_type = ctypes.c_double * HW_CONTACT


def world_view(pack: Any) -> WorldView:
    """The pack's kernel view, built once per pack (a pack is never modified in place)."""
    view = pack._kernel_view
    if view is None:
        view = pack._kernel_view = WorldView(pack)
    return view


def view_contact(pack: Any, outline: np.ndarray, rows: Any, k: int) -> Any:
    """hw_contact for obstacle k (outline contiguous): point_chair, point_obstacle, normal, ok."""
    view = world_view(pack)
    contact = view.contact_type()
    contact[HW_CONTACT_OK] = library().hw_contact(
        view.address, outline.ctypes.data, len(outline), ctypes.addressof(rows), k,
        ctypes.addressof(contact),
    )
    return contact


class RingView:
    """A SonarRing's sensors as ``struct hw_ring``."""

    def __init__(self, mount: np.ndarray, bearing: np.ndarray, cos_half: np.ndarray,
                 offsets: np.ndarray, circles_only: bool, min_range: float,
                 max_range: float) -> None:
        keep: list[np.ndarray] = []
        n, k = offsets.shape
        self.struct = HwRing(
            n=n, k=k, circles_only=int(circles_only),
            mount_x=_pointer(mount[:, 0], keep, np.float64),
            mount_y=_pointer(mount[:, 1], keep, np.float64),
            bearing=_pointer(bearing, keep, np.float64),
            cos_half=_pointer(cos_half, keep, np.float64),
            offsets=_pointer(offsets, keep, np.float64),
            min_range=min_range, max_range=max_range,
        )
        self._keep = keep
        self.address = ctypes.addressof(self.struct)
        self.n = n
        self.readings_type = ctypes.c_double * n
        self.sources_type = ctypes.c_int64 * n
