"""Occlusion and closest-hit queries in ray packets of 8, on the Embree 4 library that embreex ships.

embreex wraps only Embree's single-ray queries, one Python call per batch and one C call per ray.
Embree itself also traces packets (`rtcOccluded8`, `rtcIntersect8`), which suits the bake's
coherent rays: neighbouring texels toward the same light. This module binds the few Embree 4
calls it needs with ctypes, and compiled loops (numba, without the GIL) fill and trace the
packets: `EmbreeScene.occluded` / `EmbreeScene.intersect` for ray arrays, and `packet_set` with
`packet_trace` / `packet_occluded` (occlusion) or `packet_intersect` / `packet_hit` (closest
hits) for loops that build their rays as they go (jaxlm.baker.kernels, jaxlm.baker.paths).
benchmarks/bake.py compares them with bare embreex; on this AVX2 machine, packets of 4 and 16
were slower than 8 in a trial.

Same semantics as embreex: tnear 0, a ray is occluded by any triangle hit within (0, tfar), and
its closest hit is the nearest triangle hit within (0, tfar).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import glob
import os
import weakref

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

WIDTH = 8                  # rays per packet: the AVX2 width
_RAY_FLOATS = 12           # RTCRay8: org xyz, tnear, dir xyz, time, tfar, mask, id, flags (× 8)
# RTCHit8 follows RTCRay8 in an RTCRayHit8: Ng xyz, u, v, primID, geomID, instID[levels] and,
# in builds with instance arrays, instPrimID[levels] (× 8). Room for 8 instance levels each.
_HIT_WORDS = 7 + 2 * 8
_U, _V, _PRIM, _GEOM, _INST = 15, 16, 17, 18, 19   # word rows (× 8 lanes) in the RTCRayHit8
_INVALID_ID = 0xFFFFFFFF   # RTC_INVALID_GEOMETRY_ID
_ALL_MASK = 0xFFFFFFFF
# Embree 4 enums (rtcore_common.h, rtcore_buffer.h, rtcore_geometry.h)
_GEOMETRY_TRIANGLE = 0
_BUFFER_INDEX, _BUFFER_VERTEX = 0, 1
_FORMAT_UINT3, _FORMAT_FLOAT3 = 0x5003, 0x9003
BUILD_QUALITY = {"low": 0, "medium": 1, "high": 2}


def _find_library() -> str:
    """The Embree 4 shared library: embreex's bundled copy (auditwheel puts it in
    site-packages/embreex.libs), else a system libembree4."""
    import embreex

    site = os.path.dirname(os.path.dirname(os.path.abspath(embreex.__file__)))
    found = sorted(glob.glob(os.path.join(site, "embreex.libs", "libembree4*.so*")))
    path = found[0] if found else ctypes.util.find_library("embree4")
    if not path:
        raise ImportError("jaxlm.baker.embree: no Embree 4 library (looked in embreex.libs, the system)")
    return path


_LIB = ctypes.CDLL(_find_library())
_P = ctypes.c_size_t       # pointers and handles pass as integers (the same registers on x86-64)


def _bind(name: str, args: list, result=None):
    function = getattr(_LIB, name)
    function.argtypes, function.restype = args, result
    return function


_new_device = _bind("rtcNewDevice", [ctypes.c_char_p], _P)
_release_device = _bind("rtcReleaseDevice", [_P])
_device_error = _bind("rtcGetDeviceError", [_P], ctypes.c_int)
_new_scene = _bind("rtcNewScene", [_P], _P)
_release_scene = _bind("rtcReleaseScene", [_P])
_set_build_quality = _bind("rtcSetSceneBuildQuality", [_P, ctypes.c_int])
_commit_scene = _bind("rtcCommitScene", [_P])
_new_geometry = _bind("rtcNewGeometry", [_P, ctypes.c_int], _P)
_shared_buffer = _bind("rtcSetSharedGeometryBuffer",
                       [_P, ctypes.c_int, ctypes.c_uint, ctypes.c_int, _P, _P, _P, _P])
_commit_geometry = _bind("rtcCommitGeometry", [_P])
_attach_geometry = _bind("rtcAttachGeometry", [_P, _P], ctypes.c_uint)
_release_geometry = _bind("rtcReleaseGeometry", [_P])
# An address, passed to compiled loops as an argument (not a ctypes global) so numba can cache them.
_OCCLUDED8 = ctypes.cast(_LIB.rtcOccluded8, ctypes.c_void_p).value
_INTERSECT8 = ctypes.cast(_LIB.rtcIntersect8, ctypes.c_void_p).value


@intrinsic
def _call_void4(typingctx, function, a, b, c, d):
    """function(a, b, c, d) for a C function `void f(void*, void*, void*, void*)` at the int64
    address `function`, all arguments int64 addresses."""
    def codegen(context, builder, signature, args):
        word = ir.IntType(64)
        pointer = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [word] * 4).as_pointer())
        builder.call(pointer, args[1:])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64, types.int64, types.int64), codegen


def _aligned(nbytes: int, align: int = 64) -> np.ndarray:
    """(nbytes,) uint8 view whose address is a multiple of align (RTCRay8 needs 32)."""
    raw = np.empty(nbytes + align, np.uint8)
    start = -raw.ctypes.data % align
    return raw[start:start + nbytes]


# A packet, as the compiled loops take it: (occluded8, scene, ray_f, ray_u, ray_addr, valid,
# valid_addr, intersect8): the addresses of rtcOccluded8 and the RTCScene; float32 / uint32
# views of one RTCRayHit8 at ray_addr (its RTCRay8 first); the int32 (8,) lane mask at
# valid_addr; the address of rtcIntersect8. One per thread.

@numba.njit(nogil=True, cache=True, inline="always")
def packet_set(packet, lane, ox, oy, oz, dx, dy, dz, tfar):
    """Put ray (origin o, direction d, tnear 0, tfar) in the packet's lane (0..7)."""
    ray_f, ray_u = packet[2], packet[3]
    ray_f[lane] = ox
    ray_f[WIDTH + lane] = oy
    ray_f[2 * WIDTH + lane] = oz
    ray_f[3 * WIDTH + lane] = 0.0
    ray_f[4 * WIDTH + lane] = dx
    ray_f[5 * WIDTH + lane] = dy
    ray_f[6 * WIDTH + lane] = dz
    ray_f[7 * WIDTH + lane] = 0.0
    ray_f[8 * WIDTH + lane] = tfar
    ray_u[9 * WIDTH + lane] = _ALL_MASK
    ray_u[10 * WIDTH + lane] = 0
    ray_u[11 * WIDTH + lane] = 0


