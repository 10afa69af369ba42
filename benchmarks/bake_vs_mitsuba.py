"""The baker against Mitsuba 3: median relative error of b_k per scene, config and effect.

Runs the cases of jaxlm.reference.cases (the Cornell box and a yard scene: delta lights,
area light, sky, one bounce; denoiser off) on up to --max-texels of each bake's own samples,
with --spp-scale times the tests' reference samples per texel and effect, and prints per case and config: the worst
median relative error over the 9 (b_k, RGB) channels against the issue's tolerance, the largest
|mean ratio - 1|, the texels compared and the dark ones, bake and reference times.
The cases include the shared 125k-triangle level (monastery-delta, at 512^2, when
../shared/scenes is present); --denoised adds the Cornell box bake with the denoiser on.

Run from the repository root: flock /tmp/jaxlm-heavy.lock python -m benchmarks.bake_vs_mitsuba
     [--max-texels 4000] [--spp-scale 2] [--skip-monastery] [--denoised]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from jaxlm.reference.cases import CASES, DELTA_TOL, SAMPLED_TOL, bake_case, evaluate, subset


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-texels", type=int, default=4000, help="texels compared per case (seeded subset)")
    ap.add_argument("--spp-scale", type=int, default=2,
                    help="reference samples per texel and effect: this times the case's (as in the tests)")
    ap.add_argument("--skip-monastery", action="store_true", help="leave out the 125k-triangle level")
    ap.add_argument("--denoised", action="store_true", help="also the Cornell box with the denoiser on")
    args = ap.parse_args()

    runs = [(name, name, {}) for name, case in CASES.items()
            if not (case.requires and (args.skip_monastery or not case.requires.is_file()))]
    if args.denoised:
        runs.append(("cornell-area-bounce+denoise", "cornell-area-bounce", {"denoise": True}))

    header = (f"{'case':<28}{'cfg':<5}{'texels':>8}{'tol':>6}{'median err':>12}{'|ratio-1|':>11}"
              f"{'dark':>7}{'ref spp':>8}{'bake s':>8}{'ref s':>8}  verdict")
    print(header)
    print("-" * len(header))
    for label, name, overrides in runs:
        start = time.perf_counter()
        baked = bake_case(name, **overrides)
        bake_s = time.perf_counter() - start
        idx = subset(len(baked), args.max_texels)
        tol = CASES[name].tol
        spp = CASES[name].ref_spp * args.spp_scale
        for config, r in evaluate(baked, idx, spp).items():
            c = r.comparison
            if not np.any(r.reference > 0):
                verdict = "ok (black)" if not np.any(r.baker) else "FAIL (baker lit, Mitsuba black)"
                print(f"{label:<28}{config:<5}{len(idx):>8}{tol:>6.0%}{'-':>12}{'-':>11}"
                      f"{int(c.n_dark.max()):>7}{spp:>8}{bake_s:>8.1f}{r.seconds:>8.1f}  {verdict}")
                continue
            worst = c.worst()
            bias = float(np.nanmax(np.abs(c.mean_ratio - 1)))
            verdict = "ok" if worst <= tol else "FAIL"
            print(f"{label:<28}{config:<5}{len(idx):>8}{tol:>6.0%}{worst:>12.3%}{bias:>11.3%}"
                  f"{int(c.n_dark.max()):>7}{spp:>8}{bake_s:>8.1f}{r.seconds:>8.1f}  {verdict}")
    print(f"\nmedian err: worst over b0..b2 x RGB of the median |baker - ref| / ref (ref not ~0);"
          f" tolerances {DELTA_TOL:.0%} delta, {SAMPLED_TOL:.0%} sampled. |ratio-1|: worst"
          f" |Σ baker / Σ ref - 1|. dark: texels where ref ~0.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
