"""What denoising adds to a real bake: the bake's denoise stage re-timed on that bake's atlas
(its charts, normals, coverage) against the stage times its `jaxlm bake` log printed (a
measurement, not an extrapolation like benchmarks/denoise_vs_lighting.py's).

baked.npz keeps only the final texels, not the sampled part apart: they stand in for it (the
denoiser's time depends on the atlas and the maps, not on the values).

Run from the repository root, e.g. on a 64-sample 3500² GI bake of the full level:
    python -m benchmarks.denoise_vs_bake_log BAKED.npz --bake-log LOG [--no-smooth]
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from types import SimpleNamespace

from jaxlm.contracts.baked import Baked
from jaxlm.studies.bake_noise import denoise_seconds


def logged_stages(log_path: Path | None) -> dict[str, float]:
    """stage -> seconds from the last 'stages:' line of a `jaxlm bake` log ({} if none)."""
    if log_path is None or not log_path.exists():
        return {}
    lines = [ln for ln in log_path.read_text().splitlines() if ln.startswith("stages:")]
    return {k: float(v) for k, v in re.findall(r"(\w+) ([\d.]+) s", lines[-1])} if lines else {}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("baked", type=Path, metavar="BAKED.npz", help="the bake whose atlas is denoised")
    p.add_argument("--bake-log", type=Path, metavar="LOG", help="its `jaxlm bake` log, for the stage times")
    p.add_argument("--smooth", action=argparse.BooleanOptionalAction, default=True,
                   help="the edge-aware smoothing after OIDN (jaxlm.baker.denoise.smooth_charts)")
    args = p.parse_args()

    baked = Baked.load(args.baked)
    samples = SimpleNamespace(texel_xy=baked.texel_xy, normal=baked.normal,
                              atlas_size=tuple(int(v) for v in baked.atlas_size), extra={"chart": baked.chart})
    print(f"\n{args.baked.name}: {len(baked):,} texels, atlas {samples.atlas_size}", flush=True)
    seconds = denoise_seconds(baked.texels, samples, args.smooth, "denoise stage re-timed")
    stages = logged_stages(args.bake_log)
    if not stages:
        print(f"  no 'stages:' line in {args.bake_log}: no bake time to compare with")
        return
    bake = sum(v for k, v in stages.items() if k not in ("denoise", "total"))
    print(f"  that bake's log: lighting {stages.get('lighting', 0):.1f} s, its own denoise stage "
          f"{stages.get('denoise', 0):.1f} s, the bake without it {bake:.1f} s")
    print(f"  denoising (re-timed) adds {100 * seconds / bake:.0f}% to the bake "
          f"(goal <= 30%: {'met' if seconds <= 0.3 * bake else 'NOT met'})")


if __name__ == "__main__":
    main()
