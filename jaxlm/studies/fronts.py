"""Accuracy against time, stage by stage (notebooks/accuracy_vs_time.ipynb): each stage's knobs
measured with the code the benchmarks time (jaxlm.studies.merge_runs for the merges in their
own processes, bc_blocks for the blocks and their BC6H error, timing for the timer), so no
figure is typed by hand. The bake's noise against time is jaxlm.studies.bake_noise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.merging import METHODS
from jaxlm.studies.bc_blocks import lighting_blocks, lighting_rmsle
from jaxlm.studies.merge_runs import run_config
from jaxlm.studies.timing import median_time


@dataclass(frozen=True)
class Point:
    """One configuration of a stage: what it is, its wall time and its accuracy figure."""

    stage: str
    setting: str
    seconds: float
    value: float     # reduction (merge) or RMSLE (blocks, BC6H)


def merge_methods_front(spec: str, n: int, methods=METHODS, repeats: int = 3) -> list[Point]:
    """Each merge method on data set `spec` (a baked.npz path; n its texel count) in its own
    subprocess (merge_runs.run_config): reduction against the median warm wall time
    (`repeats` runs, the first one cold; with 1 the time is the cold run's)."""
    points = []
    for method in methods:
        row = run_config(spec, method, repeats, n)
        if "error" in row:
            raise RuntimeError(f"merge {method} on {spec}: {row['error']}")
        points.append(Point("merge", method, row["time"], row["reduction"]))
    return points


def fast_settings_front(texels: np.ndarray, cluster_sizes: tuple[int, ...], repeats: int = 2) -> list[Point]:
    """jaxlm.merging.merge(method="fast") of texels float32 (N, 30) at several max_cluster_size
    settings, in this process (median_time: one warm-up run, then the median)."""
    from jaxlm.merging import merge

    points = []
    for size in cluster_sizes:
        seconds, result = median_time(lambda: merge(texels, method="fast", max_cluster_size=size,
                                                    progress=False), repeats)
        points.append(Point("merge", f"fast, clusters <= {size:,}", seconds, result.reduction))
    return points


def block_front(texels: np.ndarray, group: np.ndarray, merged: np.ndarray,
                extra_passes: int = 3) -> list[Point]:
    """The block stage's steps on merged texels float32 (M, 30) of texels (N, 30) (group int
    (N,)): the unoptimized group order, the principal-axis median tree, then refinement passes
    one by one (jaxlm.blocks' defaults, then `extra_passes` more of the widest). Time is
    cumulative; the value is bc_blocks.lighting_rmsle (the eight lighting maps BC6H-encoded
    and decoded)."""
    from jaxlm.blocks import partition, surrogate
    from jaxlm.blocks.refine import DEFAULT_PASSES, refine_pass

    m = len(merged)
    points = [Point("blocks", "sorted (group order)", 0.0,
                    lighting_rmsle(merged, texels, group, partition.pad_order(np.arange(m))))]
    start = time.perf_counter()
    features = surrogate.error_space(merged)
    order = partition.pad_order(partition.median_split_order(
        partition.principal_components(features), progress=False))
    elapsed = time.perf_counter() - start
    points.append(Point("blocks", "median tree", elapsed, lighting_rmsle(merged, texels, group, order)))
    passes = tuple(DEFAULT_PASSES) + (DEFAULT_PASSES[-1],) * extra_passes
    for k, (distance, offset) in enumerate(passes, start=1):
        order, stats = refine_pass(features, order, m // 16, distance=distance, offset=offset)
        elapsed += stats.seconds
        label = f"+ {k} refine pass{'es' if k > 1 else ''}"
        label += " (jaxlm's default)" if k == len(DEFAULT_PASSES) else ""
        points.append(Point("blocks", label, elapsed, lighting_rmsle(merged, texels, group, order)))
    return points


# The BC6H refinement configurations, spelled out (the encoder's defaults may move).
BC6H_SETTINGS = {
    "PCA endpoints only": dict(iterations=0, polish_rounds=0, refine_steps=0),
    "closed form (PCA + 2 LS refits)": dict(iterations=2, polish_rounds=0, refine_steps=0),
    "LS + 2 polish rounds": dict(iterations=2, polish_rounds=2, refine_steps=0),
    "LS + polish + optax 4 steps": dict(iterations=2, polish_rounds=2, refine_steps=4),
    "LS + polish + optax 16 steps": dict(iterations=2, polish_rounds=2, refine_steps=16),
    "LS + polish + optax 64 steps": dict(iterations=2, polish_rounds=2, refine_steps=64),
}


def bc6h_front(baked: Baked, n_blocks: int, settings: dict[str, dict] = BC6H_SETTINGS,
               repeats: int = 2, seed: int = 0) -> tuple[list[Point], str]:
    """jaxlm.bc.bc6h encode (mode 11, UF16) at each setting on n_blocks lighting blocks of
    the bake (bc_blocks.lighting_blocks: the eight lighting maps pooled), timed by
    median_time: encode seconds and the RMSLE (jaxlm.bc.rmsle) of the decoded blocks. Also
    where the blocks come from."""
    from jaxlm.bc import bc6h, rmsle

    blocks, source = lighting_blocks(baked, n_blocks, seed)
    points = []
    for name, options in settings.items():
        seconds, data = median_time(lambda: bc6h.encode(blocks, **options), repeats)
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


# ----------------------------------------------------------------------------- bytes against error
RESIDENCY = (("total_both", "hq and lq resident"), ("total_one", "one config resident"))


def rate_distortion_point(name: str, baked: Baked, reference: list, cameras, size: tuple[int, int],
                          bake_views: list | None = None, **options) -> dict:
    """One rate–distortion row: `jaxlm.optimize(baked, **options)` with the fallback off (the
    layout itself), its resident bytes (report.json's totals, payload + indirection), its texel
    RMSLE (mean over the eight lighting maps, against `baked`; and the worst map's over the
    mean), its shaded error (report.json "shaded_dlog2", the texel-space proxy), its render error
    against `reference` (view_error.runtime_lighting per camera) from the same cameras and,
    given `bake_views` (`baked` itself seen the same way), against the bake: what compression
    alone adds, the quantity the proxy estimates."""
    from jaxlm.pipeline import optimize
    from jaxlm.studies.view_error import render_error, runtime_lighting

    start = time.perf_counter()
    out = optimize(baked, progress=False, fallback=False, **options)
    b = out.report["bytes"]
    views = [runtime_lighting(baked, c, size, out) for c in cameras]
    mean_log, share = render_error(reference, views)
    row = {"point": name, "layout": out.report["layout"], "eps": out.report["eps"], "texels": len(baked),
           "total_both": b["total_both"], "total_one": b["total_one"], "indirection": b["indirection"],
           "texel_rmsle": out.report["mean_rmsle_lighting"], "worst_map": out.report["worst_map_lighting"],
           "worst_vs_mean": out.report["worst_vs_mean_lighting"], "shaded_dlog2": out.report["shaded_dlog2"]["max"],
           "render_dlog2": mean_log, "render_off2": share, "seconds": time.perf_counter() - start}
    if bake_views is not None:
        row["render_vs_bake"] = render_error(bake_views, views)[0]
    return row


def baseline_at(rows: list, key: str, nbytes: float) -> float | None:
    """Render error of the identity curve (rows of layout identity: full and reduced
    resolution) at `nbytes` of residency `key`, linear in log bytes; None outside its range."""
    curve = sorted((r[key], r["render_dlog2"]) for r in rows if r["layout"] == "identity")
    xs, ys = np.log([c[0] for c in curve]), [c[1] for c in curve]
    if not xs[0] <= np.log(nbytes) <= xs[-1]:
        return None
    return float(np.interp(np.log(nbytes), xs, ys))


def budget_verdicts(rows: list, key: str) -> list[dict]:
    """Per identity row (its bytes of residency `key` the budget): the jaxlm row of least
    render error within the budget, and its error over that identity bake's:
    {budget, identity, best (None: nothing fits), ratio}."""
    verdicts = []
    for base in sorted((r for r in rows if r["layout"] == "identity"), key=lambda r: r[key]):
        fits = [r for r in rows if r["layout"] != "identity" and r[key] <= base[key]]
        best = min(fits, key=lambda r: r["render_dlog2"], default=None)
        verdicts.append({"budget": base[key], "identity": base, "best": best,
                         "ratio": None if best is None else best["render_dlog2"] / base["render_dlog2"]})
    return verdicts


def plot_rate_distortion(name: str, rows: list, axes) -> None:
    """Render error against resident bytes into two matplotlib Axes (one per residency case),
    a line per layout (identity: baked at reduced resolutions)."""
    for ax, (key, label) in zip(axes, RESIDENCY):
        for layout, style in (("identity", "o-"), ("optimized", "s--"), ("blocks", "^-.")):
            mine = sorted((r for r in rows if r["layout"] == layout), key=lambda r: r[key])
            if mine:
                ax.plot([r[key] for r in mine], [r["render_dlog2"] for r in mine], style,
                        label="identity, baked at 0.5-1.0 of the side" if layout == "identity" else layout)
        ax.set_xscale("log")
        ax.set_xlabel(f"resident bytes, {label}")
        ax.set_ylabel("render error, mean |Δ log2 luminance|")
        ax.set_title(f"{name}: {label}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
