"""Compiled per-ray loops of the delta-light pass (numba, nogil: they run on the tracer's threads).

The delta pass spends a few flops per ray; as numpy it cost more than embree's tracing (about
90 array passes per texel and light). Per chunk of texels, `chunk_delta_rays` builds the
shadow rays toward every delta light in one loop (straight into embreex's float32 layout) and
`shade_delta` turns their visibility into the 30 float32 channels in another, recomputing each
light's direction rather than storing it; both in float64, in a fixed order (same bytes for
any chunking or thread count). `delta_rays` is the one-light form (next-event estimation).
"""

from __future__ import annotations

import math

import numba
import numpy as np

FAR = 1e37
DIRECTIONAL, POINT = 0, 1


@numba.njit(nogil=True, cache=True, inline="always")
def ray_offset(x, y, z, base, per_position):
    """The ray-origin offset at point (x, y, z): base + per_position · max|coordinate|, as
    bake.trace.Tracer.eps computes it from its `eps_terms`."""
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
        e = eps[i]
        lx, ly, lz, s, d = toward_light(kind, vec[0], vec[1], vec[2], position[i, 0],
                                        position[i, 1], position[i, 2])
        if kind == POINT and d <= 2.0 * e:
            continue
        c = lx * normal[i, 0] + ly * normal[i, 1] + lz * normal[i, 2]
        if not c > 0.0:
            continue
        index[r] = i
        for a in range(3):
            origin[r, a] = position[i, a] + e * normal[i, a]
        direction[r, 0], direction[r, 1], direction[r, 2] = lx, ly, lz
        tmax[r] = FAR if kind == DIRECTIONAL else d - 2.0 * e
        scale[r] = s
        cos_n[r] = c
        r += 1
    return r


@numba.njit(nogil=True, cache=True, error_model="numpy")
def chunk_delta_rays(position, normal, eps_base, eps_per_position, kinds, vecs, ray_of, origin,
                     direction, tmax):
    """The shadow rays of m texels toward every delta light; returns their count r.

    position, normal (m, 3) float64; eps_base, eps_per_position: the `ray_offset` terms;
    kinds (L,) int64, vecs (L, 3) float64: the lights (as in `toward_light`). Texel i gets a
    ray toward light j when n·l > 0 and, for a point light, d > 2 eps (closer, l is undefined
    and the pair gets nothing). Outputs: ray_of (L, m) int64, the ray of each (light, texel)
    pair or -1; first r rows of origin (L·m, 3) float32 (position + eps n), direction
    (L·m, 3) float32 (l), tmax (L·m,) float32 (d - 2 eps, or FAR). Rays run light by light.
    """
    r = 0
    for j in range(kinds.shape[0]):
        kind, vx, vy, vz = kinds[j], vecs[j, 0], vecs[j, 1], vecs[j, 2]
        for i in range(position.shape[0]):
            x, y, z = position[i, 0], position[i, 1], position[i, 2]
            e = ray_offset(x, y, z, eps_base, eps_per_position)
            lx, ly, lz, s, d = toward_light(kind, vx, vy, vz, x, y, z)
            ray_of[j, i] = -1
            if kind == POINT and d <= 2.0 * e:
                continue
            if not lx * normal[i, 0] + ly * normal[i, 1] + lz * normal[i, 2] > 0.0:
                continue
            ray_of[j, i] = r
            origin[r, 0] = x + e * normal[i, 0]
            origin[r, 1] = y + e * normal[i, 1]
            origin[r, 2] = z + e * normal[i, 2]
            direction[r, 0], direction[r, 1], direction[r, 2] = lx, ly, lz
            tmax[r] = FAR if kind == DIRECTIONAL else d - 2.0 * e
            r += 1
    return r


@numba.njit(nogil=True, cache=True, error_model="numpy")
def shade_delta(position, normal, basis, kinds, vecs, colors, starts, ray_of, blocked, out):
    """The delta lights' channels of m texels, from their shadow rays.

    position, normal (m, 3), basis (m, 3, 3) float64; kinds, vecs, ray_of as in
    `chunk_delta_rays`; blocked (r,) bool per ray; colors (L, C, 3) per light and config;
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
            r = ray_of[j, i]
            if r < 0 or blocked[r]:
                continue
            lx, ly, lz, s, d = toward_light(kinds[j], vecs[j, 0], vecs[j, 1], vecs[j, 2],
                                            position[i, 0], position[i, 1], position[i, 2])
            g_n = s * (lx * normal[i, 0] + ly * normal[i, 1] + lz * normal[i, 2])
            g0 = s * max(0.0, basis[i, 0, 0] * lx + basis[i, 0, 1] * ly + basis[i, 0, 2] * lz)
            g1 = s * max(0.0, basis[i, 1, 0] * lx + basis[i, 1, 1] * ly + basis[i, 1, 2] * lz)
            g2 = s * max(0.0, basis[i, 2, 0] * lx + basis[i, 2, 1] * ly + basis[i, 2, 2] * lz)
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


def warm_up() -> None:
    """Load (or compile, on first use) the compiled loops now, outside any timed pass."""
    position = np.zeros((1, 3))
    normal = np.array([[0.0, 0.0, 1.0]])
    delta_light_rays(DIRECTIONAL, np.array([0.0, 0.0, 1.0]), position, normal, np.ones(1))
    kinds = np.array([DIRECTIONAL, POINT])
    vecs = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    ray_of = np.empty((2, 1), np.int64)
    origin = np.empty((2, 3), np.float32)
    direction = np.empty((2, 3), np.float32)
    tmax = np.empty(2, np.float32)
    r = chunk_delta_rays(position, normal, 1e-3, 1e-6, kinds, vecs, ray_of, origin, direction,
                         tmax)
    basis = np.zeros((1, 3, 3))
    out = np.zeros((1, 30), np.float32)
    shade_delta(position, normal, basis, kinds, vecs, np.ones((2, 2, 3)),
                np.array([0, 15], np.int64), ray_of, np.zeros(r, bool), out)
