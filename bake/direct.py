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
weights), self-normalised to the exact unoccluded integrals (`normalised_mean`), so open sky is
noise-free; its dir is the cosine-weighted mean unoccluded direction, estimated as π n minus
the occluded directions' share. Rect and sky count as
lights for dom. All in float64 per chunk.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from jaxlm.baker import kernels
from jaxlm.baker.plan import Emitter, Plan
from jaxlm.baker.sampling import RectFrame, basis_lobes, lobe_integrals, stratified
from jaxlm.baker.trace import Tracer
from jaxlm.contracts.arrays import unit_or_zero
from jaxlm.contracts.channels import CHANNELS, CONFIGS, config_columns, map_columns


class Accum:
    """Float64 lighting of a chunk of m texels for every config, written out as float32 rows.

    values: (m, 30) in CHANNELS order; score: (C, m) the mean-RGB irradiance at n of the
    dominant light so far (a light must beat it strictly: 0 never wins, ties keep the first).
    """

    def __init__(self, m: int):
        self.values = np.zeros((m, len(CHANNELS)))
        self.score = np.zeros((len(CONFIGS), m))

    def add_light(self, colors: np.ndarray, g_b: np.ndarray, g_n: np.ndarray,
                  direction: np.ndarray) -> None:
        """Add one sampled emitter's light at every texel of the chunk.

        colors: (C, 3) per config; g_b: (m, 3) per unit colour, the b_k integrals; g_n: (m,)
        the irradiance at n; direction: (m, 3) unit toward the light.
        """
        for ci, color in enumerate(colors):
            if not np.any(color > 0):
                continue
            config = CONFIGS[ci]
            self.values[:, map_columns(config, "b0", "b2")] += (g_b[:, :, None] * color).reshape(len(g_b), 9)
            score = g_n * color.mean()
            wins = score > self.score[ci]
            self.score[ci, wins] = score[wins]
            self.values[wins, map_columns(config, "dom")] = g_n[wins, None] * color
            self.values[wins, map_columns(config, "dir")] = direction[wins]

    def write(self, out: np.ndarray) -> None:
        """Store into out (m, 30) float32 rows."""
        out[:] = self.values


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


