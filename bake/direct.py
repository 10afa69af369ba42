"""Direct light on a chunk of texels: exact delta lights, sampled rect lights and sky.

For every config and texel, with l the unit direction toward the light and n the true normal:
    b_k += ∫_{n·ω>0} L(ω) V(ω) max(0, b_k·ω) dω
    dom, dir = irradiance at n, E_n = ∫_{n·ω>0} L V (n·ω) dω, and the direction toward the light
               whose E_n (mean over RGB) is largest; dir is 0 where no light arrives.
Delta lights: directional E·max(0, b_k·l), point I/d²·max(0, b_k·l), one shadow ray, only for
n·l > 0 (the plan's ray-count rule); a point light closer than 2 eps to the texel (on its
surface) gives nothing there, as its direction is undefined.
Rect lights: area sampling, `samples` points per texel, weight cos_L·A/r²; their dir is the
irradiance-weighted mean direction of the visible samples. Sky (uniform radiance over the
sphere, occluded by geometry): directions from the mixture of cosine lobes about b_k (bounded
weights), self-normalised to the exact unoccluded integrals (exact · Σ w·V / Σ w), so open sky
is noise-free; its dir is the cosine-weighted mean unoccluded direction, estimated as π n minus
the occluded directions' share. Rect and sky count as lights for dom. All in float64 per
texel. The delta pass's loops are jaxlm.baker.kernels, the sampled pass's jaxlm.baker.paths.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from jaxlm.baker import kernels, paths
from jaxlm.baker.plan import Emitter, Plan
from jaxlm.baker.sampling import RECT_FLOATS, lattice, rect_row, stream_key
from jaxlm.baker.trace import Tracer
from jaxlm.contracts.channels import CONFIGS, N_CHANNELS, config_columns


def delta_kind(emitter: Emitter) -> tuple[int, np.ndarray]:
    """(kind, vec) of a delta emitter for jaxlm.baker.kernels.toward_light."""
    if emitter.type == "directional":
        return kernels.DIRECTIONAL, -emitter.direction
    return kernels.POINT, emitter.position


CONFIG_STARTS = np.array([config_columns(c).start for c in CONFIGS], dtype=np.int64)  # for the compiled loops


@dataclass(frozen=True)
class DeltaLights:
    """The plan's L delta emitters as arrays for the compiled loops (jaxlm.baker.kernels).

    kinds: (L,) int64 DIRECTIONAL / POINT; vecs: (L, 3) float64 (unit toward the light, or
    its position); colors: (L, C, 3) float64 per config."""

    kinds: np.ndarray
    vecs: np.ndarray
    colors: np.ndarray

    @classmethod
    def of(cls, plan: Plan) -> "DeltaLights":
        kinds, vecs = zip(*(delta_kind(e) for e in plan.delta)) if plan.delta else ((), ())
        return cls(kinds=np.array(kinds, dtype=np.int64).reshape(-1),
                   vecs=np.array(vecs, dtype=np.float64).reshape(-1, 3),
                   colors=np.array([e.colors for e in plan.delta],
                                   dtype=np.float64).reshape(-1, len(CONFIGS), 3))


def delta_chunk(tracer: Tracer, lights: DeltaLights, position: np.ndarray, normal: np.ndarray,
                basis: np.ndarray, texel_xy: np.ndarray, out: np.ndarray) -> int:
    """Exact light of the delta emitters on m texels, written to out (m, 30) float32.

    position, normal (m, 3), basis (m, 3, 3): C-contiguous float64 or float32; texel_xy (m, 2)
    int their atlas pixels (they order the rays). One compiled loop builds and traces the chunk's
    shadow rays in Embree packets, one shades (jaxlm.baker.kernels). Returns the number of culled
    (texel, light) pairs.
    """
    visible = np.empty((len(lights.kinds), len(position)), dtype=bool)
    start = time.perf_counter()
    traced = kernels.trace_delta(tracer.packet(), position, normal, texel_xy, *tracer.eps_terms,
                                 lights.kinds, lights.vecs, visible)
    tracer.count("delta", traced, time.perf_counter() - start)
    kernels.shade_delta(position, normal, basis, lights.kinds, lights.vecs, lights.colors,
                        CONFIG_STARTS, visible, out)
    return visible.size - traced


@dataclass(frozen=True)
class SampledLights:
    """The plan's rect and sky emitters as arrays for the compiled loops (jaxlm.baker.paths).

    rects: (Q, RECT_FLOATS) float64 (jaxlm.baker.sampling.rect_row); rect_colors: (Q, C, 3);
    sky_colors: (C, 3), zero without a sky."""

    rects: np.ndarray
    rect_colors: np.ndarray
    sky_colors: np.ndarray

    @classmethod
    def of(cls, plan: Plan) -> "SampledLights":
        return cls(rects=np.array([rect_row(e.transform) for e in plan.rects],
                                  np.float64).reshape(-1, RECT_FLOATS),
                   rect_colors=np.array([e.colors for e in plan.rects],
                                        np.float64).reshape(-1, len(CONFIGS), 3),
                   sky_colors=(np.zeros((len(CONFIGS), 3)) if plan.sky is None
                               else np.asarray(plan.sky.colors, np.float64)))


def _rect_keys(plan: Plan, lights: SampledLights) -> np.ndarray:
    """(Q,) uint64 the rects' random streams ("rect0", "rect1", ...) of plan.seed."""
    return np.array([stream_key(plan.seed, f"rect{i}") for i in range(len(lights.rects))],
                    np.uint64)


