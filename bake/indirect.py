"""Indirect light on a chunk of texels: path tracing with next-event estimation.

Per texel, `samples` paths leave along the mixture of cosine lobes about b_k (the sky's
sampling, bounded weights max(0, b_k·ω)/pdf, self-normalised to their exact integrals).
At each of the `bounces` path vertices x_j (two-sided diffuse, albedo ρ of the hit face,
scene.albedo), with the path throughput T = Π ρ:
- next-event estimation toward every delta and rect emitter, one shadow ray each:
  T · colour · (irradiance at x_j per unit colour) / π;
- a cosine-weighted continuation ray about the hit normal; if it escapes, the sky adds T · L_sky
  (the sky's light at x_j); if it hits and j < bounces, the hit is the next vertex.
The ray leaving the texel itself contributes nothing when it escapes: that is direct sky.
Path geometry is traced once; each config weighs it with its own light colours.
"""

from __future__ import annotations

import numpy as np

from jaxlm.baker.direct import delta_kind, hemisphere_weights, normalised_mean
from jaxlm.baker.kernels import delta_light_rays
from jaxlm.baker.plan import Plan
from jaxlm.baker.sampling import (RectFrame, cosine_around, lobe_integrals, padded, stratified,
                           uniforms)
from jaxlm.baker.trace import Tracer
from jaxlm.contracts.channels import CONFIGS


def _next_event(tracer: Tracer, plan: Plan, frames: list[RectFrame], x: np.ndarray,
                n: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(C, p, 3) reflected-light factor Σ_e colour_c · E_e(x) / π at p path vertices.

    x, n: (p, 3) positions and unit normals facing the incoming ray; u: (p, 2·rects) randoms.
    """
    out = np.zeros((len(CONFIGS), len(x), 3))
    eps = tracer.eps(x)
    origins = (x + eps[:, None] * n).astype(np.float32)
    for emitter in plan.delta:
        rows, ray_origin, l, tmax, scale, cos_n = delta_light_rays(*delta_kind(emitter), x, n, eps)
        lit = ~tracer.occluded(ray_origin, l.astype(np.float32), tmax, "indirect.nee")
        irradiance = scale[lit] * cos_n[lit] / np.pi
        out[:, rows[lit]] += irradiance[None, :, None] * emitter.colors[:, None, :]
    for i, (emitter, frame) in enumerate(zip(plan.rects, frames)):
        omega, tmax, geometry, cos_n, valid = frame.sample(x, n, u[:, 2 * i:2 * i + 2], eps)
        rows = np.flatnonzero(valid)
        blocked = tracer.occluded(origins[rows], omega[rows].astype(np.float32), tmax[rows],
                                  "indirect.nee")
        rows = rows[~blocked]
        irradiance = geometry[rows] * cos_n[rows] / np.pi
        out[:, rows] += irradiance[None, :, None] * emitter.colors[:, None, :]
    return out


def indirect_chunk(tracer: Tracer, plan: Plan, albedo: np.ndarray, texel: np.ndarray,
                   position: np.ndarray, normal: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """(C, m, 3, 3) float64 indirect b_k [config, texel, k, rgb] for m texels.

    albedo: (F, 3) per face; texel: (m,) global indices (for the random numbers); position,
    normal: (m, 3); basis: (m, 3, 3).
    """
    m, s = len(position), plan.samples
    sky = plan.sky.colors if plan.sky is not None else None
    frames = [RectFrame(e.transform) for e in plan.rects]
    # The texel's direction and the first vertex's 2D choices (continuation, a point on each
    # rect) are stratified per texel, each pair in its own order; deeper vertices use plain
    # hashed uniforms.
    dims = 2 + 2 * len(frames)
    omega, valid, w_b, _ = hemisphere_weights(basis, normal,
                                              stratified(plan.seed, "indirect", texel, s))
    first_vertex = padded(plan.seed, "indirect1", texel, s, dims // 2).reshape(m * s, dims)
    valid = valid.reshape(-1)
    radiance = np.zeros((len(CONFIGS), m * s, 3))     # light arriving along each first ray
    path = np.flatnonzero(valid)                      # alive paths, index texel*S + sample
    texel_of = path // s
    eps = tracer.eps(position)
    origins = (position[texel_of] + eps[texel_of, None] * normal[texel_of]).astype(np.float32)
    dirs = omega.reshape(-1, 3)[path]
    throughput = np.ones((len(path), 3))
    path_id = texel.astype(np.int64).repeat(s) * s + np.tile(np.arange(s), m)
    for depth in range(1, plan.bounces + 1):
        hits = tracer.intersect(origins, dirs.astype(np.float32), None, "indirect.path")
        hit = hits.face >= 0
        if depth > 1 and sky is not None:
            radiance[:, path[~hit]] += throughput[~hit][None] * sky[:, None, :]
        path, throughput, face = path[hit], throughput[hit], hits.face[hit]
        x = origins[hit].astype(np.float64) + hits.t[hit, None].astype(np.float64) * dirs[hit]
        n = tracer.face_normal[face]
        n = np.where((np.einsum("pc,pc->p", n, dirs[hit]) > 0)[:, None], -n, n)
        throughput = throughput * albedo[face]
        lit = throughput.max(axis=1) > 0
        path, throughput, x, n = path[lit], throughput[lit], x[lit], n[lit]
        u = first_vertex[path] if depth == 1 else \
            uniforms(plan.seed, f"indirect{depth}", path_id[path], dims)
        radiance[:, path] += throughput[None] * _next_event(tracer, plan, frames, x, n, u[:, 2:])
        dirs = cosine_around(n, u[:, :2])
        origins = (x + tracer.eps(x)[:, None] * n).astype(np.float32)
        if depth == plan.bounces and sky is not None:
            escaped = ~tracer.occluded(origins, dirs.astype(np.float32), None, "indirect.path")
            radiance[:, path[escaped]] += throughput[escaped][None] * sky[:, None, :]
    radiance = radiance.reshape(len(CONFIGS), m, s, 1, 3)
    exact = lobe_integrals(basis, normal)[..., None]
    return np.stack([normalised_mean(w_b[..., None], rad, exact) for rad in radiance])
