"""Compiled per-ray loops of the delta-light pass (numba, nogil: they run on the tracer's threads).

The delta pass spends a few flops per ray; as numpy it cost more than embree's tracing (about
90 array passes per texel and light). Per chunk of texels, `trace_delta` builds the shadow rays
toward every delta light and traces them in Embree packets of 8 (jaxlm.baker.embree) in one loop, and
`shade_delta` turns their visibility into the 30 float32 channels in another, recomputing each
light's direction rather than storing it; both in float64 (from float64 or float32 samples), in
a fixed order (same bytes for any chunking or thread count). `shadow_ray` is one such ray (the
indirect pass's next events use it too, jaxlm.baker.paths); `delta_rays` the one-light form, as
arrays (benchmarks/bake.py replays them through bare embreex).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from jaxlm.baker import embree

FAR = 1e37
DIRECTIONAL, POINT = 0, 1


@numba.njit(nogil=True, cache=True, inline="always")
def ray_offset(x, y, z, base, per_position):
    """The ray-origin offset at point (x, y, z): base + per_position · max|coordinate|, as
    jaxlm.baker.trace.Tracer.eps computes it from its `eps_terms`."""
    return base + per_position * max(max(abs(x), abs(y)), abs(z))


@numba.njit(nogil=True, cache=True, inline="always", error_model="numpy")
def toward_light(kind, vx, vy, vz, x, y, z):
    """(lx, ly, lz, s, d): unit direction from point (x, y, z) toward a delta light, its
    irradiance at normal incidence per unit colour (1, or 1/d² for a point light) and its
    distance (inf for a directional light; for a point light at the point itself, l = s = 0).
    kind DIRECTIONAL ((vx, vy, vz): unit toward the light) or POINT ((vx, vy, vz): its
    position)."""
    if kind == DIRECTIONAL:
        return vx, vy, vz, 1.0, math.inf
    ux = vx - x
    uy = vy - y
    uz = vz - z
    d = math.sqrt(ux * ux + uy * uy + uz * uz)
    if d == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    return ux / d, uy / d, uz / d, 1.0 / (d * d), d


@numba.njit(nogil=True, cache=True, error_model="numpy")
def delta_rays(position, normal, eps, kind, vec, index, origin, direction, tmax, scale, cos_n):
    """Shadow rays toward one delta light from m points, compacted; returns their count r.

    position, normal (m, 3) float64; eps (m,) offsets; kind, vec as in `toward_light`.
    A point gets a ray when n·l > 0 and, for a point light, d > 2 eps (closer, the direction
    is undefined and the point gets nothing).
    Outputs, first r rows: index (m,) int64 point of each ray, origin (m, 3) float32 (position
    + eps n), direction (m, 3) float64 unit l, tmax (m,) float32 (d - 2 eps or FAR),
    scale (m,) irradiance at normal incidence per unit colour (1 or 1/d²), cos_n (m,) n·l.
    """
    r = 0
    for i in range(position.shape[0]):
        ok, ox, oy, oz, lx, ly, lz, t, s, c = shadow_ray(
            kind, vec[0], vec[1], vec[2], position[i, 0], position[i, 1], position[i, 2],
            normal[i, 0], normal[i, 1], normal[i, 2], eps[i])
        if not ok:
            continue
        index[r] = i
        origin[r, 0], origin[r, 1], origin[r, 2] = ox, oy, oz
        direction[r, 0], direction[r, 1], direction[r, 2] = lx, ly, lz
        tmax[r] = t
        scale[r] = s
        cos_n[r] = c
        r += 1
    return r


@numba.njit(nogil=True, cache=True, inline="always", error_model="numpy")
def shadow_ray(kind, vx, vy, vz, x, y, z, nx, ny, nz, e):
    """(ok, ox, oy, oz, lx, ly, lz, tmax, s, cos_n): the shadow ray from point (x, y, z) with
    normal n and origin offset e toward a delta light (kind, v as in `toward_light`). ok is
    False when cos_n = n·l <= 0 or, for a point light, d <= 2 e (closer, l is undefined and the
    point gets nothing). The origin is the point + e n; tmax is d - 2 e, or FAR; s as in
    `toward_light`."""
    lx, ly, lz, s, d = toward_light(kind, vx, vy, vz, x, y, z)
    cos_n = lx * nx + ly * ny + lz * nz
    ok = not (kind == POINT and d <= 2.0 * e) and cos_n > 0.0
    tmax = FAR if kind == DIRECTIONAL else d - 2.0 * e
    return ok, x + e * nx, y + e * ny, z + e * nz, lx, ly, lz, tmax, s, cos_n


TILE = 8   # atlas texels per side of the tiles that order the shadow rays


@numba.njit(nogil=True, cache=True)
def tile_order(texel_xy):
    """(m,) int64: the texels (m, 2) int (x, y) by TILE x TILE atlas tile, row by row within a
    tile (a stable counting sort; texels sorted by row stay so within their tile)."""
    m = texel_xy.shape[0]
    order = np.empty(m, np.int64)
    if m == 0:
        return order
    y0, y1, x1 = texel_xy[0, 1], texel_xy[0, 1], 0
    for i in range(m):
        y0, y1, x1 = min(y0, texel_xy[i, 1]), max(y1, texel_xy[i, 1]), max(x1, texel_xy[i, 0])
    columns = x1 // TILE + 1
    key = np.empty(m, np.int64)
    starts = np.zeros((y1 // TILE - y0 // TILE + 1) * columns + 1, np.int64)
    for i in range(m):
        key[i] = (texel_xy[i, 1] // TILE - y0 // TILE) * columns + texel_xy[i, 0] // TILE
        starts[key[i] + 1] += 1
    for k in range(1, len(starts)):
        starts[k] += starts[k - 1]
    for i in range(m):
        order[starts[key[i]]] = i
        starts[key[i]] += 1
    return order


@numba.njit(nogil=True, cache=True, error_model="numpy")
def trace_delta(packet, position, normal, texel_xy, eps_base, eps_per_position, kinds, vecs,
                visible):
    """Trace the shadow rays of m texels toward every delta light; returns how many were traced.

    packet: a jaxlm.baker.embree packet of the scene; position, normal (m, 3) float32 or float64;
    texel_xy (m, 2) int atlas pixels; eps_base, eps_per_position: the `ray_offset` terms;
    kinds (L,) int64, vecs (L, 3) float64: the lights (as in `toward_light`). visible (L, m)
    bool out: the pair's ray was traced and reached the light. Rays run light by light in
    `tile_order`, 8 rays to a packet: in a trial on the monastery at 3500², atlas tiles traced
    1.17x faster than atlas rows (nearby rays keep the same BVH nodes in cache).
    """
    order = tile_order(texel_xy)
    lane_texel = np.empty(embree.WIDTH, np.int64)
    traced = 0
    for j in range(kinds.shape[0]):
        kind, vx, vy, vz = kinds[j], vecs[j, 0], vecs[j, 1], vecs[j, 2]
        lanes = 0
        for i in order:
            visible[j, i] = False
            x, y, z = (np.float64(position[i, 0]), np.float64(position[i, 1]),
                       np.float64(position[i, 2]))
            e = ray_offset(x, y, z, eps_base, eps_per_position)
            ok, ox, oy, oz, lx, ly, lz, tmax, _, _ = shadow_ray(
                kind, vx, vy, vz, x, y, z, np.float64(normal[i, 0]), np.float64(normal[i, 1]),
                np.float64(normal[i, 2]), e)
            if not ok:
                continue
            embree.packet_set(packet, lanes, ox, oy, oz, lx, ly, lz, tmax)
            lane_texel[lanes] = i
            lanes += 1
            if lanes == embree.WIDTH:
                _trace_lanes(packet, lanes, lane_texel, visible[j])
                traced += lanes
                lanes = 0
        if lanes:
            _trace_lanes(packet, lanes, lane_texel, visible[j])
            traced += lanes
    return traced


@numba.njit(nogil=True, cache=True, inline="always")
def _trace_lanes(packet, lanes, lane_texel, visible):
    """Trace the packet's first `lanes` rays; visible[lane_texel[lane]] = not occluded."""
    embree.packet_trace(packet, lanes)
    for lane in range(lanes):
        visible[lane_texel[lane]] = not embree.packet_occluded(packet, lane)


