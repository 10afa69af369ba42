"""The denoiser in bands of atlas rows against the whole atlas at once: time, peak memory and
bytes, in the same run (issue 16: the denoiser, not the tracer, set the GI bake's peak).

The monastery is unwrapped and rasterized at `--size`² once (its real charts, normals and RNM
bases); the sampled light is a noisy stand-in with a stand-in measured noise (as
benchmarks/denoise_vs_lighting.py: the denoiser's time and memory depend on the atlas, not on
the values), so the default, noise-guided path runs. Each run is its own subprocess, alternating
"whole" (jaxlm.baker.denoise.denoise_lighting with one band: the whole atlas at once, as before
the bands) and "bands" (the default BAND_TEXELS), `--repeats` times; each prints the denoiser's
wall seconds, the peak resident memory it added (sampled every 10 ms, over the process's
resident memory just before it) and a hash of its output. Goals: the same bytes, and a peak
that does not grow with the atlas (compare two `--size`s).

Run from the repository root (heavy):
    flock /tmp/jaxlm-heavy.lock python -m benchmarks.denoise_bands [--size 2048] [--repeats 1]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from jaxlm.reference.scenes import REPOSITORY, SHARED_LEVEL

STAND_IN_NOISE = 0.05    # the stand-in's standard error, relative to each value


def resident_bytes() -> int:
    """This process's resident memory now, in bytes (/proc/self/statm)."""
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class PeakMemory:
    """The highest resident memory seen while the block runs, sampled every `every` seconds."""

    def __init__(self, every: float = 0.01):
        self.every, self.peak, self._done = every, 0, threading.Event()

    def _watch(self) -> None:
        while not self._done.wait(self.every):
            self.peak = max(self.peak, resident_bytes())

    def __enter__(self) -> "PeakMemory":
        self.start = self.peak = resident_bytes()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        self._thread.join()
        self.peak = max(self.peak, resident_bytes())


def prepare_atlas(size: int, path: Path) -> int:
    """Unwrap and rasterize the monastery at size²; save the samples' atlas arrays to path
    (.npz: normal, basis, texel_xy, atlas_size, chart). Returns the texel count."""
    from jaxlm.studies.bake_noise import SKY, SUN, prepare

    d = {"meshes": [{"path": str(SHARED_LEVEL), "albedo": [0.64, 0.64, 0.64]}], "lights": [SUN, SKY],
         "bake": {"resolution": size, "bounces": 1, "samples": 64, "seed": 0}}
    _, _, samples, _ = prepare(d, REPOSITORY)
    np.savez(path, normal=samples.normal, basis=samples.basis, texel_xy=samples.texel_xy,
             atlas_size=np.asarray(samples.atlas_size), chart=samples.extra["chart"])
    return len(samples.normal)


def stand_in(atlas: dict):
    """(Lighting, samples namespace) of noisy stand-in sampled light on the saved atlas."""
    from types import SimpleNamespace

    from jaxlm.baker.lighting import Lighting
    from jaxlm.contracts.channels import CHANNELS, CONFIGS, map_columns

    n = len(atlas["normal"])
    stochastic = np.random.default_rng(0).gamma(25.0, 1 / 25.0, (n, len(CHANNELS))).astype(np.float32)
    for config in CONFIGS:
        stochastic[:, map_columns(config, "dir")] = atlas["normal"]
    lighting = Lighting(texels=stochastic, delta=np.zeros_like(stochastic), stochastic=stochastic,
                        rays={}, culled={}, plan=None, variance=(STAND_IN_NOISE * stochastic) ** 2)
    samples = SimpleNamespace(normal=atlas["normal"], basis=atlas["basis"], texel_xy=atlas["texel_xy"],
                              atlas_size=tuple(int(v) for v in atlas["atlas_size"]),
                              extra={"chart": atlas["chart"]})
    return lighting, samples


def child(path: str, band_texels: int) -> dict:
    """One denoise of the saved atlas's stand-in in bands of band_texels."""
    from jaxlm.baker.denoise import denoise_lighting

    with np.load(path) as f:
        atlas = {k: f[k] for k in f.files}
    lighting, samples = stand_in(atlas)
    with PeakMemory() as memory:
        t0 = time.perf_counter()
        texels = denoise_lighting(lighting, samples, progress=False, band_texels=band_texels)
        seconds = time.perf_counter() - t0
    return {"seconds": seconds, "added_gb": (memory.peak - memory.start) / 2 ** 30,
            "before_gb": memory.start / 2 ** 30, "sha256": hashlib.sha256(texels.tobytes()).hexdigest()[:16],
            "parts": {k[len("denoise."):]: round(v, 1) for k, v in lighting.timings.items()
                      if k.startswith("denoise.")}}


def main() -> int:
    from jaxlm.baker.denoise import BAND_TEXELS

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=2048, help="atlas side (the monastery's GI bake: 3500)")
    p.add_argument("--repeats", type=int, default=1, help="runs of each, alternated (medians)")
    p.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child(args.child[0], int(args.child[1]))))
        return 0
    if args.size < 64 or args.repeats < 1:
        p.error("--size must be >= 64 and --repeats >= 1")
    print(f"denoise in bands: monastery {args.size}²; load average {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "atlas.npz"
        t0 = time.perf_counter()
        n = prepare_atlas(args.size, path)
        print(f"  {n:,} texels (unwrap + rasterize {time.perf_counter() - t0:.0f} s)", flush=True)
        runs = {"whole": [], "bands": []}
        for _ in range(args.repeats):
            for name, band in (("whole", 1 << 62), ("bands", BAND_TEXELS)):
                proc = subprocess.run([sys.executable, "-m", "benchmarks.denoise_bands", "--child", str(path),
                                       str(band)], capture_output=True, text=True)
                if proc.returncode != 0:
                    print(f"{name}: failed\n{proc.stderr[-3000:]}")
                    return 1
                run = json.loads(proc.stdout.strip().splitlines()[-1])
                runs[name].append(run)
                print(f"  {name:<5} {run['seconds']:7.1f} s, peak +{run['added_gb']:.2f} GB over "
                      f"{run['before_gb']:.2f} GB, output {run['sha256']} ({run['parts']}); load average "
                      f"{os.getloadavg()[0]:.2f}", flush=True)
    med = {k: {m: statistics.median(r[m] for r in v) for m in ("seconds", "added_gb")} for k, v in runs.items()}
    same = len({r["sha256"] for v in runs.values() for r in v}) == 1
    print(f"bands of {BAND_TEXELS:,} texels against the whole atlas (medians of {args.repeats}): time "
          f"{med['bands']['seconds'] / med['whole']['seconds']:.2f}x, added peak {med['bands']['added_gb']:.2f} "
          f"against {med['whole']['added_gb']:.2f} GB ({med['bands']['added_gb'] / med['whole']['added_gb']:.2f}x); "
          f"same bytes: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
