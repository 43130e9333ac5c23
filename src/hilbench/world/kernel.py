"""ctypes binding of the C world kernels (worldkernel.c, built by ``make -C src/hilbench/world``).

The per-tick calls (``World.clearance``, ``SonarRing.scan``) on small numpy
arrays cost mostly numpy's per-call overhead; the C kernels do the same
arithmetic in the same order (equal to the numpy reference to the last bit,
``tests/world/test_world_kernel.py``) in a few microseconds. The numpy code stays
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

# Pointers as plain addresses: setting a c_void_p field from an int is cheap.
_D = _I = ctypes.c_void_p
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
                    f"{LIBRARY} is missing: build it with `make -C src/hilbench/world` "
                    "(or `make` at the top of the repository)"
                )
            lib = ctypes.CDLL(str(LIBRARY))
            vp = ctypes.c_void_p
            lib.hw_clearance.argtypes = [vp, vp, _N, vp, vp, vp, vp]
            lib.hw_clearance.restype = ctypes.c_int
            d = ctypes.c_double
            lib.hw_chair_outline.argtypes = [d, d, d, d, d, vp]
            lib.hw_chair_outline.restype = None
            lib.hw_chair_clearance.argtypes = [vp, d, d, d, d, d, vp, vp, vp, vp, vp]
            lib.hw_chair_clearance.restype = ctypes.c_int
            lib.hw_contact.argtypes = [vp, vp, _N, vp, _N, vp]
            lib.hw_contact.restype = ctypes.c_int
            lib.hw_scan.argtypes = [vp, vp, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                    vp, vp]
            lib.hw_scan.restype = None
            _lib = lib
    return _lib


def _pointer(array: np.ndarray, keep: list, dtype: type) -> int:
    """The address of a contiguous copy of ``array`` (kept alive in ``keep``)."""
    flat = np.ascontiguousarray(array, dtype=dtype)
    if flat.size == 0:
        flat = np.zeros(1, dtype=dtype)  # a valid address the kernel never reads
    keep.append(flat)
    return flat.ctypes.data


# The struct's arrays by kind, in field order: each PackedWorld gets one contiguous float
# buffer and one int buffer, and the fields point into them (one copy, not forty).
_FLOATS = ("radius", "vx", "vy", "e0x", "e0y", "e1x", "e1y", "edx", "edy", "e_inv", "e_endx",
           "e_endy", "pe0x", "pe0y", "pe1x", "pe1y", "seg_x", "seg_y", "seg_dx", "seg_dy",
           "seg_r", "seg_inv", "disc_x", "disc_y", "disc_r", "side_x", "side_y", "side_dx",
           "side_dy")
_INTS = ("v_owner", "e_owner", "poly_edges", "seg_is_circle", "seg_owner", "disc_owner",
         "side_owner")


def _float_arrays(pack: Any) -> dict[str, np.ndarray]:
    return {
        "radius": pack.radius, "vx": pack.vx, "vy": pack.vy, "e0x": pack.e0x, "e0y": pack.e0y,
        "e1x": pack.e1[:, 0], "e1y": pack.e1[:, 1], "edx": pack.edx, "edy": pack.edy,
        "e_inv": pack.e_inv, "e_endx": pack.e_endx, "e_endy": pack.e_endy,
        "pe0x": pack.poly_e0[:, 0], "pe0y": pack.poly_e0[:, 1],
        "pe1x": pack.poly_e1[:, 0], "pe1y": pack.poly_e1[:, 1],
        "seg_x": pack.seg_x, "seg_y": pack.seg_y, "seg_dx": pack.seg_dx, "seg_dy": pack.seg_dy,
        "seg_r": pack.seg_r, "seg_inv": pack.seg_inv,
        "disc_x": pack.disc_x, "disc_y": pack.disc_y, "disc_r": pack.disc_r,
        "side_x": pack.side_x, "side_y": pack.side_y, "side_dx": pack.side_dx,
        "side_dy": pack.side_dy,
    }


def _int_arrays(pack: Any) -> dict[str, np.ndarray]:
    ids = np.arange(len(pack.source))
    return {
        "v_owner": np.repeat(ids, np.diff(pack.offsets["verts"]).astype(np.intp)),
        "e_owner": np.repeat(ids, np.diff(pack.offsets["e0"]).astype(np.intp)),
        "poly_edges": pack.poly_edges, "seg_is_circle": pack.seg_is_circle,
        "seg_owner": pack.seg_owner, "disc_owner": pack.disc_owner,
        "side_owner": pack.side_owner,
    }


def _concatenated(arrays: dict[str, np.ndarray], names: tuple[str, ...],
                  dtype: type) -> tuple[np.ndarray, dict[str, int]]:
    """One buffer holding the arrays back to back, and each one's element offset in it."""
    parts = [arrays[name] for name in names]
    # All 1-D already. The leading pad: an empty array still gets a valid address.
    buffer = np.concatenate([np.zeros(1, dtype=dtype), *parts]).astype(dtype, copy=False)
    offsets, at = {}, 1
    for name, part in zip(names, parts, strict=True):
        offsets[name] = at
        at += part.size
    return buffer, offsets


class _Layout:
    """What depends only on a pack's layout (kept by PackedWorld.replaced, so shared by
    the packs of a walking person): the int arrays, the float arrays' offsets, the
    struct with everything but the float pointers, the output buffer types."""

    def __init__(self, pack: Any) -> None:
        self.ints, int_offsets = _concatenated(_int_arrays(pack), _INTS, np.int64)
        floats = _concatenated(_float_arrays(pack), _FLOATS, np.float64)[1]
        self.float_offsets = list(floats.items())
        base = self.ints.ctypes.data
        count = len(pack.source)
        self.template = HwWorld(
            n_obst=count, nv=len(pack.vx), ne=len(pack.e0x), npe=len(pack.poly_edges),
            nseg=len(pack.seg_x), ndisc=len(pack.disc_x), nside=len(pack.side_x),
            **{name: base + 8 * at for name, at in int_offsets.items()},
        )
        self.count = count
        # Per call, fresh output buffers (nodes on other threads may share the pack).
        self.rows_type = ctypes.c_double * (HW_ROW * max(count, 1))
        self.flags_type = ctypes.c_int8 * max(count, 1)


class WorldView:
    """A PackedWorld as the C kernels read it: the struct, its address, and scratch types."""

    def __init__(self, pack: Any) -> None:
        layout = pack._kernel_layout
        if layout is None:
            layout = pack._kernel_layout = _Layout(pack)
        arrays = _float_arrays(pack)
        floats = np.concatenate([_PAD, *(arrays[name] for name in _FLOATS)])
        base = floats.ctypes.data
        struct = HwWorld.from_buffer_copy(layout.template)
        for name, at in layout.float_offsets:
            setattr(struct, name, base + 8 * at)
        self._keep = (layout.ints, floats)
        self.struct = struct
        self.address = ctypes.addressof(struct)
        self.count = layout.count
        self.rows_type, self.flags_type = layout.rows_type, layout.flags_type
        self.contact_type = _CONTACT


_PAD = np.zeros(1)
_CONTACT = ctypes.c_double * HW_CONTACT
#: A rectangular outline's corners, as hw_chair_outline writes them.
CHAIR_OUTLINE = ctypes.c_double * 8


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
