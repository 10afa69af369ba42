"""Benchmark of the texel merges on real monastery bakes: reduction, time, peak memory, violations.

    python benchmarks/merge.py [--data-dir /work/bench_data] [--repeats 3] [--skip-big]

Each (data set, method) runs in its own subprocess, so that its peak resident memory
(ru_maxrss) is its own; runs on 4 M+ texels take /tmp/jaxlm-heavy.lock first. Exact and fast
meet on monastery_900 and monastery_1600 (215k and 1.04 M texels: `jaxlm bake
benchmarks/scenes/monastery.json --resolution R -o DATA_DIR/monastery_R.npz`); the 12 M
goal is checked on monastery_4800 (13.3 M texels). Times are
wall seconds: "cold" is the first call (jit compilation included), "time" the median of
the warm repeats. "vs exact" is the reduction divided by the exact merge's on the same
data. Methods:
- exact: the study's algorithm (the reference);
- fast: jaxlm's default fast merge;
- kmeans-exact: the study's fast method (kmeans++ clusters, exact merge per cluster);
- grid: the fast merge with buckets that are valid by construction (cell width <= 1 in u)
  instead of coarse buckets plus the rule: the alternative that lost.
Synthetic rows (jaxlm.merge.synthetic) are extra and labelled so.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HEAVY_LOCK = "/tmp/jaxlm-heavy.lock"
HEAVY_N = 4_000_000
GOAL_N, GOAL_SECONDS, GOAL_PEAK_RATIO = 12_000_000, 60.0, 4.0  # issue 3's goal for 12 M texels
# One JAX CPU device per core, so that shard_map spreads the clusters' buckets over both.
XLA_FLAGS = f"--xla_force_host_platform_device_count={os.cpu_count()}"


def load(spec: str) -> np.ndarray:
    """float32 (N, 30) texels of a data set: a baked.npz path, 'path@N' or 'synthetic:N'."""
    if spec.startswith("synthetic:"):
        from jaxlm.merge.synthetic import lightmap_texels
        return lightmap_texels(int(spec.split(":")[1]), seed=1)
    path, _, first = spec.partition("@")  # "baked.npz@N": its first N texels (a few whole charts)
    with np.load(path) as f:  # only the texels: the benchmark measures the merge
        texels = f["texels"]
    return np.ascontiguousarray(texels[:int(first)]) if first else texels


def worker(spec: str, method: str, repeats: int) -> dict:
    """Run one merge configuration `repeats` times in this process and describe it."""
    from jaxlm.merge import DEFAULT_MAX_CLUSTER_SIZE, MergeResult, criterion, fast, merge
    texels = load(spec)

    def run():
        if method != "grid":
            return merge(texels, method=method, seed=0, progress=False)
        stats = {"eps": criterion.DEFAULT_EPS, "abs_tol": criterion.DEFAULT_ABS_TOL}
        group, means = fast.fast_merge(texels, eps=stats["eps"], abs_tol=stats["abs_tol"], seed=0,
                                max_cluster_size=DEFAULT_MAX_CLUSTER_SIZE, progress=False, stats=stats,
                                passes=tuple((fast.grid.VALID_WIDTH, 1) for _ in range(4)))
        merged = means.astype(np.float32)
        stats.update(M=len(merged), reduction=1 - len(merged) / len(texels))
        return MergeResult(group, merged, stats)

    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - t)
    v = criterion.validate(texels, result.group, result.stats["eps"], result.stats["abs_tol"], merged=result.merged)
    return dict(N=len(texels), M=result.stats["M"], reduction=result.stats["reduction"], cold=times[0],
                time=statistics.median(times[1:]) if len(times) > 1 else times[0],
                peak_bytes=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                input_bytes=texels.nbytes, violations=v.count + len(v.problems),
                timings={k: round(s, 3) for k, s in result.stats["timings"].items()})


class HeavyLock:
    """/tmp/jaxlm-heavy.lock, taken on the first heavy run and held until the benchmark ends."""

    def __init__(self):
        self.file = None

    def take(self) -> None:
        if self.file is None:
            self.file = open(HEAVY_LOCK, "w")
            fcntl.flock(self.file, fcntl.LOCK_EX)


def run_config(spec: str, method: str, repeats: int, n_hint: int, lock: HeavyLock) -> dict:
    """The worker in a subprocess (under the heavy lock for big inputs); its JSON result."""
    if n_hint >= HEAVY_N:
        lock.take()
    cmd = [sys.executable, __file__, "--worker", spec, method, str(repeats)]
    out = subprocess.run(cmd, capture_output=True, text=True,
                         env=dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=XLA_FLAGS))
    if out.returncode != 0:
        return dict(error=out.stderr.strip().splitlines()[-1] if out.stderr.strip() else f"exit {out.returncode}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", default="/work/bench_data")
    ap.add_argument("--repeats", type=int, default=3, help="runs per configuration (the first one is cold)")
    ap.add_argument("--skip-big", action="store_true", help="leave out the 12 M rows")
    ap.add_argument("--big-only", action="store_true", help="only the 12 M rows")
    ap.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        spec, method, repeats = args.worker
        print(json.dumps(worker(spec, method, int(repeats))))
        return
    data = Path(args.data_dir)
    configs = []  # (label, spec, N hint, methods)
    if not args.big_only:
        for name, n_hint in (("monastery_900", 215_000), ("monastery_1600", 1_050_000)):
            if (data / f"{name}.npz").is_file():
                configs.append((name, str(data / f"{name}.npz"), n_hint, ("exact", "fast", "kmeans-exact", "grid")))
        configs.append(("synthetic 1M", "synthetic:1000000", 1_000_000, ("exact", "fast", "kmeans-exact")))
        if (data / "monastery_3500.npz").is_file():  # a light stand-in while the heavy lock is busy
            configs.append(("m3500[:2M]", f"{data / 'monastery_3500.npz'}@2000000", 2_000_000, ("fast",)))
    if not args.skip_big:
        for name, n_hint in (("monastery_4800", 13_000_000), ("monastery_3500", 6_500_000)):
            if (data / f"{name}.npz").is_file():
                configs.append((name, str(data / f"{name}.npz"), n_hint, ("fast",)))
        configs.append(("synthetic 12M", "synthetic:12000000", 12_000_000, ("fast",)))
    header = (f"{'data':<15} {'N':>10} {'method':<13} {'M':>10} {'reduction':>9} {'vs exact':>8} "
              f"{'time s':>8} {'cold s':>8} {'peak GB':>8} {'peak/in':>8} {'viol':>5}")
    print(header)
    print("-" * len(header))
    lock = HeavyLock()
    for label, spec, n_hint, methods in configs:
        exact_reduction = None
        for method in methods:
            r = run_config(spec, method, 1 if method in ("exact", "kmeans-exact") else args.repeats, n_hint, lock)
            if "error" in r:
                print(f"{label:<15} {'':>10} {method:<13} error: {r['error']}")
                continue
            if method == "exact":
                exact_reduction = r["reduction"]
            vs = f"{r['reduction'] / exact_reduction:8.4f}" if exact_reduction else f"{'-':>8}"
            print(f"{label:<15} {r['N']:>10} {method:<13} {r['M']:>10} {100 * r['reduction']:8.2f}% {vs} "
                  f"{r['time']:8.2f} {r['cold']:8.2f} {r['peak_bytes'] / 1e9:8.2f} "
                  f"{r['peak_bytes'] / r['input_bytes']:8.2f} {r['violations']:>5}", flush=True)
            print(f"{'':<15} stages: {r['timings']}", flush=True)
            if method == "fast" and r["N"] >= GOAL_N and not label.startswith("synthetic"):
                ratio = r["peak_bytes"] / r["input_bytes"]
                met = r["time"] <= GOAL_SECONDS and ratio <= GOAL_PEAK_RATIO and r["violations"] == 0
                print(f"{'':<15} goal (>= 12 M texels: <= {GOAL_SECONDS:.0f} s, peak <= {GOAL_PEAK_RATIO:.0f}x input, "
                      f"0 violations): {'met' if met else 'NOT met'} ({r['time']:.1f} s, {ratio:.2f}x, "
                      f"{r['violations']} violations)", flush=True)


if __name__ == "__main__":
    main()
