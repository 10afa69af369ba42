"""Compiled loops of the sampled (rect, sky) and indirect passes (numba, nogil: they run on the
tracer's threads, one chunk of texels and one round per call).

Both keep a wavefront form per chunk: build every ray of a stage into flat per-chunk arrays,
trace them in order in Embree packets of 8 (jaxlm.baker.embree), then shade; rays of one texel sit
side by side, so a packet shares its origin (sky, rect) or its neighbourhood (paths). Every
texel's sums run over its own samples in sample order, in float64, so the bytes do not depend
on the chunking or the thread count. The estimators are those of jaxlm.baker.direct and
jaxlm.baker.indirect's docstrings; the random numbers come from jaxlm.baker.sampling's streams.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from jaxlm.baker import embree
from jaxlm.baker.kernels import FAR, ray_offset, shadow_ray
from jaxlm.baker.sampling import (basis_lobes, cosine_around, lattice, lattice_point,
                                  lobe_integral, rect_reaches, rect_sample, texel_shift, uniform)

# Per-texel sums of the sampled pass: per rect, 7 (g_b0..2, g_n, Σ w_n ω xyz); then the sky's
# 11 (Σ w_b0..2 and Σ w_n over all samples, the same over visible samples, Σ w_n ω xyz over
# the occluded ones).
RECT_SUMS = 7
SKY_SUMS = 11


@numba.njit(nogil=True, cache=True)
def trace_occluded(packet, origin, direction, tmax, count, blocked):
    """blocked[:count] = is each ray occluded; origin (R, 3) float32, direction (R, 3), tmax
    (R,) float64: rays in order, 8 to a packet."""
    for start in range(0, count, embree.WIDTH):
        lanes = min(embree.WIDTH, count - start)
        for lane in range(lanes):
            r = start + lane
            embree.packet_set(packet, lane, origin[r, 0], origin[r, 1], origin[r, 2],
                              direction[r, 0], direction[r, 1], direction[r, 2], tmax[r])
        embree.packet_trace(packet, lanes)
        for lane in range(lanes):
            blocked[start + lane] = embree.packet_occluded(packet, lane)


@numba.njit(nogil=True, cache=True)
def trace_closest(packet, origin, direction, rays, count, face, t):
    """Closest hits (unbounded) of the rays rays[:count] (indices into origin (P, 3) float32 and
    direction (P, 3)): face[p] (-1 on a miss) and t[p] float64 per ray index p."""
    for start in range(0, count, embree.WIDTH):
        lanes = min(embree.WIDTH, count - start)
        for lane in range(lanes):
            p = rays[start + lane]
            embree.packet_set(packet, lane, origin[p, 0], origin[p, 1], origin[p, 2],
                              direction[p, 0], direction[p, 1], direction[p, 2], FAR)
        embree.packet_intersect(packet, lanes)
        for lane in range(lanes):
            p = rays[start + lane]
            f, distance, _, _ = embree.packet_hit(packet, lane)
            face[p], t[p] = f, distance


@numba.njit(nogil=True, cache=True, inline="always")
def _set_origin(origin, r, x, y, z, nx, ny, nz, e):
    """origin[r] = the point pushed by e along n, in float32 (what Embree is given)."""
    origin[r, 0], origin[r, 1], origin[r, 2] = x + e * nx, y + e * ny, z + e * nz


@numba.njit(nogil=True, cache=True, inline="always")
def _unit_or_zero(x, y, z):
    """(x, y, z) scaled to unit length; zero where the length is 0 or not finite
    (jaxlm.contracts.arrays.unit_or_zero)."""
    length = math.sqrt(x * x + y * y + z * z)
    if not (length > 0.0 and length < math.inf):
        return 0.0, 0.0, 0.0
    return x / length, y / length, z / length


@numba.njit(nogil=True, cache=True, inline="always")
def _add_light(values, score, colors, starts, g0, g1, g2, g_n, dx, dy, dz):
    """Add one sampled emitter's light to a texel's values (30,) float64: per config c
    (colors (C, 3)), b_k += g_k · colour; it becomes the dominant light (dom = g_n · colour,
    dir = d) when g_n · mean(colour) beats score[c] strictly (0 never wins, ties keep the first)."""
    for ci in range(colors.shape[0]):
        if not (colors[ci, 0] > 0.0 or colors[ci, 1] > 0.0 or colors[ci, 2] > 0.0):
            continue
        c0 = starts[ci]
        for rgb in range(3):
            values[c0 + 6 + rgb] += g0 * colors[ci, rgb]
            values[c0 + 9 + rgb] += g1 * colors[ci, rgb]
            values[c0 + 12 + rgb] += g2 * colors[ci, rgb]
        sc = g_n * ((colors[ci, 0] + colors[ci, 1] + colors[ci, 2]) / 3.0)
        if sc > score[ci]:
            score[ci] = sc
            values[c0], values[c0 + 1], values[c0 + 2] = dx, dy, dz
            for rgb in range(3):
                values[c0 + 3 + rgb] = g_n * colors[ci, rgb]


@numba.njit(nogil=True, cache=True, error_model="numpy")
def sampled_texels(packet, position, normal, basis, texel, eps_base, eps_per_position, points,
                   rects, rect_keys, rect_colors, sky_key, sky_colors, starts, out):
    """The direct light of the rect lights and the sky on m texels, one round.

    position, normal (m, 3), basis (m, 3, 3) float64; texel (m,) int64 global indices (for the
    random numbers); eps terms as in jaxlm.baker.kernels.ray_offset; points (S, 2) the sample
    lattice (jaxlm.baker.sampling.lattice); rects (Q, RECT_FLOATS), rect_keys (Q,) uint64 stream
    keys, rect_colors (Q, C, 3); sky_key, sky_colors (C, 3) (all zero: no sky); starts (C,)
    int64 first channel per config. out (m, 30) float64: every channel written.
    Returns (culled (texel, rect) pairs, rect rays, sky rays).
    """
    m, n_samples, n_rects = position.shape[0], points.shape[0], rects.shape[0]
    has_sky = sky_colors.max() > 0.0
    sky_slot = n_rects * RECT_SUMS
    sums = np.zeros((m, sky_slot + SKY_SUMS))
    reached = np.zeros((m, max(n_rects, 1)), np.bool_)
    capacity = m * n_samples * (n_rects + 1)
    origin = np.empty((capacity, 3), np.float32)
    direction = np.empty((capacity, 3))
    tmax = np.empty(capacity)
    ray_texel = np.empty(capacity, np.int64)
    ray_slot = np.empty(capacity, np.int64)      # the sums the ray's weights go to
    weight = np.empty((capacity, RECT_SUMS))
    count, culled = sampled_rays(position, normal, basis, texel, eps_base, eps_per_position,
                                 points, rects, rect_keys, sky_key, has_sky, origin, direction,
                                 tmax, ray_texel, ray_slot, weight, sums, reached)
    blocked = np.empty(count, np.bool_)
    trace_occluded(packet, origin, direction, tmax, count, blocked)
    rect_rays = 0
    for r in range(count):
        i, slot = ray_texel[r], ray_slot[r]
        if slot != sky_slot:
            rect_rays += 1
            if not blocked[r]:
                for k in range(RECT_SUMS):
                    sums[i, slot + k] += weight[r, k]
        elif blocked[r]:                          # the sky's occluded share of Σ w_n ω
            for k in range(3):
                sums[i, slot + 8 + k] += weight[r, 4 + k]
        else:
            for k in range(4):
                sums[i, slot + 4 + k] += weight[r, k]
    _shade_sampled(normal, basis, rects, rect_colors, sky_colors, has_sky, starts, reached,
                   sums, n_samples, out)
    return culled, rect_rays, count - rect_rays


@numba.njit(nogil=True, cache=True, error_model="numpy")
def sampled_rays(position, normal, basis, texel, eps_base, eps_per_position, points, rects,
                 rect_keys, sky_key, has_sky, origin, direction, tmax, ray_texel, ray_slot,
                 weight, sums, reached):
    """Build the sampled pass's rays of m texels (arguments as in `sampled_texels`), texel by
    texel, each texel's rect samples (rect by rect) then its sky samples; returns (rays,
    culled (texel, rect) pairs).

    Per ray r: origin (float32), direction, tmax, ray_texel, ray_slot (the first of its sums:
    q · 7 for rect q, Q · 7 for the sky) and weight (7,) (what it adds when it reaches the
    light: rect g_b0..2, w_n, w_n ω; sky w_b0..2, w_n, and w_n ω for when it is occluded). The
    sky's totals over all samples go straight into sums; reached (m, Q): the rect can light
    the texel's hemisphere.
    """
    sky_slot = rects.shape[0] * RECT_SUMS
    culled, count = 0, 0
    for i in range(position.shape[0]):
        x, y, z = position[i, 0], position[i, 1], position[i, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        e = ray_offset(x, y, z, eps_base, eps_per_position)
        for q in range(rects.shape[0]):
            if not rect_reaches(rects[q], x, y, z, nx, ny, nz):
                culled += 1
                continue
            reached[i, q] = True
            shift0, shift1 = texel_shift(rect_keys[q], texel[i])
            for s in range(points.shape[0]):
                u0, u1 = lattice_point(points, s, shift0, shift1)
                ok, ox, oy, oz, t, geometry, cos_n = rect_sample(rects[q], x, y, z, nx, ny, nz,
                                                                 u0, u1, e)
                if not ok:
                    continue
                _set_origin(origin, count, x, y, z, nx, ny, nz, e)
                direction[count, 0], direction[count, 1], direction[count, 2] = ox, oy, oz
                tmax[count], ray_texel[count], ray_slot[count] = t, i, q * RECT_SUMS
                w_n = geometry * cos_n
                for k in range(3):
                    cos_b = ox * basis[i, k, 0] + oy * basis[i, k, 1] + oz * basis[i, k, 2]
                    weight[count, k] = geometry * max(0.0, cos_b)
                weight[count, 3] = w_n
                weight[count, 4], weight[count, 5], weight[count, 6] = w_n * ox, w_n * oy, w_n * oz
                count += 1
        if not has_sky:
            continue
        shift0, shift1 = texel_shift(sky_key, texel[i])
        for s in range(points.shape[0]):
            u0, u1 = lattice_point(points, s, shift0, shift1)
            ox, oy, oz, c0, c1, c2, pdf = basis_lobes(basis, i, u0, u1)
            cos_n = ox * nx + oy * ny + oz * nz
            if not cos_n > 0.0:
                continue
            w0, w1, w2, w_n = max(c0, 0.0) / pdf, max(c1, 0.0) / pdf, max(c2, 0.0) / pdf, cos_n / pdf
            sums[i, sky_slot] += w0
            sums[i, sky_slot + 1] += w1
            sums[i, sky_slot + 2] += w2
            sums[i, sky_slot + 3] += w_n
            _set_origin(origin, count, x, y, z, nx, ny, nz, e)
            direction[count, 0], direction[count, 1], direction[count, 2] = ox, oy, oz
            tmax[count], ray_texel[count], ray_slot[count] = FAR, i, sky_slot
            weight[count, 0], weight[count, 1], weight[count, 2], weight[count, 3] = w0, w1, w2, w_n
            weight[count, 4], weight[count, 5], weight[count, 6] = w_n * ox, w_n * oy, w_n * oz
            count += 1
    return count, culled


@numba.njit(nogil=True, cache=True, error_model="numpy")
def _shade_sampled(normal, basis, rects, rect_colors, sky_colors, has_sky, starts, reached,
                   sums, n_samples, out):
    """out (m, 30) from the sampled pass's per-texel sums: the rects in order, then the sky.
    Rect: g_b, g_n the sample means, dir the irradiance-weighted mean direction. Sky:
    self-normalised, g_b = exact · Σ_vis w_b / Σ w_b, g_n = π · Σ_vis w_n / Σ w_n; dir from
    π n minus the occluded directions' share (a control variate: open texels get exactly n)."""
    values = np.empty(out.shape[1])
    score = np.empty(starts.shape[0])
    g = np.empty(3)
    sky_slot = rects.shape[0] * RECT_SUMS
    for i in range(out.shape[0]):
        values[:] = 0.0
        score[:] = 0.0
        for q in range(rects.shape[0]):
            if not reached[i, q]:
                continue
            a = q * RECT_SUMS
            dx, dy, dz = _unit_or_zero(sums[i, a + 4], sums[i, a + 5], sums[i, a + 6])
            _add_light(values, score, rect_colors[q], starts, sums[i, a] / n_samples,
                       sums[i, a + 1] / n_samples, sums[i, a + 2] / n_samples,
                       sums[i, a + 3] / n_samples, dx, dy, dz)
        if has_sky:
            nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
            g[:] = 0.0
            for k in range(3):
                total = sums[i, sky_slot + k]
                if total > 0.0:
                    g[k] = lobe_integral(basis, i, k, nx, ny, nz) * (sums[i, sky_slot + 4 + k] / total)
            total = sums[i, sky_slot + 3]
            g_n = math.pi * (sums[i, sky_slot + 7] / total) if total > 0.0 else 0.0
            dx, dy, dz = 0.0, 0.0, 0.0
            if g_n > 0.0:
                dx, dy, dz = _unit_or_zero(math.pi * nx - sums[i, sky_slot + 8] / n_samples,
                                           math.pi * ny - sums[i, sky_slot + 9] / n_samples,
                                           math.pi * nz - sums[i, sky_slot + 10] / n_samples)
            _add_light(values, score, sky_colors, starts, g[0], g[1], g[2], g_n, dx, dy, dz)
        for k in range(values.shape[0]):
            out[i, k] = values[k]


