"""One merge configuration (data set, method) timed in its own process, so that its peak
resident memory (ru_maxrss) is its own: benchmarks/merge.py's rows and the merge fronts of
notebooks/accuracy_vs_time.

`run_config` starts `python -m jaxlm.studies.merge_runs SPEC METHOD REPEATS`, which prints
`worker`'s figures as one JSON line. Runs on HEAVY_N or more texels first take the machine's
heavy-work lock (HeavyLock), which the other heavy jobs here take with `flock`.
"""

from __future__ import annotations

import argparse
import fcntl
import functools
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

HEAVY_LOCK = "/tmp/jaxlm-heavy.lock"
HEAVY_N = 4_000_000
# One JAX CPU device per core, so that shard_map spreads the clusters' buckets over all of them.
XLA_FLAGS = f"--xla_force_host_platform_device_count={os.cpu_count()}"


def load(spec: str) -> np.ndarray:
    """float32 (N, 30) texels of a data set: a baked.npz path, 'path@N' (its first N texels: a
    few whole charts) or 'synthetic:N' (jaxlm.merging.synthetic)."""
    if spec.startswith("synthetic:"):
        from jaxlm.merging.synthetic import lightmap_texels
        return lightmap_texels(int(spec.split(":")[1]), seed=1)
    path, _, first = spec.partition("@")
    with np.load(path) as f:  # only the texels: the run measures the merge
        texels = f["texels"]
    return np.ascontiguousarray(texels[:int(first)]) if first else texels


def worker(spec: str, method: str, repeats: int) -> dict:
    """Merge data set `spec` with `method` (default rule, seed 0) `repeats` times in this
    process: N, M, reduction, cold (first run) and time (median of the others) in seconds,
    peak_bytes (this process), input_bytes, violations of the rule, the last run's timings."""
    from jaxlm.merging import criterion, merge

    texels = load(spec)
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = merge(texels, method=method, seed=0, progress=False)
        times.append(time.perf_counter() - t)
    v = criterion.validate(texels, result.group, result.eps, result.abs_tol, merged=result.merged)
    return dict(N=len(texels), M=len(result.merged), reduction=result.reduction, cold=times[0],
                time=statistics.median(times[1:]) if len(times) > 1 else times[0],
                peak_bytes=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                input_bytes=texels.nbytes, violations=v.count + len(v.problems),
                timings={k: round(s, 3) for k, s in result.stats["timings"].items()})


class HeavyLock:
    """HEAVY_LOCK, taken on the first heavy run and held until the process ends."""

    def __init__(self):
        self.file = None

    def take(self) -> None:
        if self.file is None:
            self.file = open(HEAVY_LOCK, "w")
            fcntl.flock(self.file, fcntl.LOCK_EX)


@functools.cache
def heavy_lock() -> HeavyLock:
    """The process's one HeavyLock: take() it first to hold it for a whole run."""
    return HeavyLock()


def run_config(spec: str, method: str, repeats: int, n_hint: int) -> dict:
    """`worker` in a subprocess on JAX's CPU devices (under heavy_lock() when n_hint, the
    expected texel count, is HEAVY_N or more): its dict, or {"error": its last stderr line}."""
    if n_hint >= HEAVY_N:
        heavy_lock().take()
    cmd = [sys.executable, "-m", __spec__.name, spec, method, str(repeats)]
    out = subprocess.run(cmd, capture_output=True, text=True,
                         env=dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=XLA_FLAGS))
    if out.returncode != 0:
        return dict(error=out.stderr.strip().splitlines()[-1] if out.stderr.strip() else f"exit {out.returncode}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description="Print worker(SPEC, METHOD, REPEATS) as one JSON line.")
    p.add_argument("spec")
    p.add_argument("method")
    p.add_argument("repeats", type=int)
    args = p.parse_args()
    print(json.dumps(worker(args.spec, args.method, args.repeats)))


if __name__ == "__main__":
    main()