def _mean_direction(weight: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(m, 3) unit Σ_s weight·omega over samples; weight (m, S), omega (m, S, 3); 0 if none."""
    return unit_or_zero(np.einsum("ms,msc->mc", weight, omega))


def rect_chunk(tracer: Tracer, plan: Plan, emitter: Emitter, stream: str, texel: np.ndarray,
               position: np.ndarray, normal: np.ndarray, basis: np.ndarray, acc: Accum) -> int:
    """Add a rect light, area-sampled, to acc; texel (m,) global indices (for the random
    numbers). Returns the number of culled texels (the rect cannot reach their hemisphere)."""
    frame = RectFrame(emitter.transform)
    rows = np.flatnonzero(frame.may_reach(position, normal))
    m, s = len(rows), plan.samples
    if m == 0:
        return len(position)
    u = stratified(plan.seed, stream, texel[rows], s).reshape(m * s, 2)
    p = np.repeat(position[rows], s, axis=0)
    n = np.repeat(normal[rows], s, axis=0)
    eps = tracer.eps(p)
    omega, tmax, geometry, cos_n, valid = frame.sample(p, n, u, eps)
    traced = np.flatnonzero(valid)
    origins = (p[traced] + eps[traced, None] * n[traced]).astype(np.float32)
    blocked = tracer.occluded(origins, omega[traced].astype(np.float32), tmax[traced], "rect")
    geometry[traced[blocked]] = 0.0
    geometry = geometry.reshape(m, s)
    omega = omega.reshape(m, s, 3)
    cos_b = np.einsum("msc,mkc->msk", omega, basis[rows])
    w_n = geometry * np.maximum(cos_n.reshape(m, s), 0.0)
    g_b = np.zeros((len(position), 3))
    g_n = np.zeros(len(position))
    direction = np.zeros((len(position), 3))
    g_b[rows] = np.einsum("ms,msk->mk", geometry, np.maximum(cos_b, 0.0)) / s
    g_n[rows] = w_n.sum(axis=1) / s
    direction[rows] = _mean_direction(w_n, omega)
    acc.add_light(emitter.colors, g_b, g_n, direction)
    return len(position) - m


def hemisphere_weights(basis: np.ndarray, normal: np.ndarray, u: np.ndarray):
    """Directions for hemisphere integrals at m texels, from the b_k lobe mixture.

    basis (m, 3, 3), normal (m, 3), u (m, S, 2). Returns omega (m, S, 3), valid (m, S) bool
    (n·ω > 0), w_b (m, S, 3) = max(0, b_k·ω)/pdf and w_n (m, S) = n·ω/pdf, both 0 where not
    valid. Each weight's mean estimates its exact integral, π(1 + b_k·n)/2 and π.
    """
    omega, cos_b, pdf = basis_lobes(basis, u)
    cos_n = np.einsum("msc,mc->ms", omega, normal)
    valid = cos_n > 0
    inv_pdf = np.where(valid, 1.0 / np.where(valid, pdf, 1.0), 0.0)
    return omega, valid, np.maximum(cos_b, 0.0) * inv_pdf[..., None], cos_n * inv_pdf


def normalised_mean(weights: np.ndarray, values: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """exact · Σ_s w·v / Σ_s w over samples (axis 1): a self-normalised estimate of ∫ f·v whose
    weights are rescaled to their known integral `exact` = ∫ f. It is exact for constant v
    (unoccluded uniform light has no noise), 0 where v is, and consistent (bias O(1/S)).
    weights: (m, S, ...), values: broadcastable to it, exact: (m, ...)."""
    total = weights.sum(axis=1)
    weighted = (weights * values).sum(axis=1)
    return exact * np.divide(weighted, total, out=np.zeros_like(weighted), where=total > 0)


def sky_chunk(tracer: Tracer, plan: Plan, texel: np.ndarray, position: np.ndarray,
              normal: np.ndarray, basis: np.ndarray, acc: Accum) -> None:
    """Add the sky, sampled with the b_k lobe mixture, to acc (texel: (m,) global indices)."""
    m, s = len(position), plan.samples
    omega, valid, w_b, w_n = hemisphere_weights(basis, normal,
                                                stratified(plan.seed, "sky", texel, s))
    rows, cols = np.nonzero(valid)
    eps = tracer.eps(position)
    origins = (position[rows] + eps[rows, None] * normal[rows]).astype(np.float32)
    blocked = tracer.occluded(origins, omega[rows, cols].astype(np.float32), None, "sky")
    visible = valid.copy()
    visible[rows[blocked], cols[blocked]] = False
    g_b = normalised_mean(w_b, visible[..., None], lobe_integrals(basis, normal))
    g_n = normalised_mean(w_n, visible, np.full(m, np.pi))
    # dir: the unoccluded ∫ cos·ω dω = π n is known, so only the occluded directions are
    # estimated (a control variate: open texels get exactly n, others 2-3x less noise)
    hidden = np.einsum("ms,msc->mc", w_n * (valid & ~visible), omega) / s
    vector = np.where((g_n > 0)[:, None], np.pi * normal - hidden, 0.0)
    acc.add_light(plan.sky.colors, g_b, g_n, unit_or_zero(vector))


def sampled_chunk(tracer: Tracer, plan: Plan, texel: np.ndarray, position: np.ndarray,
                  normal: np.ndarray, basis: np.ndarray) -> tuple[Accum, int]:
    """Direct light of the plan's rect and sky emitters on m texels. Returns the Accum and the
    number of culled (texel, rect) pairs."""
    acc = Accum(len(position))
    culled = 0
    for i, emitter in enumerate(plan.rects):
        culled += rect_chunk(tracer, plan, emitter, f"rect{i}", texel, position, normal, basis,
                             acc)
    if plan.sky is not None:
        sky_chunk(tracer, plan, texel, position, normal, basis, acc)
    return acc, culled
