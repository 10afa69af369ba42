"""Texel merging: group texels whose every channel lies within the rule of the group mean.

`merge(texels, method=...)` runs one of:
- "fast": kmeans++ clusters, coarse log-space buckets, the rule applied inside them in
  parallel jitted rounds (fast.py); the default, for up to 12 M+ texels.
- "exact": the study's greedy merge on per-channel sorted arrays (exact.py), the reference.
- "kmeans-exact": the study's fast method, kmeans++ clusters then the exact merge per
  cluster (for comparison in benchmarks/merge.py);
- "grid": the fast merge with buckets that are valid by construction (cell width <= 1 in
  the rule's log space), so its rounds never reject a candidate (a faster, coarser front).
Every method's output is validated against the rule (criterion.py) before it is returned,
as a `jaxlm.contracts.merged.Merged`. `merge_file(baked, output, ...)` is the `jaxlm merge`
stage: read, merge, write; with a coordinator it runs as one of several jax.distributed
processes (devices.py).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from tqdm import tqdm

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import check_finite
from jaxlm.contracts.merged import Merged
from jaxlm.contracts.stages import Stages
from jaxlm.merging import criterion, devices, exact, fast, kmeans
from jaxlm.merging.criterion import DEFAULT_ABS_TOL, DEFAULT_EPS

METHODS = ("fast", "exact", "kmeans-exact", "grid")   # the one list: CLI, optimize, studies
DEFAULT_MAX_CLUSTER_SIZE = 100_000  # the study's cluster cap
GRID_PASSES = tuple((fast.grid.VALID_WIDTH, 1) for _ in range(4))

__all__ = ["merge", "merge_file", "Merged", "METHODS", "DEFAULT_EPS", "DEFAULT_ABS_TOL", "DEFAULT_MAX_CLUSTER_SIZE"]


def check_texels(texels) -> np.ndarray:
    """float32 (N, C) texels or a JaxlmError naming the problem (shape, dtype, NaN/Inf)."""
    texels = np.asarray(texels)
    if texels.ndim != 2:
        raise JaxlmError(f"texels must have shape (N, C), got {texels.shape}")
    if not np.issubdtype(texels.dtype, np.floating):
        raise JaxlmError(f"texels must be floating point, got {texels.dtype}")
    texels = np.ascontiguousarray(texels, np.float32)
    if texels.size:  # io.check_finite cannot reshape an empty array
        check_finite(texels, "texels")
    return texels


def kmeans_exact_merge(texels: np.ndarray, *, eps: float, abs_tol: float, seed: int, max_cluster_size: int,
                       progress: bool = True, stats: dict | None = None, stages: Stages | None = None) -> np.ndarray:
    """int32 (N,): the study's fast method, the exact merge inside each kmeans++ cluster.
    stats receives the cluster count; stages times "kmeans" and "exact"."""
    stats = {} if stats is None else stats
    stages = Stages() if stages is None else stages
    n = len(texels)
    with stages.stage("kmeans"):
        label = kmeans.cluster(texels, k=-(-n // max_cluster_size), max_size=max_cluster_size,
                               eps=eps, abs_tol=abs_tol, seed=seed) if n else np.zeros(0, np.int32)
    stats["clusters"] = int(label.max()) + 1 if n else 0
    with stages.stage("exact"):
        group = np.zeros(n, np.int64)
        order = np.argsort(label, kind="stable")
        bounds = np.searchsorted(label[order], np.arange(stats["clusters"] + 1))
        next_id = 0
        for c in tqdm(range(stats["clusters"]), desc="exact per cluster", disable=None if progress else True):
            rows = order[bounds[c]:bounds[c + 1]]
            sub = exact.exact_merge(texels[rows], eps=eps, abs_tol=abs_tol, seed=seed + c, progress=False)
            group[rows] = next_id + sub
            next_id += int(sub.max()) + 1 if len(sub) else 0
    return criterion.compact(group)


def check_options(method: str, eps: float, abs_tol: float, seed: int,
                  max_cluster_size: int = DEFAULT_MAX_CLUSTER_SIZE) -> tuple[float, float]:
    """Validate the merge options (JaxlmError naming the bad one); returns (eps, abs_tol)."""
    eps, abs_tol = criterion.check_params(eps, abs_tol)
    if method not in METHODS:
        raise JaxlmError(f"unknown merge method '{method}' (choose from {', '.join(METHODS)})")
    if int(max_cluster_size) < 1:
        raise JaxlmError(f"max_cluster_size must be >= 1, got {max_cluster_size}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 32:
        raise JaxlmError(f"seed must be an integer in [0, 2**32), got {seed!r}")
    return eps, abs_tol


def merge(texels, *, method: str = "fast", eps: float = DEFAULT_EPS, abs_tol: float = DEFAULT_ABS_TOL,
          seed: int = 0, max_cluster_size: int = DEFAULT_MAX_CLUSTER_SIZE, progress: bool = True,
          on_stage: Callable[[str, float], None] | None = None) -> Merged:
    """Merge texels float32 (N, C) (or a Baked's) into groups that satisfy the rule; see the
    module docstring. stats["timings"] holds each stage's seconds; on_stage(name, seconds)
    is called as each ends.

    Same input and seed give the same bytes. Raises JaxlmError for bad texels or options.
    """
    eps, abs_tol = check_options(method, eps, abs_tol, seed, max_cluster_size)
    texels = check_texels(texels.texels if isinstance(texels, Baked) else texels)
    n = len(texels)
    stages = Stages(on_stage=on_stage)
    stats = {"method": method, "eps": eps, "abs_tol": abs_tol, "seed": int(seed), "timings": stages.seconds}
    means = None
    if method == "exact":
        group = stages.run("exact", exact.exact_merge, texels, eps=eps, abs_tol=abs_tol, seed=seed, progress=progress)
    elif method in ("fast", "grid"):
        passes = GRID_PASSES if method == "grid" else fast.DEFAULT_PASSES
        group, means = fast.fast_merge(texels, eps=eps, abs_tol=abs_tol, seed=seed, max_cluster_size=int(max_cluster_size),
                                       passes=passes, progress=progress, stats=stats, stages=stages)
    else:
        group = kmeans_exact_merge(texels, eps=eps, abs_tol=abs_tol, seed=seed, max_cluster_size=int(max_cluster_size),
                                   progress=progress, stats=stats, stages=stages)
    with stages.stage("means"):
        if means is None:
            means = criterion.group_means(texels, group, int(group.max()) + 1 if n else 0)
        merged = means.astype(np.float32)
    stats["timings"]["total"] = stages.total()
    m = len(merged)
    stats.update(N=n, M=m, reduction=(1.0 - m / n) if n else 0.0)
    return Merged(group.astype(np.int32), merged.reshape(m, texels.shape[1]), eps, abs_tol, stats,
                  source=f"the {method} merge")


def merge_file(baked: str, output: str, *, method: str = "fast", eps: float = DEFAULT_EPS,
               abs_tol: float = DEFAULT_ABS_TOL, seed: int = 0, max_cluster_size: int = DEFAULT_MAX_CLUSTER_SIZE,
               coordinator: str | None = None, num_processes: int = 1, process_id: int = 0,
               coordinator_timeout_s: int = devices.DEFAULT_TIMEOUT_S, progress: bool = True) -> Merged:
    """Merge the texels of a baked.npz and write merged.npz (group, merged, eps, abs_tol, stats_json).

    With a coordinator HOST:PORT this process joins a jax.distributed cluster of
    num_processes (it must not have used JAX yet): every process reads `baked` and runs
    the same merge over the devices of all of them, and process 0 alone writes `output`
    (atomically). Returns the result (the same in every process).
    """
    eps, abs_tol = check_options(method, eps, abs_tol, seed, max_cluster_size)  # before reading a big file
    devices.initialize(coordinator, num_processes, process_id, coordinator_timeout_s)
    result = merge(Baked.load(baked), method=method, eps=eps, abs_tol=abs_tol, seed=seed,
                   max_cluster_size=max_cluster_size, progress=progress and devices.is_writer())
    stats = result.stats
    stats["processes"] = int(num_processes)
    if devices.is_writer():
        result.save(output)
    return result