@numba.njit(nogil=True, cache=True)
def packet_trace(packet, count):
    """Trace the packet's first `count` lanes (1..8) for occlusion."""
    valid = packet[5]
    for lane in range(WIDTH):
        valid[lane] = -1 if lane < count else 0
    _call_void4(packet[0], packet[6], packet[1], packet[4], 0)


@numba.njit(nogil=True, cache=True, inline="always")
def packet_occluded(packet, lane):
    """Was the lane's ray occluded (after packet_trace)? Embree sets tfar = -inf on a hit."""
    return packet[2][8 * WIDTH + lane] < 0.0


@numba.njit(nogil=True, cache=True)
def packet_intersect(packet, count):
    """Find the closest hits of the packet's first `count` lanes (1..8)."""
    valid, ray_u = packet[5], packet[3]
    for lane in range(WIDTH):
        valid[lane] = -1 if lane < count else 0
        ray_u[_GEOM * WIDTH + lane] = _INVALID_ID
        ray_u[_INST * WIDTH + lane] = _INVALID_ID
    _call_void4(packet[7], packet[6], packet[1], packet[4], 0)


@numba.njit(nogil=True, cache=True, inline="always")
def packet_hit(packet, lane):
    """(face, t, u, v) of the lane's closest hit (after packet_intersect): the triangle's index
    (-1 on a miss, then t = inf, u = v = 0), the distance and the barycentrics."""
    ray_f, ray_u = packet[2], packet[3]
    if ray_u[_GEOM * WIDTH + lane] == _INVALID_ID:
        return -1, np.inf, 0.0, 0.0
    return (np.int64(ray_u[_PRIM * WIDTH + lane]), ray_f[8 * WIDTH + lane],
            ray_f[_U * WIDTH + lane], ray_f[_V * WIDTH + lane])


@numba.njit(nogil=True, cache=True, inline="always")
def _load_packet(packet, origin, direction, tfar, start, count):
    """Rays start..start+count-1 of origin (n, 3), direction (n, 3) or (1, 3) (shared) and
    tfar (n,) into the packet's first `count` lanes."""
    shared = len(direction) == 1
    for lane in range(count):
        i = start + lane
        d = 0 if shared else i
        packet_set(packet, lane, origin[i, 0], origin[i, 1], origin[i, 2], direction[d, 0],
                   direction[d, 1], direction[d, 2], tfar[i])


