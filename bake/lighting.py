"""The lighting stage of the bake: the 30 channels of every texel, exact and sampled parts apart.

Each effect of the plan is one pass over fixed chunks of texels, run on the tracer's thread
pool; each chunk is built, traced and shaded by one worker, in float64, and stored as float32.

Two parts are kept apart so the denoiser (issue 6) can act on the noisy one alone:
- `delta`: the exact part, light of the delta emitters: their b_k, and dom/dir of the strongest
  delta light;
- `stochastic` (None when the plan has no sampled effect): b_k of the rect lights, sky and
  indirect light, and dom/dir of the strongest sampled (rect or sky) light, direct only.
`combine(delta, stochastic)` gives `texels`: b_k add up, and dom/dir come from whichever part's
dom has the larger mean RGB (delta on ties). A denoiser denoises stochastic's dom and b maps and
calls `combine` again.

The noise of the sampled part is measured, at no extra ray cost: each sampled effect runs as
`NOISE_ROUNDS` independent rounds (seeds `round_seed(seed, r)`, samples split between them, at
least `MIN_ROUND_SAMPLES` each: one round, and no noise estimate, below 2 x that), so
they are independent randomised-QMC replicates; the stochastic part is their sample-weighted
mean and `variance` the variance of that mean from the spread of the round means (the rounds of
direct and indirect light use independent streams, so their variances add). The denoiser uses it
to smooth only as far as the noise calls for (jaxlm.baker.denoise).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from jaxlm.baker import kernels, paths
from jaxlm.baker.direct import DeltaLights, SampledLights, delta_chunk, sampled_chunk
from jaxlm.baker.indirect import indirect_chunk
from jaxlm.baker.plan import Plan, make_plan
from jaxlm.baker.sampling import round_seed
from jaxlm.baker.trace import Tracer
from jaxlm.baker.types import Samples, Scene
from jaxlm.contracts.arrays import unit_or_zero
from jaxlm.contracts.channels import CONFIGS, N_CHANNELS, map_columns

DELTA_CHUNK = 1 << 16    # texels per delta-pass work item (1 << 14 traced 3% slower)
PATHS_CHUNK = 1 << 15    # (texel, sample) pairs per sampled / indirect work item
EFFECT_RAYS = ("delta", "rect", "sky", "indirect.path", "indirect.nee")
NOISE_ROUNDS = 4         # independent rounds of each sampled effect: their spread is the noise
# ... of at least this many samples each: the sky and indirect estimators are self-normalised per
# round, and with a handful of samples a b_k lobe can get no weight at all (its estimate 0):
# at 4 samples per round an open floor under the sky came out at 25-75% of its value
MIN_ROUND_SAMPLES = 16


@dataclass
class Lighting:
    """The result of `compute_lighting` for N texels.

    texels: (N, 30) float32, CHANNELS order: the bake's output.
    delta: (N, 30) float32, the exact part (the same array as texels when stochastic is None).
    stochastic: (N, 30) float32 or None, the sampled part (see the module docstring).
    rays: effect -> rays traced ("delta", "rect", "sky", "indirect.path", "indirect.nee").
    culled: effect -> (texel, emitter) pairs skipped because the light cannot reach the
        texel's hemisphere: rays["delta"] + culled["delta"] = N × len(plan.delta).
    plan: what ran. timings: pass -> wall seconds, and "<pass>.rays_per_s".
    variance: (N, 30) float32 or None (with stochastic), the estimated variance of each
        stochastic channel's value (the squared standard error, from independent rounds: see the
        module docstring); inf where one round ran (nothing to compare).
    noise: set by the denoiser (jaxlm.baker.denoise.NoiseReport), else None.
    """

    texels: np.ndarray
    delta: np.ndarray
    stochastic: np.ndarray | None
    rays: dict[str, int]
    culled: dict[str, int]
    plan: Plan
    timings: dict[str, float] = field(default_factory=dict)
    variance: np.ndarray | None = None
    noise: object | None = None     # the denoiser's jaxlm.baker.denoise.NoiseReport, once it ran

    def summary(self) -> str:
        """Rays per effect and rates, one line each."""
        lines = ["rays traced per effect:"]
        for effect, n in self.rays.items():
            culled = f", culled pairs {self.culled[effect]:,}" if effect in self.culled else ""
            lines.append(f"  {effect:<14}{n:>14,} rays{culled}")
        for name in ("delta", "sampled", "indirect"):
            if name in self.timings:
                rate = self.timings.get(f"{name}.rays_per_s", 0.0)
                lines.append(f"  pass {name:<9}{self.timings[name]:9.2f} s  "
                             f"{rate / 1e6:8.2f} Mrays/s")
        return "\n".join(lines)


def combine(delta: np.ndarray, stochastic: np.ndarray | None, chunk: int = 1 << 20) -> np.ndarray:
    """(N, 30) float32 texels from the exact and the sampled part (both (N, 30) float32)."""
    if stochastic is None:
        return delta
    out = np.empty_like(delta)
    for a in range(0, len(delta), chunk):
        d, s, o = delta[a:a + chunk], stochastic[a:a + chunk], out[a:a + chunk]
        for config in CONFIGS:
            basis_columns, dom, dominant = (map_columns(config, "b0", "b2"), map_columns(config, "dom"),
                                            map_columns(config, "dir", "dom"))
            o[:, basis_columns] = d[:, basis_columns] + s[:, basis_columns]
            sampled_wins = (s[:, dom].astype(np.float64).mean(axis=1)
                            > d[:, dom].astype(np.float64).mean(axis=1))
            o[:, dominant] = np.where(sampled_wins[:, None], s[:, dominant], d[:, dominant])
    return out


def round_plans(plan: Plan, rounds: int) -> list[Plan]:
    """The plan's samples split into up to `rounds` independent rounds of at least
    MIN_ROUND_SAMPLES samples (one round below that), each its own seed (round_seed(plan.seed,
    r)); their samples add up to plan.samples."""
    r = max(1, min(rounds, plan.samples // MIN_ROUND_SAMPLES))
    return [replace(plan, samples=plan.samples // r + (k < plan.samples % r),
                    seed=round_seed(plan.seed, k)) for k in range(r)]


def round_statistics(values: list[np.ndarray], plans: list[Plan]) -> tuple[np.ndarray, np.ndarray]:
    """Sample-weighted mean of R round estimates and the variance of that mean.

    values: R float64 arrays of one shape (m, ...), round r's estimate from plans[r].samples
    samples. Returns (mean, variance), float64 of that shape; variance
    Σ_r w_r (y_r - mean)² / (R - 1), w_r = samples_r / Σ samples (for equal rounds, the squared
    standard error of the mean of R replicates); inf when R = 1.
    """
    w = np.array([p.samples for p in plans], np.float64)
    w /= w.sum()
    stack = np.stack(values)
    mean = np.tensordot(w, stack, axes=1)
    if len(values) < 2:
        return mean, np.full_like(mean, np.inf)
    return mean, np.tensordot(w, (stack - mean) ** 2, axes=1) / (len(values) - 1)


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def _run_pass(tracer: Tracer, name: str, work, n: int, size: int, progress: bool,
              effects: list[str]) -> tuple[float, int]:
    """Run work(a, b) -> int over texel chunks on the pool, with a bar of texels done, the
    pass's rays per second (its `effects`) and an ETA; returns the pass's wall seconds and the
    sum of the work's results (culled pairs). A stop request ends it between chunks."""
    start = time.perf_counter()
    chunks = _chunks(n, size)
    total = sum(tracer.map(lambda ab: work(*ab), chunks, total=n, desc=name, progress=progress,
                           weight=lambda ab: ab[1] - ab[0], unit="texel",
                           rays=lambda: sum(tracer.rays.get(e, 0) for e in effects)))
    return time.perf_counter() - start, total