def sampled_chunk(tracer: Tracer, plan: Plan, lights: SampledLights, texel: np.ndarray,
                  position: np.ndarray, normal: np.ndarray,
                  basis: np.ndarray) -> tuple[np.ndarray, int]:
    """Direct light of the plan's rect and sky emitters on m texels, one round of plan.samples
    samples (plan.seed), in one compiled loop (jaxlm.baker.paths.sampled_texels).

    texel (m,) int64 global indices (for the random numbers); position, normal (m, 3), basis
    (m, 3, 3) C-contiguous float64. Returns the (m, 30) float64 values and the number of culled
    (texel, rect) pairs (the rect cannot reach their hemisphere).
    """
    out = np.empty((len(position), N_CHANNELS))
    rect_keys = _rect_keys(plan, lights)
    start = time.perf_counter()
    culled, rect_rays, sky_rays = paths.sampled_texels(
        tracer.packet(), position, normal, basis, texel, *tracer.eps_terms, lattice(plan.samples),
        lights.rects, rect_keys, lights.rect_colors, stream_key(plan.seed, "sky"),
        lights.sky_colors, CONFIG_STARTS, out)
    seconds = time.perf_counter() - start
    rays = max(rect_rays + sky_rays, 1)
    tracer.count("rect", rect_rays, seconds * rect_rays / rays)
    tracer.count("sky", sky_rays, seconds * sky_rays / rays)
    return out, culled


def sampled_pass_rays(tracer: Tracer, plan: Plan, lights: SampledLights, texel: np.ndarray,
                      position: np.ndarray, normal: np.ndarray,
                      basis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rays `sampled_chunk` traces for these texels (arguments as there), in its order, for
    replaying them through the bare tracer (benchmarks/bake.py): origin, direction (r, 3) and
    tmax (r,), float32."""
    m, s, q = len(position), plan.samples, len(lights.rects)
    capacity = m * s * (q + 1)
    origin = np.empty((capacity, 3), np.float32)
    direction, tmax = np.empty((capacity, 3)), np.empty(capacity)
    rect_keys = _rect_keys(plan, lights)
    count, _ = paths.sampled_rays(
        position, normal, basis, texel, *tracer.eps_terms, lattice(s), lights.rects, rect_keys,
        stream_key(plan.seed, "sky"), bool(lights.sky_colors.max() > 0), origin, direction, tmax,
        np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty((capacity, paths.RECT_SUMS)),
        np.zeros((m, q * paths.RECT_SUMS + paths.SKY_SUMS)), np.zeros((m, max(q, 1)), bool))
    return origin[:count], direction[:count].astype(np.float32), tmax[:count].astype(np.float32)
