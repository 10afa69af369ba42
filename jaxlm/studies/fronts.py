"""Accuracy against time, for notebooks/accuracy_vs_time.ipynb: each stage's knobs measured
with the benchmarks' own code (benchmarks/merge.py runs the merges, benchmarks/optimize.py
scores block orders, benchmarks/bc6h.py draws the blocks and times, benchmarks/bake_noise.py
bakes at several sample counts or its JSON rows are read) or the library calls they time, so
no figure is typed by hand.
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import json
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from unittest import mock

import numpy as np

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def load_benchmark(name: str):
    """benchmarks/<name>.py as a module (benchmarks/ is scripts, not a package)."""
    key = f"jaxlm_benchmarks_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[key] = module
    return sys.modules[key]


@dataclass(frozen=True)
class Point:
    """One configuration of a stage: what it is, its wall time and its accuracy figure."""

    stage: str
    setting: str
    seconds: float
    value: float     # reduction (merge) or RMSLE (blocks, BC6H)


# ----------------------------------------------------------------------------- bake noise
# The keys of benchmarks/bake_noise.py's rows (its --json file is a list of them).
BAKE_NOISE_KEYS = ("scene", "spp", "denoise", "bake_s", "denoise_s", "noise", "bias", "merge", "texels")


def bake_noise_rows(resolution: int, samples: tuple[int, ...], ref_samples: int,
                    ref_spp: int = 0, ref_texels: int = 64) -> list[dict]:
    """benchmarks/bake_noise.py's run_scene on its Cornell GI scene (rect lamp + sky, 1 bounce)
    at `resolution`: one row per (samples, denoise) as its --json writes them, the
    `ref_samples` rows last (one seed, so no noise). ref_spp > 0 also measures the bias against
    Mitsuba 3 on `ref_texels` texels (else bias is None). The denoiser runs as the benchmark's
    default (OIDN + smoothing). It prints its table rows."""
    bench = load_benchmark("bake_noise")
    scene, tracer, atlas_samples, _ = bench.prepare(*bench.cornell_gi(resolution))
    bench.light(scene, tracer, atlas_samples, 1, seed=0)   # warm-up: compilation is not bake time
    args = argparse.Namespace(samples=list(samples), ref_samples=ref_samples, ref_spp=ref_spp,
                              ref_texels=ref_texels, smooth=True)
    # The benchmark caches its reference bakes in its BENCH_DATA: keep this small run's apart.
    with tempfile.TemporaryDirectory(prefix="jaxlm-bake-noise-") as tmp, \
            mock.patch.object(bench, "BENCH_DATA", Path(tmp)):
        return bench.run_scene("cornell", *bench.cornell_gi(resolution), args)


def read_bake_noise_rows(paths) -> tuple[list[dict], dict[str, Path]]:
    """The rows of benchmarks/bake_noise.py JSON files (`--json`) and the file each scene's
    rows came from: per scene, the most recently written file that holds it (a rerun of one
    scene replaces that scene only). Raises JaxlmError on a file that is not such a list."""
    from jaxlm.errors import JaxlmError

    rows, source = {}, {}
    for path in sorted(map(Path, paths), key=lambda p: p.stat().st_mtime):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise JaxlmError(f"{path}: not a bake_noise JSON file ({e})") from e
        if not isinstance(data, list) or not all(isinstance(r, dict) and set(BAKE_NOISE_KEYS) <= set(r)
                                                 for r in data):
            raise JaxlmError(f"{path}: expected a list of rows with keys {', '.join(BAKE_NOISE_KEYS)}")
        for scene in {r["scene"] for r in data}:
            rows[scene] = [r for r in data if r["scene"] == scene]
            source[scene] = path
    return [r for scene in sorted(rows) for r in rows[scene]], dict(sorted(source.items()))


def bake_noise_series(rows: list[dict], scene: str, denoise: bool) -> dict[str, np.ndarray]:
    """One scene's rows with the given denoise flag as float64 arrays by spp: spp, bake_s,
    noise (median relative noise, NaN on the one-seed reference rows), noise_rms, error
    (median relative error against the reference bake, NaN where absent: older rows have
    no "error"), bias (NaN where not measured) and merge (reduction)."""
    mine = sorted((r for r in rows if r["scene"] == scene and r["denoise"] == denoise),
                  key=lambda r: r["spp"])
    nan = float("nan")
    return {"spp": np.array([r["spp"] for r in mine], np.float64),
            "bake_s": np.array([r["bake_s"] for r in mine], np.float64),
            "noise": np.array([r["noise"][0] if r["noise"] else nan for r in mine], np.float64),
            "noise_rms": np.array([r["noise"][1] if r["noise"] else nan for r in mine], np.float64),
            "error": np.array([r["error"][0] if r.get("error") else nan for r in mine], np.float64),
            "bias": np.array([nan if r["bias"] is None else r["bias"] for r in mine], np.float64),
            "merge": np.array([r["merge"] for r in mine], np.float64)}


# ----------------------------------------------------------------------------- merge
MERGE_METHODS = ("exact", "kmeans-exact", "fast", "grid")


@functools.cache
def heavy_lock():
    """The process's one benchmarks/merge.py HeavyLock (/tmp/jaxlm-heavy.lock): merge fronts
    take it before their big runs and keep it; take() it first to hold it for a whole run."""
    return load_benchmark("merge").HeavyLock()


def merge_methods_front(spec: str, n: int, methods=MERGE_METHODS, repeats: int = 3) -> list[Point]:
    """benchmarks/merge.py's run_config for each method on data set `spec` (a baked.npz
    path): reduction against the median warm wall time, each in its own subprocess
    (`repeats` runs, the first one cold; with 1 the time is the cold run's)."""
    bench = load_benchmark("merge")
    points = []
    for method in methods:
        row = bench.run_config(spec, method, repeats, n, heavy_lock())
        if "error" in row:
            raise RuntimeError(f"benchmarks/merge.py {method} on {spec}: {row['error']}")
        points.append(Point("merge", method, row["time"], row["reduction"]))
    return points


def fast_settings_front(texels: np.ndarray, cluster_sizes: tuple[int, ...], repeats: int = 2) -> list[Point]:
    """jaxlm.merge.merge(method="fast") at several max_cluster_size settings, in this process."""
    from jaxlm.merge import merge

    median_time = load_benchmark("bc6h").median_time   # the benchmarks' timer: warm-up, then median
    points = []
    for size in cluster_sizes:
        seconds, result = median_time(lambda: merge(texels, method="fast", max_cluster_size=size,
                                                    progress=False), repeats)
        points.append(Point("merge", f"fast, clusters <= {size:,}", seconds, result.stats["reduction"]))
    return points


# ----------------------------------------------------------------------------- blocks
def block_front(texels: np.ndarray, group: np.ndarray, merged: np.ndarray,
                extra_passes: int = 3) -> list[Point]:
    """The block stage's steps: the unoptimized group order, the principal-axis median
    tree, then refinement passes one by one (jaxlm.blocks' defaults, then `extra_passes`
    more of the widest). Time is cumulative; RMSLE is benchmarks/optimize.py's
    lighting_rmsle (the eight lighting maps BC6H-encoded and decoded)."""
    from jaxlm.blocks import partition, surrogate
    from jaxlm.blocks.refine import DEFAULT_PASSES, refine_pass

    score = load_benchmark("optimize").lighting_rmsle
    m = len(merged)
    points = [Point("blocks", "sorted (group order)", 0.0,
                    score(merged, texels, group, partition.pad_order(np.arange(m))))]
    start = time.perf_counter()
    features = surrogate.error_space(merged)
    order = partition.pad_order(partition.median_split_order(
        partition.principal_components(features), progress=False))
    elapsed = time.perf_counter() - start
    points.append(Point("blocks", "median tree", elapsed, score(merged, texels, group, order)))
    passes = tuple(DEFAULT_PASSES) + (DEFAULT_PASSES[-1],) * extra_passes
    for k, (distance, offset) in enumerate(passes, start=1):
        order, stats = refine_pass(features, order, m // 16, distance=distance, offset=offset)
        elapsed += stats.seconds
        label = f"+ {k} refine pass{'es' if k > 1 else ''}"
        label += " (jaxlm's default)" if k == len(DEFAULT_PASSES) else ""
        points.append(Point("blocks", label, elapsed, score(merged, texels, group, order)))
    return points


# ----------------------------------------------------------------------------- BC6H
# The benchmark's refinement configurations, spelled out (the encoder's defaults may move).
BC6H_SETTINGS = {
    "PCA endpoints only": dict(iterations=0, polish_rounds=0, refine_steps=0),
    "closed form (PCA + 2 LS refits)": dict(iterations=2, polish_rounds=0, refine_steps=0),
    "LS + 2 polish rounds": dict(iterations=2, polish_rounds=2, refine_steps=0),
    "LS + polish + optax 4 steps": dict(iterations=2, polish_rounds=2, refine_steps=4),
    "LS + polish + optax 16 steps": dict(iterations=2, polish_rounds=2, refine_steps=16),
    "LS + polish + optax 64 steps": dict(iterations=2, polish_rounds=2, refine_steps=64),
}


def bc6h_front(baked_path: str, n_blocks: int, settings: dict[str, dict] = BC6H_SETTINGS,
               repeats: int = 2, seed: int = 0) -> tuple[list[Point], str]:
    """jaxlm.bc.bc6h encode (mode 11, UF16) at each setting on benchmarks/bc6h.py's
    lighting_blocks of the bake (the eight lighting maps pooled), timed by its median_time:
    encode seconds and the RMSLE (jaxlm.bc.rmsle) of the decoded blocks. Also the source."""
    from jaxlm.bc import bc6h, rmsle

    bench = load_benchmark("bc6h")
    blocks, source = bench.lighting_blocks(str(baked_path), n_blocks, seed)
    points = []
    for name, options in settings.items():
        seconds, data = bench.median_time(lambda: bc6h.encode(blocks, **options), repeats)
        points.append(Point("bc6h", name, seconds, rmsle(bc6h.decode(data).astype(np.float32), blocks)))
    return points, source


def pareto(points: list[Point], higher_is_better: bool) -> list[Point]:
    """The points no other point beats in both time and value, fastest first."""
    best, front = None, []
    for p in sorted(points, key=lambda p: (p.seconds, -p.value if higher_is_better else p.value)):
        if best is None or (p.value > best if higher_is_better else p.value < best):
            front.append(p)
            best = p.value
    return front
