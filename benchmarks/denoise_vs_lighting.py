"""What denoising adds to a GI bake of the full level: the denoiser's time on the monastery's
3500² atlas (6.6 M texels) against the lighting time of a 64-sample sun + sky + 1-bounce bake
there.

Lighting all texels takes hours on a 2-core machine, so it is timed on a seeded uniform random
`--lighting-subset` of the texels in `--subset-batches` batches: a texel's lighting cost does
not depend on the other texels, and the batches' spread gives the estimate's standard error
(printed as such). The denoiser (jaxlm.baker.denoise: OIDN, then the edge-aware smoothing
unless `--no-smooth`) runs on the whole real atlas (its charts and normals) with noisy
stand-in maps: its time depends on the atlas, not on the values.
benchmarks/denoise_vs_bake_log.py measures the same on a real bake instead.

Run from the repository root (heavy):
    flock /tmp/jaxlm-heavy.lock python -m benchmarks.denoise_vs_lighting [--lighting-subset 0.01]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from jaxlm.contracts.channels import CHANNELS, CONFIGS, map_columns
from jaxlm.studies.bake_noise import SKY, SUN, denoise_seconds, light, prepare
from jaxlm.reference.scenes import REPOSITORY, SHARED_LEVEL

RESOLUTION, SPP = 3500, 64


def lighting_estimate(scene, tracer, samples, subset: float, batches: int) -> tuple[float, float, float]:
    """(seconds, standard error, share of texels lit) of the SPP-sample lighting of every
    texel, estimated from a seeded random `subset` of them lit in `batches` batches."""
    n = len(samples.position)
    idx = np.sort(np.random.default_rng(0).choice(n, size=max(batches, int(subset * n)), replace=False))
    per_texel = []
    for part in np.array_split(idx, batches):
        seconds = light(scene, tracer, samples.take(part), SPP, seed=0)[1]
        per_texel.append(seconds / len(part))
        print(f"  {SPP}-spp lighting of {len(part):,} random texels: {seconds:.1f} s "
              f"({1e3 * per_texel[-1]:.3f} ms/texel)", flush=True)
    per_texel = np.asarray(per_texel)
    error = per_texel.std(ddof=1) / np.sqrt(batches) * n if batches > 1 else float("nan")
    return per_texel.mean() * n, error, len(idx) / n


def stand_in_texels(samples) -> np.ndarray:
    """float32 (N, 30) noisy stand-in maps (gamma noise around 1; dir: the samples' normals)."""
    texels = np.random.default_rng(0).gamma(25.0, 1 / 25.0, (len(samples.position), len(CHANNELS)))
    texels = texels.astype(np.float32)
    for config in CONFIGS:
        texels[:, map_columns(config, "dir")] = samples.normal
    return texels


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--lighting-subset", type=float, default=0.01,
                   help="share of the 3500² texels whose lighting is timed")
    p.add_argument("--subset-batches", type=int, default=8,
                   help="batches of that subset (their spread gives the standard error)")
    p.add_argument("--smooth", action=argparse.BooleanOptionalAction, default=True,
                   help="the edge-aware smoothing after OIDN (jaxlm.baker.denoise.smooth_charts)")
    args = p.parse_args()

    d = {"meshes": [{"path": str(SHARED_LEVEL), "albedo": [0.64, 0.64, 0.64]}], "lights": [SUN, SKY],
         "bake": {"resolution": RESOLUTION, "bounces": 1, "samples": SPP, "seed": 0}}
    t0 = time.perf_counter()
    scene, tracer, samples, _ = prepare(d, REPOSITORY)
    print(f"\nmonastery {RESOLUTION}²: {len(samples.position):,} texels, atlas {samples.atlas_size} "
          f"(unwrap + rasterize {time.perf_counter() - t0:.1f} s)", flush=True)
    bake, error, share = lighting_estimate(scene, tracer, samples, args.lighting_subset, args.subset_batches)
    seconds = denoise_seconds(stand_in_texels(samples), samples, args.smooth, f"denoise at {RESOLUTION}²")
    print(f"  {SPP}-spp lighting at {RESOLUTION}², from the {100 * share:.2f}% subset: {bake:.0f} s "
          f"± {error:.0f} s (1 s.e.); denoising adds {100 * seconds / bake:.1f}% "
          f"(goal <= 30%: {'met' if seconds <= 0.3 * bake else 'NOT met'})")


if __name__ == "__main__":
    main()