@numba.njit(nogil=True, cache=True, error_model="numpy")
def _first_vertex_randoms(points, texel, n_samples, first_keys, order_keys, out):
    """out (S, 2·pairs): the first path vertex's 2D choices of the texel's S paths, pair j the
    stratified set of stream first_keys[j], each in its own random sample order (stream
    order_keys[j]; padding, as pbrt does), so that no pair correlates with another through the
    lattice index."""
    order_value = np.empty(n_samples)
    for j in range(first_keys.shape[0]):
        for s in range(n_samples):
            order_value[s] = uniform(order_keys[j], texel * n_samples + s, 0)
        order = np.argsort(order_value, kind="mergesort")
        shift0, shift1 = texel_shift(first_keys[j], texel)
        for s in range(n_samples):
            out[s, 2 * j], out[s, 2 * j + 1] = lattice_point(points, order[s], shift0, shift1)


@numba.njit(nogil=True, cache=True, error_model="numpy")
def indirect_texels(packet, position, normal, basis, texel, eps_base, eps_per_position, points,
                    path_key, first_keys, order_keys, deep_keys, bounces, albedo, face_normal,
                    kinds, vecs, delta_colors, rects, rect_colors, sky_colors, out):
    """The indirect light of m texels, one round: `bounces`-deep paths with next-event estimation
    toward one delta or rect emitter per vertex and config (`_next_event`; jaxlm.baker.indirect's
    docstring).

    position, normal (m, 3), basis (m, 3, 3), texel, eps terms, points as in `sampled_texels`;
    path_key: the first directions' stream; first_keys, order_keys (pairs,): the first vertex's
    streams (pairs = 1 + rects, plus one whose first value chooses the next event's emitter
    where there are two or more); deep_keys (bounces + 1,): vertex j's stream (j >= 2);
    albedo (F, 3), face_normal (F, 3) float64; kinds, vecs, delta_colors (L, C, 3): the delta
    emitters (jaxlm.baker.kernels.toward_light); rects, rect_colors as in `sampled_texels`;
    sky_colors (C, 3). out (C, m, 3, 3) float64: b_k [config, texel, k, rgb].
    Returns (path rays, of which closest-hit queries, next-event rays).
    """
    m, n_samples = position.shape[0], points.shape[0]
    n_configs, n_delta, n_rects = out.shape[0], kinds.shape[0], rects.shape[0]
    has_sky = sky_colors.max() > 0.0
    n_paths = m * n_samples
    dims = 2 * first_keys.shape[0]
    w_b = np.zeros((n_paths, 3))
    radiance = np.zeros((n_paths, n_configs, 3))
    first_u = np.empty((n_paths, dims))
    origin = np.empty((n_paths, 3), np.float32)
    direction = np.empty((n_paths, 3))
    throughput = np.ones((n_paths, 3))
    vertex = np.empty((n_paths, 6))                 # x xyz, n xyz of the path's current vertex
    face = np.empty(n_paths, np.int64)
    t = np.empty(n_paths)
    alive = np.empty(n_paths, np.int64)
    count = 0
    for i in range(m):                              # the rays leaving the texels
        _first_vertex_randoms(points, texel[i], n_samples, first_keys, order_keys,
                              first_u[i * n_samples:(i + 1) * n_samples])
        x, y, z = position[i, 0], position[i, 1], position[i, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        e = ray_offset(x, y, z, eps_base, eps_per_position)
        shift0, shift1 = texel_shift(path_key, texel[i])
        for s in range(n_samples):
            u0, u1 = lattice_point(points, s, shift0, shift1)
            ox, oy, oz, c0, c1, c2, pdf = basis_lobes(basis, i, u0, u1)
            if not ox * nx + oy * ny + oz * nz > 0.0:
                continue
            p = i * n_samples + s
            w_b[p, 0], w_b[p, 1], w_b[p, 2] = max(c0, 0.0) / pdf, max(c1, 0.0) / pdf, max(c2, 0.0) / pdf
            _set_origin(origin, p, x, y, z, nx, ny, nz, e)
            direction[p, 0], direction[p, 1], direction[p, 2] = ox, oy, oz
            alive[count] = p
            count += 1
    path_rays, closest_rays, nee_rays = 0, 0, 0
    nee = np.zeros((n_paths, n_configs, 3))
    light_power = _light_power(delta_colors, rect_colors)
    candidate = np.empty((n_delta + n_rects, 5))    # a vertex's next event toward each emitter
    chosen = np.empty((n_paths, n_configs), np.int64)   # the emitter each config chose, or -1
    chosen_factor = np.empty((n_paths, n_configs))  # irradiance / π per unit colour, over p
    chosen_ray = np.empty((n_paths, n_configs, 4))  # its unit direction and tmax
    totals = np.empty(n_configs)                    # _next_event's scratch
    capacity = n_paths * n_configs
    shadow_origin = np.empty((capacity, 3), np.float32)
    shadow_direction = np.empty((capacity, 3))
    shadow_tmax = np.empty(capacity)
    shadow_path = np.empty(capacity, np.int64)
    shadow_factor = np.empty((capacity, n_configs))  # per config: 0 where it chose another
    shadow_light = np.empty(capacity, np.int64)     # delta emitters first, then the rects
    blocked = np.empty(capacity, np.bool_)
    tmax_far = np.full(n_paths, FAR)
    for depth in range(1, bounces + 1):
        trace_closest(packet, origin, direction, alive, count, face, t)
        path_rays += count
        closest_rays += count
        kept = 0
        for a in range(count):                      # hits become vertices, misses see the sky
            p = alive[a]
            f = face[p]
            if f < 0:
                if depth > 1 and has_sky:
                    for ci in range(n_configs):
                        for rgb in range(3):
                            radiance[p, ci, rgb] += throughput[p, rgb] * sky_colors[ci, rgb]
                continue
            for k in range(3):
                vertex[p, k] = np.float64(origin[p, k]) + t[p] * direction[p, k]
            flip = (face_normal[f, 0] * direction[p, 0] + face_normal[f, 1] * direction[p, 1]
                    + face_normal[f, 2] * direction[p, 2]) > 0.0
            for k in range(3):
                vertex[p, 3 + k] = -face_normal[f, k] if flip else face_normal[f, k]
                throughput[p, k] *= albedo[f, k]
            if max(throughput[p, 0], throughput[p, 1], throughput[p, 2]) > 0.0:
                alive[kept] = p
                kept += 1
        count = kept
        for a in range(count):                      # one next event per vertex and config
            p = alive[a]
            _next_event(p, depth, vertex, first_u, deep_keys, texel, n_samples, eps_base,
                        eps_per_position, kinds, vecs, rects, light_power, candidate, totals,
                        chosen[p], chosen_factor[p])
            for ci in range(n_configs):
                if chosen[p, ci] >= 0:
                    for k in range(4):
                        chosen_ray[p, ci, k] = candidate[chosen[p, ci], k]
        n_shadow = 0
        for j in range(n_delta + n_rects):          # their rays emitter by emitter, one for
            for a in range(count):                  # the configs that chose the same
                p = alive[a]
                first = -1
                for ci in range(n_configs - 1, -1, -1):
                    if chosen[p, ci] == j:
                        first = ci
                if first < 0:
                    continue
                for ci in range(n_configs):
                    chosen_j = chosen[p, ci] == j
                    shadow_factor[n_shadow, ci] = chosen_factor[p, ci] if chosen_j else 0.0
                x, y, z, nx, ny, nz = (vertex[p, 0], vertex[p, 1], vertex[p, 2], vertex[p, 3],
                                       vertex[p, 4], vertex[p, 5])
                _set_origin(shadow_origin, n_shadow, x, y, z, nx, ny, nz,
                            ray_offset(x, y, z, eps_base, eps_per_position))
                shadow_direction[n_shadow, 0] = chosen_ray[p, first, 0]
                shadow_direction[n_shadow, 1] = chosen_ray[p, first, 1]
                shadow_direction[n_shadow, 2] = chosen_ray[p, first, 2]
                shadow_tmax[n_shadow], shadow_path[n_shadow] = chosen_ray[p, first, 3], p
                shadow_light[n_shadow] = j
                n_shadow += 1
        trace_occluded(packet, shadow_origin, shadow_direction, shadow_tmax, n_shadow, blocked)
        nee_rays += n_shadow
        for a in range(count):
            nee[alive[a]] = 0.0
        for r in range(n_shadow):
            if blocked[r]:
                continue
            p, j = shadow_path[r], shadow_light[r]
            colors = delta_colors[j] if j < n_delta else rect_colors[j - n_delta]
            for ci in range(n_configs):
                for rgb in range(3):
                    nee[p, ci, rgb] += shadow_factor[r, ci] * colors[ci, rgb]
        for a in range(count):                      # continue the paths, cosine about n
            p = alive[a]
            for ci in range(n_configs):
                for rgb in range(3):
                    radiance[p, ci, rgb] += throughput[p, rgb] * nee[p, ci, rgb]
            x, y, z, nx, ny, nz = (vertex[p, 0], vertex[p, 1], vertex[p, 2], vertex[p, 3],
                                   vertex[p, 4], vertex[p, 5])
            u0, u1 = _vertex_uniforms(first_u, deep_keys, depth, texel, n_samples, p, 0)
            direction[p, 0], direction[p, 1], direction[p, 2] = cosine_around(nx, ny, nz, u0, u1)
            _set_origin(origin, p, x, y, z, nx, ny, nz,
                        ray_offset(x, y, z, eps_base, eps_per_position))
        if depth == bounces and has_sky:            # the last continuation only looks for sky
            for a in range(count):
                p = alive[a]
                shadow_origin[a, 0], shadow_origin[a, 1], shadow_origin[a, 2] = \
                    origin[p, 0], origin[p, 1], origin[p, 2]
                shadow_direction[a, 0] = direction[p, 0]
                shadow_direction[a, 1] = direction[p, 1]
                shadow_direction[a, 2] = direction[p, 2]
            trace_occluded(packet, shadow_origin, shadow_direction, tmax_far, count, blocked)
            path_rays += count
            for a in range(count):
                if blocked[a]:
                    continue
                p = alive[a]
                for ci in range(n_configs):
                    for rgb in range(3):
                        radiance[p, ci, rgb] += throughput[p, rgb] * sky_colors[ci, rgb]
    _shade_indirect(normal, basis, w_b, radiance, n_samples, out)
    return path_rays, closest_rays, nee_rays


@numba.njit(nogil=True, cache=True, inline="always")
def _vertex_uniforms(first_u, deep_keys, depth, texel, n_samples, p, dim):
    """(u0, u1), dimensions dim, dim + 1 of path p's vertex `depth`: the stratified first-vertex
    set at depth 1, plain hashed uniforms (stream deep_keys[depth], path id texel·S + sample)
    deeper."""
    if depth == 1:
        return first_u[p, dim], first_u[p, dim + 1]
    path_id = texel[p // n_samples] * n_samples + p % n_samples
    return uniform(deep_keys[depth], path_id, dim), uniform(deep_keys[depth], path_id, dim + 1)


@numba.njit(nogil=True, cache=True, error_model="numpy")
def _light_power(delta_colors, rect_colors):
    """(L + Q, C) the emitters' colours (delta (L, C, 3), then rect (Q, C, 3)) as one number
    per config, their mean over RGB: what the next event's choice weighs."""
    n_delta, n_configs = delta_colors.shape[0], delta_colors.shape[1]
    power = np.empty((n_delta + rect_colors.shape[0], n_configs))
    for j in range(power.shape[0]):
        colors = delta_colors[j] if j < n_delta else rect_colors[j - n_delta]
        for ci in range(n_configs):
            power[j, ci] = (colors[ci, 0] + colors[ci, 1] + colors[ci, 2]) / 3.0
    return power


@numba.njit(nogil=True, cache=True, error_model="numpy")
def _next_event(p, depth, vertex, first_u, deep_keys, texel, n_samples, eps_base,
                eps_per_position, kinds, vecs, rects, light_power, candidate, totals, chosen,
                factors):
    """Choose path p's next events at its vertex `depth` (vertex (P, 6): x, n): per config c
    one emitter j (delta first, then rect) with probability p_c(j) proportional to w_cj, its
    unshadowed irradiance per unit colour f_j times light_power[j, c] (a rect's f_j at its
    sampled point, which makes p_c depend on the other rects' points: still unbiased,
    E[f_J / p_c(J)] = Σ_j E[f_j]). Every config inverts its own distribution with the same
    uniform, so configs whose emitters weigh alike choose the same one (one ray).

    Writes chosen (C,) int64: j, or -1 where no emitter lights the vertex in that config;
    factors (C,): f_j / p_c(j); candidate[j, :4]: the shadow ray's unit direction and tmax.
    The uniform is drawn only where a config has two or more emitters to choose from: with
    one, the ray and f_j are those of next events toward every emitter. candidate (L + Q, 5),
    totals (C,): scratch.
    """
    x, y, z, nx, ny, nz = (vertex[p, 0], vertex[p, 1], vertex[p, 2], vertex[p, 3],
                           vertex[p, 4], vertex[p, 5])
    e = ray_offset(x, y, z, eps_base, eps_per_position)
    n_delta, n_lights, n_configs = kinds.shape[0], kinds.shape[0] + rects.shape[0], totals.shape[0]
    totals[:] = 0.0
    chosen[:] = -1
    many = False                                    # does some config have a choice to make?
    for j in range(n_lights):
        if j < n_delta:
            ok, _, _, _, lx, ly, lz, tm, scale, cos_n = shadow_ray(
                kinds[j], vecs[j, 0], vecs[j, 1], vecs[j, 2], x, y, z, nx, ny, nz, e)
            factor = scale * cos_n / math.pi
        else:
            q = j - n_delta
            u0, u1 = _vertex_uniforms(first_u, deep_keys, depth, texel, n_samples, p, 2 + 2 * q)
            ok, lx, ly, lz, tm, geometry, cos_n = rect_sample(rects[q], x, y, z, nx, ny, nz,
                                                              u0, u1, e)
            factor = geometry * cos_n / math.pi
        candidate[j, 0], candidate[j, 1], candidate[j, 2], candidate[j, 3] = lx, ly, lz, tm
        candidate[j, 4] = factor if ok else 0.0
        for ci in range(n_configs):
            w = candidate[j, 4] * light_power[j, ci]
            if w > 0.0:
                totals[ci] += w
                many = many or chosen[ci] >= 0
                chosen[ci] = j                      # the last lit emitter, for now
                factors[ci] = candidate[j, 4]
    if not many:
        return
    u, _ = _vertex_uniforms(first_u, deep_keys, depth, texel, n_samples, p, 2 + 2 * rects.shape[0])
    for ci in range(n_configs):
        last, target, running = chosen[ci], u * totals[ci], 0.0
        for j in range(last + 1):                   # where u · total rounds up, the last one
            w = candidate[j, 4] * light_power[j, ci]
            if w > 0.0:
                running += w
                if target < running or j == last:
                    chosen[ci], factors[ci] = j, candidate[j, 4] * (totals[ci] / w)
                    break


@numba.njit(nogil=True, cache=True, error_model="numpy")
def _shade_indirect(normal, basis, w_b, radiance, n_samples, out):
    """out[c, i, k, rgb] = exact_k · Σ_s w_b,k · L_c,rgb / Σ_s w_b,k over texel i's paths (the
    sky's self-normalised estimate, exact_k = π (1 + b_k·n) / 2), 0 where Σ w_b,k = 0."""
    for i in range(out.shape[1]):
        for k in range(3):
            exact = lobe_integral(basis, i, k, normal[i, 0], normal[i, 1], normal[i, 2])
            total = 0.0
            for s in range(n_samples):
                total += w_b[i * n_samples + s, k]
            for ci in range(out.shape[0]):
                for rgb in range(3):
                    weighted = 0.0
                    for s in range(n_samples):
                        p = i * n_samples + s
                        weighted += w_b[p, k] * radiance[p, ci, rgb]
                    out[ci, i, k, rgb] = exact * (weighted / total) if total > 0.0 else 0.0


def warm_up(packet) -> None:
    """Load (or compile, on first use) the sampled and indirect loops now, outside any timed
    pass: one texel under one rect, a sky and a sun, two bounces, with the argument types the
    passes use; packet: a jaxlm.baker.embree packet (Tracer.packet). Its rays are not counted."""
    position, normal = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
    basis = np.ascontiguousarray(np.broadcast_to(normal[:, None, :], (1, 3, 3)))
    texel, points = np.zeros(1, np.int64), lattice(2)   # read-only, as the passes pass it
    rects = np.array([[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0, 4.0]])
    colors, keys = np.ones((1, 2, 3)), np.arange(3, dtype=np.uint64)
    starts = np.array([0, 15], np.int64)
    sampled_texels(packet, position, normal, basis, texel, 1e-3, 1e-6, points, rects, keys[:1],
                   colors, keys[0], colors[0], starts, np.empty((1, 30)))
    indirect_texels(packet, position, normal, basis, texel, 1e-3, 1e-6, points, keys[0],
                    keys, keys, keys, 2, np.ones((1, 3)), normal, np.zeros(1, np.int64),
                    normal, colors, rects, colors, colors[0], np.empty((2, 1, 3, 3)))
