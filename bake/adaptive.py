"""Adaptive sampling: spend samples where a texel is still noisy (`bake.noise_target`).

Texels are sampled in rounds of `round_spp` samples. After each round, every texel's relative
standard error is estimated from the spread of its round means (weighted Welford, float64) of a
scalar signal, the sum of its channels; a texel stops once it has at least `min_rounds` rounds
and reaches the target, or once it has `samples` samples. The variance comes from round means,
so the estimator only has to return means. With few rounds that variance is itself noisy
(its relative error is about sqrt(2/(R-1))), and a texel whose first rounds happen to agree
would stop too early; so the test uses a one-sided upper confidence bound on the variance
(`CONFIDENCE`, chi-square with R-1 degrees of freedom), which relaxes as rounds accumulate.

`compute_lighting_adaptive` drives the bake's own lighting stage (jaxlm.baker.lighting) this way:
each round is a compute_lighting call on the active texels with its own seed, so rounds are
independent randomised-QMC replicates (the R2 lattice with a fresh random shift) and need no
change to the sampler. Costs: the exact delta part is re-traced each round (1 ray per texel
and delta light, against ~4 per sample for GI), and the sky/indirect estimators'
self-normalisation is per round, so its O(1/S) bias is that of `round_spp`, not of the total.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.stats import chi2
from tqdm import tqdm

from jaxlm.baker.plan import make_plan
from jaxlm.baker.sampling import round_seed
from jaxlm.baker.types import Samples, Scene
from jaxlm.contracts.arrays import unit_or_zero
from jaxlm.contracts.channels import CONFIGS, map_columns
from jaxlm.contracts.errors import JaxlmError

ROUND_SPP = 16
MIN_ROUNDS = 4
CONFIDENCE = 0.9    # probability that the true variance is below the bound the stop rule uses


@dataclass(frozen=True)
class AdaptiveResult:
    """mean: float32 (N, C) per-texel estimate; spp: int32 (N,) samples spent per texel;
    rel_se: float32 (N,) final relative standard error of the signal (its upper confidence
    bound); rounds: rounds run; variance: float32 (N, C) the estimated variance of each mean
    (from the spread of the texel's round means, no confidence bound; inf after one round)."""

    mean: np.ndarray
    spp: np.ndarray
    rel_se: np.ndarray
    rounds: int
    variance: np.ndarray

    @property
    def total(self) -> int:
        return int(self.spp.sum(dtype=np.int64))

    def describe(self, samples: int) -> str:
        """One line: samples spent in total and per texel, against the fixed budget."""
        n = len(self.spp)
        return (f"adaptive sampling: {self.total} samples, {self.total / max(n, 1):.1f} per texel "
                f"(cap {samples}; {100.0 * self.total / max(n * samples, 1):.0f}% of the fixed "
                f"budget) in {self.rounds} rounds")


def sample_adaptively(estimate_round: Callable[[np.ndarray, int, int], np.ndarray], n_texels: int,
                      *, samples: int, noise_target: float, round_spp: int = ROUND_SPP,
                      min_rounds: int = MIN_ROUNDS, progress: bool = True) -> AdaptiveResult:
    """Run rounds of `estimate_round` on the texels still above the noise target.

    estimate_round(idx int64 (n,), spp int, round int) -> float (n, C): the mean of `spp` fresh
    samples for texels idx in round `round`. It must key its random numbers by (seed, texel,
    round) so that the result does not depend on which texels share a call.
    noise_target: relative standard error per texel (> 0). samples: the per-texel cap.
    """
    if not noise_target > 0:
        raise JaxlmError(f"noise_target must be > 0, got {noise_target}")
    if samples < 1 or round_spp < 1 or min_rounds < 2:
        raise JaxlmError(f"adaptive sampling needs samples >= 1, round_spp >= 1, min_rounds >= 2 "
                         f"(got {samples}, {round_spp}, {min_rounds})")
    spp = np.zeros(n_texels, np.int64)
    signal_mean = np.zeros(n_texels)               # weighted Welford over round means
    signal_m2 = np.zeros(n_texels)
    rel_se = np.full(n_texels, np.inf)
    texel_rounds = np.zeros(n_texels, np.int64)
    mean = None
    active = np.arange(n_texels)
    rounds = 0
    with tqdm(total=n_texels * samples, desc="adaptive", unit="spl",
              disable=None if progress else True) as bar:
        while len(active):
            n = int(min(round_spp, samples - spp[active[0]]))   # active texels share spp
            round_mean = np.asarray(estimate_round(active, n, rounds), np.float64)
            if mean is None:
                mean = np.zeros((n_texels, round_mean.shape[1]))
                m2 = np.zeros_like(mean)
            weight = spp[active] + n
            step = round_mean - mean[active]
            mean[active] += step * (n / weight)[:, None]
            m2[active] += n * step * (round_mean - mean[active])
            y = round_mean.sum(axis=1)
            delta = y - signal_mean[active]
            signal_mean[active] += delta * (n / weight)
            signal_m2[active] += n * delta * (y - signal_mean[active])
            spp[active] = weight
            texel_rounds[active] += 1
            rounds += 1
            bar.update(n * len(active))
            if rounds >= 2:
                # upper bound of the per-sample variance from round means, then the standard
                # error of the texel mean
                var = signal_m2[active] / chi2.ppf(1.0 - CONFIDENCE, rounds - 1)
                se = np.sqrt(var / weight)
                level = np.abs(signal_mean[active])
                rel_se[active] = np.where(level > 0, se / np.where(level > 0, level, 1.0),
                                          np.where(se > 0, np.inf, 0.0))
            reached = (rounds >= min_rounds) & (rel_se[active] <= noise_target)
            done = (spp[active] >= samples) | reached
            active = active[~done]
    if mean is None:                               # no texels
        mean = m2 = np.zeros((0, 0))
    # per-sample variance m2 / (R - 1) (weighted Welford over R round means), over spp: of the mean
    dof = (texel_rounds - 1) * spp
    variance = np.divide(m2, dof[:, None], out=np.full_like(m2, np.inf), where=dof[:, None] > 0)
    return AdaptiveResult(mean.astype(np.float32), spp.astype(np.int32), rel_se.astype(np.float32),
                          rounds, variance.astype(np.float32))


def compute_lighting_adaptive(scene: Scene, samples: Samples, *, noise_target: float,
                              tracer=None, progress: bool = True,
                              log: Callable[[str], None] | None = print):
    """jaxlm.baker.lighting.compute_lighting with adaptive effort for the sampled part.

    Round r lights the still-active texels with `round_spp` samples and seed
    round_seed(seed, r) through compute_lighting itself; round 0 (all texels) also yields the
    exact delta part. The stochastic part is the spp-weighted mean of the rounds, its dir
    channels renormalised; Lighting.variance is the rounds' (AdaptiveResult.variance). Returns (Lighting, AdaptiveResult); Lighting.rays and timings sum
    over the rounds. A plan without sampled effects runs compute_lighting once, unchanged.
    """
    from jaxlm.baker.lighting import Lighting, combine, compute_lighting
    from jaxlm.baker.scene import with_settings

    settings = scene.settings
    first = {}

    def estimate_round(idx, spp, round_):
        part = with_settings(scene, samples=spp, seed=round_seed(settings.seed, round_))
        lit = compute_lighting(part, samples.take(idx), progress=False, tracer=tracer, rounds=1)
        first.setdefault("lighting", lit)
        for key, value in lit.rays.items():
            rays[key] = rays.get(key, 0) + value
        for key, value in lit.timings.items():
            if not key.endswith(".rays_per_s"):
                timings[key] = timings.get(key, 0.0) + value
                rate = lit.timings.get(f"{key}.rays_per_s", 0.0)
                traced[key] = traced.get(key, 0.0) + value * rate
        return lit.stochastic.astype(np.float64)

    rays: dict[str, int] = {}
    timings: dict[str, float] = {}
    traced: dict[str, float] = {}          # rays per pass, summed over rounds
    plan = make_plan(scene)
    if not plan.stochastic:
        return compute_lighting(scene, samples, progress=progress, tracer=tracer), None
    result = sample_adaptively(estimate_round, len(samples.position), samples=settings.samples,
                               noise_target=noise_target, progress=progress)
    if log:
        log(result.describe(settings.samples))
    stochastic = result.mean
    for config in CONFIGS:
        stochastic[:, map_columns(config, "dir")] = unit_or_zero(stochastic[:, map_columns(config, "dir")])
    for key in list(timings):
        timings[f"{key}.rays_per_s"] = traced[key] / timings[key] if timings[key] > 0 else 0.0
    delta = first["lighting"].delta
    return Lighting(texels=combine(delta, stochastic), delta=delta, stochastic=stochastic,
                    rays=rays, culled=first["lighting"].culled, plan=plan,
                    timings=timings, variance=result.variance), result