@numba.njit(nogil=True, cache=True)
def _occluded_rays(packet, origin, direction, tfar, out):
    """out (n,) bool: is each ray occluded; origin (n, 3), direction (n, 3) or (1, 3) (shared),
    tfar (n,): float32. 8 rays per packet, in order."""
    n = len(origin)
    for start in range(0, n, WIDTH):
        count = min(WIDTH, n - start)
        _load_packet(packet, origin, direction, tfar, start, count)
        packet_trace(packet, count)
        for lane in range(count):
            out[start + lane] = packet_occluded(packet, lane)


@numba.njit(nogil=True, cache=True)
def _intersect_rays(packet, origin, direction, tfar, t, face, u, v):
    """Closest hits of n rays (arguments as in `_occluded_rays`) into t, u, v (n,) float32 and
    face (n,) int32 (-1, inf, 0, 0 on a miss). 8 rays per packet, in order."""
    n = len(origin)
    for start in range(0, n, WIDTH):
        count = min(WIDTH, n - start)
        _load_packet(packet, origin, direction, tfar, start, count)
        packet_intersect(packet, count)
        for lane in range(count):
            face[start + lane], t[start + lane], u[start + lane], v[start + lane] = \
                packet_hit(packet, lane)


class EmbreeScene:
    """A committed Embree 4 scene of one triangle mesh, for thread-safe occlusion and
    closest-hit queries.

    vertices: (V, 3) float, faces: (F, 3) int (F = 0: every ray is unoccluded). quality: the BVH
    build quality, "low", "medium" (Embree's default, embreex's) or "high". The scene keeps the
    float32 / uint32 copies that Embree shares.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, *, quality: str = "medium"):
        self._vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        self._faces = np.ascontiguousarray(faces, dtype=np.uint32)
        device = _new_device(None)
        if not device:
            raise RuntimeError("Embree: rtcNewDevice failed")
        scene = _new_scene(device)
        self._release = weakref.finalize(self, _release_all, device, scene)
        _set_build_quality(scene, BUILD_QUALITY[quality])
        if len(self._faces):
            geometry = _new_geometry(device, _GEOMETRY_TRIANGLE)
            _shared_buffer(geometry, _BUFFER_VERTEX, 0, _FORMAT_FLOAT3, self._vertices.ctypes.data,
                           0, 12, len(self._vertices))
            _shared_buffer(geometry, _BUFFER_INDEX, 0, _FORMAT_UINT3, self._faces.ctypes.data, 0,
                           12, len(self._faces))
            _commit_geometry(geometry)
            _attach_geometry(scene, geometry)
            _release_geometry(geometry)
        _commit_scene(scene)
        error = _device_error(device)
        if error:
            raise RuntimeError(f"Embree: building the scene failed (RTCError {error})")
        self._scene = scene
        # Load the compiled loop now, so the first query's clock holds only tracing.
        for query in (self.occluded, self.intersect):
            query(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), np.ones(1, np.float32))

    def packet(self) -> tuple:
        """A new ray packet of this scene for the compiled loops (see `packet_set`); one per
        thread, valid while the scene lives."""
        ray = _aligned((_RAY_FLOATS + _HIT_WORDS) * WIDTH * 4)
        valid = _aligned(WIDTH * 4)
        return (_OCCLUDED8, self._scene, ray.view(np.float32), ray.view(np.uint32),
                ray.ctypes.data, valid.view(np.int32), valid.ctypes.data, _INTERSECT8)

    def occluded(self, origin: np.ndarray, direction: np.ndarray, tfar: np.ndarray) -> np.ndarray:
        """(n,) bool: does a triangle lie on each ray within (0, tfar)?

        origin (n, 3), direction (n, 3) or (1, 3) (one shared direction), tfar (n,): float32,
        C-contiguous. Traced on the calling thread in packets of 8, without the GIL."""
        out = np.zeros(len(origin), dtype=bool)
        _occluded_rays(self.packet(), origin, direction, tfar, out)
        return out

    def intersect(self, origin: np.ndarray, direction: np.ndarray,
                  tfar: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Closest hits within (0, tfar): (t, face, u, v), t, u, v (n,) float32, face (n,)
        int32 (a miss: t = inf, face = -1, u = v = 0); u, v are Embree's barycentrics
        (p = (1-u-v) v0 + u v1 + v v2). Arguments and threading as in `occluded`."""
        n = len(origin)
        t, u, v = (np.empty(n, np.float32) for _ in range(3))
        face = np.empty(n, np.int32)
        _intersect_rays(self.packet(), origin, direction, tfar, t, face, u, v)
        return t, face, u, v


def _release_all(device: int, scene: int) -> None:
    _release_scene(scene)
    _release_device(device)