def _zeros(shape: tuple[int, int]) -> np.ndarray:
    """np.zeros(shape, float32), its pages touched now. np.zeros maps lazily and, unlike np.empty,
    without numpy's transparent-huge-page advice: the passes then fault in 4 KiB pages as they
    write (0.90 s for a 6.6 M x 30 array here, against 0.09 s for empty + fill)."""
    out = np.empty(shape, dtype=np.float32)
    out.fill(0.0)
    return out


def compute_lighting(scene: Scene, samples: Samples, *, progress: bool = True,
                     threads: int | None = None, tracer: Tracer | None = None,
                     rounds: int = NOISE_ROUNDS) -> Lighting:
    """Light every sample of `samples` as `scene` calls for (see jaxlm.baker.plan and jaxlm.baker.direct).

    threads: tracing threads (default os.cpu_count()); the result does not depend on it.
    tracer: an existing Tracer of the scene's mesh to reuse (its `threads` then apply).
    rounds: independent rounds of the sampled effects, for Lighting.variance (module docstring).
    """
    plan = make_plan(scene)
    n = len(samples.position)
    if tracer is None:
        tracer = Tracer(scene.vertices, scene.faces, threads=threads)
    before = dict(tracer.rays)
    # the delta pass writes every element, in huge pages if its array comes from np.empty
    delta = np.empty((n, N_CHANNELS), np.float32) if plan.delta else _zeros((n, N_CHANNELS))
    stochastic = _zeros((n, N_CHANNELS)) if plan.stochastic else None
    variance = _zeros((n, N_CHANNELS)) if plan.stochastic else None
    plans = round_plans(plan, rounds)
    culled: dict[str, int] = {}
    timings: dict[str, float] = {}
    pos, nrm, basis = samples.position, samples.normal, samples.basis
    albedo = np.asarray(scene.albedo, dtype=np.float64)

    def f64(x, a, b):
        return np.ascontiguousarray(x[a:b], dtype=np.float64)

    def run(name, work, size, effects):
        before = sum(tracer.rays.get(e, 0) for e in effects)
        timings[name], skipped = _run_pass(tracer, name, work, n, size, progress, effects)
        traced = sum(tracer.rays.get(e, 0) for e in effects) - before
        timings[f"{name}.rays_per_s"] = traced / timings[name] if timings[name] > 0 else 0.0
        return skipped

    if plan.delta:
        kernels.warm_up(tracer.packet())
    if plan.stochastic:
        paths.warm_up(tracer.packet())
    if plan.delta:
        lights = DeltaLights.of(plan)

        def delta_work(a, b):
            return delta_chunk(tracer, lights, pos[a:b], nrm[a:b], basis[a:b],
                               samples.texel_xy[a:b], delta[a:b])

        # small atlases: at least 8 chunks per thread, so no thread idles at the end
        size = min(DELTA_CHUNK, max(1 << 12, -(-n // (8 * tracer.threads))))
        culled["delta"] = run("delta", delta_work, size, ["delta"])
    per_texel = max(1, PATHS_CHUNK // max(plan.samples, 1))
    sampled_lights = SampledLights.of(plan)
    if plan.sampled:
        def sampled_work(a, b):
            accs = [sampled_chunk(tracer, p, sampled_lights, np.arange(a, b), f64(pos, a, b),
                                  f64(nrm, a, b), f64(basis, a, b)) for p in plans]
            mean, var = round_statistics([values for values, _ in accs], plans)
            for config in CONFIGS:
                mean[:, map_columns(config, "dir")] = unit_or_zero(mean[:, map_columns(config, "dir")])
            stochastic[a:b], variance[a:b] = mean, var
            return accs[0][1]

        skipped = run("sampled", sampled_work, per_texel, ["rect", "sky"])
        if plan.rects:
            culled["rect"] = skipped
    if plan.indirect:
        delta_lights = DeltaLights.of(plan)

        def indirect_work(a, b):
            args = (np.arange(a, b), f64(pos, a, b), f64(nrm, a, b), f64(basis, a, b))
            b_ind, var = round_statistics([indirect_chunk(tracer, p, delta_lights, sampled_lights,
                                                          albedo, *args) for p in plans], plans)
            for ci, config in enumerate(CONFIGS):
                basis_columns = map_columns(config, "b0", "b2")
                block = stochastic[a:b, basis_columns].astype(np.float64)
                stochastic[a:b, basis_columns] = block + b_ind[ci].reshape(b - a, 9)
                spread = variance[a:b, basis_columns].astype(np.float64)
                variance[a:b, basis_columns] = spread + var[ci].reshape(b - a, 9)
            return 0

        run("indirect", indirect_work, per_texel, ["indirect.path", "indirect.nee"])
    texels = combine(delta, stochastic)
    traced = {e: tracer.rays.get(e, 0) - before.get(e, 0) for e in EFFECT_RAYS}
    rays = {e: int(count) for e, count in traced.items() if count > 0}
    return Lighting(texels=texels, delta=delta, stochastic=stochastic, rays=rays, culled=culled,
                    plan=plan, timings=timings, variance=variance)