@numba.njit(nogil=True, cache=True, inline="always")
def _dot(basis, i, k, lx, ly, lz):
    """b_k · l in float64, b_k = basis[i, k]."""
    return (np.float64(basis[i, k, 0]) * lx + np.float64(basis[i, k, 1]) * ly
            + np.float64(basis[i, k, 2]) * lz)


@numba.njit(nogil=True, cache=True, error_model="numpy")
def shade_delta(position, normal, basis, kinds, vecs, colors, starts, visible, out):
    """The delta lights' channels of m texels, from their shadow rays.

    position, normal (m, 3), basis (m, 3, 3) float32 or float64; kinds, vecs, visible (L, m) as
    in `trace_delta`; colors (L, C, 3) per light and config;
    starts (C,) int64 first channel of each config (dir.x; then dom, b0..b2); out (m, 30)
    float32, every channel written. Per texel, in float64, lights in order: b_k +=
    s·max(0, b_k·l)·colour for each unblocked ray; dom, dir from the light of largest
    s·(n·l)·mean(colour) (strictly: ties keep the first, 0 never wins); 0 where no light
    arrives. A config in which a light is black gets nothing from it (adding 0 changes nothing).
    """
    n_lights, n_configs = colors.shape[0], colors.shape[1]
    lit = np.empty((n_lights, n_configs), np.bool_)
    for j in range(n_lights):
        for ci in range(n_configs):
            lit[j, ci] = colors[j, ci, 0] != 0.0 or colors[j, ci, 1] != 0.0 or colors[j, ci, 2] != 0.0
    values = np.empty(out.shape[1])
    score = np.empty(n_configs)
    for i in range(position.shape[0]):
        values[:] = 0.0
        score[:] = 0.0
        for j in range(n_lights):
            if not visible[j, i]:
                continue
            lx, ly, lz, s, d = toward_light(kinds[j], vecs[j, 0], vecs[j, 1], vecs[j, 2],
                                            np.float64(position[i, 0]),
                                            np.float64(position[i, 1]),
                                            np.float64(position[i, 2]))
            g_n = s * (lx * np.float64(normal[i, 0]) + ly * np.float64(normal[i, 1])
                       + lz * np.float64(normal[i, 2]))
            g0 = s * max(0.0, _dot(basis, i, 0, lx, ly, lz))
            g1 = s * max(0.0, _dot(basis, i, 1, lx, ly, lz))
            g2 = s * max(0.0, _dot(basis, i, 2, lx, ly, lz))
            for ci in range(n_configs):
                if not lit[j, ci]:
                    continue
                c0 = starts[ci]
                for rgb in range(3):
                    color = colors[j, ci, rgb]
                    values[c0 + 6 + rgb] += g0 * color
                    values[c0 + 9 + rgb] += g1 * color
                    values[c0 + 12 + rgb] += g2 * color
                sc = g_n * (colors[j, ci, 0] + colors[j, ci, 1] + colors[j, ci, 2]) / 3.0
                if sc > score[ci]:
                    score[ci] = sc
                    values[c0], values[c0 + 1], values[c0 + 2] = lx, ly, lz
                    for rgb in range(3):
                        values[c0 + 3 + rgb] = g_n * colors[j, ci, rgb]
        for k in range(values.shape[0]):
            out[i, k] = values[k]


