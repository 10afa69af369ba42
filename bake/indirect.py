"""Indirect light on a chunk of texels: path tracing with next-event estimation.

Per texel, `samples` paths leave along the mixture of cosine lobes about b_k (the sky's
sampling, bounded weights max(0, b_k·ω)/pdf, self-normalised to their exact integrals).
At each of the `bounces` path vertices x_j (two-sided diffuse, albedo ρ of the hit face,
scene.albedo), with the path throughput T = Π ρ:
- next-event estimation toward one delta or rect emitter per config, chosen with probability
  p_c proportional to its unshadowed irradiance at x_j times its colour in that config (mean
  RGB): T · colour · (irradiance at x_j per unit colour) / (π p_c). Where the emitters are not
  shadowed and share a colour, that is their sum exactly. Both configs invert their own
  distribution with one uniform, so they choose the same emitter (one shadow ray) unless their
  lights differ there: one or two rays per vertex where next events toward every emitter traced
  one per emitter lighting x_j (a config's own choice keeps its noise: with one choice for both,
  an lq-only light drawn left hq without light, and hq's error against Mitsuba on the Cornell
  box grew from 1.2-1.6% to 2.2-3.2%);
- a cosine-weighted continuation ray about the hit normal; if it escapes, the sky adds T · L_sky
  (the sky's light at x_j); if it hits and j < bounces, the hit is the next vertex.
The ray leaving the texel itself contributes nothing when it escapes: that is direct sky.
Path geometry is traced once; each config weighs it with its own light colours. The texel's
direction and the first vertex's 2D choices (continuation, a point on each rect, the emitter)
are stratified per texel, each pair in its own order; deeper vertices use plain hashed
uniforms. The loops are compiled (jaxlm.baker.paths.indirect_texels).
"""

from __future__ import annotations

import time

import numpy as np

from jaxlm.baker import paths
from jaxlm.baker.direct import DeltaLights, SampledLights
from jaxlm.baker.plan import Plan
from jaxlm.baker.sampling import lattice, stream_key
from jaxlm.baker.trace import Tracer
from jaxlm.contracts.channels import CONFIGS


def indirect_chunk(tracer: Tracer, plan: Plan, delta: DeltaLights, sampled: SampledLights,
                   albedo: np.ndarray, texel: np.ndarray, position: np.ndarray,
                   normal: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """(C, m, 3, 3) float64 indirect b_k [config, texel, k, rgb] for m texels, one round of
    plan.samples paths per texel (plan.seed).

    albedo: (F, 3) float64 per face; texel: (m,) int64 global indices (for the random numbers);
    position, normal: (m, 3), basis: (m, 3, 3), C-contiguous float64. Counts the rays as
    "indirect.path" and "indirect.nee", and the path rays that were closest-hit queries (the
    rest look for the sky) as "indirect.path.closest" (for the benchmarks' ceiling).
    """
    emitters = len(delta.kinds) + len(sampled.rects)
    pairs = 1 + len(sampled.rects) + (emitters > 1)     # continuation, rect points, the choice

    def keys(names):
        return np.array([stream_key(plan.seed, name) for name in names], np.uint64)

    out = np.empty((len(CONFIGS), len(position), 3, 3))
    start = time.perf_counter()
    path_rays, closest_rays, nee_rays = paths.indirect_texels(
        tracer.packet(), position, normal, basis, texel, *tracer.eps_terms, lattice(plan.samples),
        stream_key(plan.seed, "indirect"), keys(f"indirect1.{j}" for j in range(pairs)),
        keys(f"indirect1.{j}.order" for j in range(pairs)),
        keys(f"indirect{depth}" for depth in range(plan.bounces + 1)), plan.bounces, albedo,
        tracer.face_normal, delta.kinds, delta.vecs, delta.colors, sampled.rects,
        sampled.rect_colors, sampled.sky_colors, out)
    seconds = time.perf_counter() - start
    rays = max(path_rays + nee_rays, 1)
    tracer.count("indirect.path", path_rays, seconds * path_rays / rays)
    tracer.count("indirect.nee", nee_rays, seconds * nee_rays / rays)
    tracer.count("indirect.path.closest", closest_rays, 0.0)
    return out