def delta_light_rays(kind: int, vec: np.ndarray, position: np.ndarray, normal: np.ndarray,
                     eps: np.ndarray):
    """Python face of `delta_rays`: returns index, origin (float32), direction, tmax (float32),
    scale, cos_n, each cut to the r rays."""
    m = len(position)
    index = np.empty(m, np.int64)
    origin = np.empty((m, 3), np.float32)
    direction = np.empty((m, 3))
    tmax = np.empty(m, np.float32)
    scale = np.empty(m)
    cos_n = np.empty(m)
    r = delta_rays(np.ascontiguousarray(position), np.ascontiguousarray(normal), eps, kind,
                   np.ascontiguousarray(vec, dtype=np.float64), index, origin, direction, tmax,
                   scale, cos_n)
    return index[:r], origin[:r], direction[:r], tmax[:r], scale[:r], cos_n[:r]


def warm_up(packet) -> None:
    """Load (or compile, on first use) the compiled loops now, outside any timed pass; packet:
    a jaxlm.baker.embree packet (Tracer.packet)."""
    position = np.zeros((1, 3))
    normal = np.array([[0.0, 0.0, 1.0]])
    delta_light_rays(DIRECTIONAL, np.array([0.0, 0.0, 1.0]), position, normal, np.ones(1))
    kinds = np.array([DIRECTIONAL, POINT])
    vecs = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    visible = np.empty((2, 1), bool)
    basis = np.zeros((1, 3, 3))             # float64, int32, as jaxlm.baker.types.Samples holds them
    trace_delta(packet, position, normal, np.zeros((1, 2), np.int32), 1e-3, 1e-6, kinds, vecs,
                visible)
    shade_delta(position, normal, basis, kinds, vecs, np.ones((2, 2, 3)),
                np.array([0, 15], np.int64), visible, np.zeros((1, 30), np.float32))
