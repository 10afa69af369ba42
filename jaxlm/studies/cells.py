"""Statistics behind notebooks/merge_criteria.ipynb: the study's 4×4-cell histograms
(Figs. 4–7), the threshold experiment, direction criteria and merge sweeps.

Library code so the notebook stays short and tests can check every number it shows.
A "cell" is a 4×4 block of the baked atlas: the neighbourhood a merge criterion would judge.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from jaxlm.io import CONFIGS, MAPS, load_baked
from jaxlm.render import Camera, View, auto_exposure, channel_slice, default_camera, tonemap, view_lighting

STATISTICS = {
    "std": "(a) standard deviation (worst channel)",
    "max_sq_dev": "(b) maximum squared deviation",
    "mean_rel_dev_pct": "(c) mean relative deviation, %",
    "max_rel_dev_mapped": "(d) maximum relative deviation r, as r/(r+1)",
}
REL_FLOOR = 1e-6   # denominators below this count as this: no 0/0 for unlit channels


def columns(maps: tuple[str, ...], configs: tuple[str, ...] = CONFIGS) -> np.ndarray:
    """int (K,) texel columns of `maps` (names from MAPS) in each config."""
    return np.concatenate([np.arange(30)[channel_slice(c, m)] for c in configs for m in maps])


LIGHTING = columns(MAPS[1:])   # dom, b0, b1, b2 of hq and lq: 24 columns


@dataclass(frozen=True)
class Cells:
    """Texels grouped by atlas cell. order: int64 (N,) texel rows sorted by cell;
    start: int64 (C,) offset of each cell in `order`; count: int64 (C,); cell: int64 (N,)
    the cell of each texel (0..C-1)."""

    order: np.ndarray
    start: np.ndarray
    count: np.ndarray
    cell: np.ndarray

    def __len__(self) -> int:
        return len(self.count)


def atlas_cells(texel_xy: np.ndarray, size: int = 4) -> Cells:
    """Group texels by their size×size atlas cell. texel_xy: int (N, 2) pixel (x, y)."""
    xy = np.asarray(texel_xy, np.int64) // size
    key = xy[:, 1] * (int(xy[:, 0].max(initial=0)) + 1) + xy[:, 0]
    order = np.argsort(key, kind="stable")
    first = np.flatnonzero(np.r_[True, np.diff(key[order]) != 0]) if len(key) else np.zeros(0, np.int64)
    count = np.diff(np.r_[first, len(key)])
    cell = np.empty(len(key), np.int64)
    cell[order] = np.repeat(np.arange(len(first)), count)
    return Cells(order, first, count, cell)


def cell_means(values: np.ndarray, cells: Cells) -> np.ndarray:
    """float64 (C, K) mean of each cell's rows of `values` (float (N, K)), summed in float64."""
    sums = np.add.reduceat(values[cells.order].astype(np.float64), cells.start, axis=0)
    return sums / cells.count[:, None]


def deviations(values: np.ndarray, cells: Cells) -> tuple[np.ndarray, np.ndarray]:
    """(dev, rel), float64 (N, K) each, in `cells.order` order: x − m and |x − m| / max(|m|, REL_FLOOR)."""
    mean = cell_means(values, cells)
    m = np.repeat(mean, cells.count, axis=0)
    dev = values[cells.order].astype(np.float64) - m
    return dev, np.abs(dev) / np.maximum(np.abs(m), REL_FLOOR)


def cell_statistics(values: np.ndarray, cells: Cells) -> dict[str, np.ndarray]:
    """The study's four statistics per cell, float64 (C,) each (keys of STATISTICS).

    values: float (N, K), e.g. texels[:, LIGHTING]. Per cell with mean m over its members:
    std = max over channels of sqrt(mean (x−m)²); max_sq_dev = max (x−m)²;
    mean_rel_dev_pct = 100·mean |x−m|/|m|; max_rel_dev_mapped = r/(r+1), r = max |x−m|/|m|.
    """
    dev, rel = deviations(values, cells)
    sq = dev ** 2
    r = np.maximum.reduceat(rel.max(axis=1), cells.start)
    return {
        "std": np.sqrt(np.add.reduceat(sq, cells.start, axis=0) / cells.count[:, None]).max(axis=1),
        "max_sq_dev": np.maximum.reduceat(sq.max(axis=1), cells.start),
        "mean_rel_dev_pct": 100 * np.add.reduceat(rel.mean(axis=1), cells.start) / cells.count,
        "max_rel_dev_mapped": r / (r + 1),
    }


def varied_cells(stats: dict[str, np.ndarray], cells: Cells) -> np.ndarray:
    """bool (C,): cells of several texels that are not all equal (the ones worth judging)."""
    return (cells.count > 1) & (stats["max_sq_dev"] > 0)


def plot_cell_statistics(axes, stats: dict[str, np.ndarray], cells: Cells, name: str) -> None:
    """The study's Figs. 4–7 on 4 matplotlib axes: a histogram of each statistic over the
    varied cells (log bins for the two absolute ones, whose tails are long)."""
    shown = varied_cells(stats, cells)
    for ax, (key, title) in zip(axes, STATISTICS.items()):
        v = stats[key][shown]
        if len(v) == 0:
            ax.set_title(f"{name}: no varied cells", fontsize=9)
            continue
        if key in ("std", "max_sq_dev"):
            ax.set_xscale("log")
            ax.hist(v, bins=np.logspace(np.log10(v.min()), np.log10(v.max()) + 1e-9, 60))
        else:
            ax.hist(np.minimum(v, 200) if key == "mean_rel_dev_pct" else v, bins=60)
        ax.set_title(f"{name}: {title}", fontsize=9)
        ax.set_ylabel("cells")


def cell_brightness(texels: np.ndarray, cells: Cells) -> np.ndarray:
    """float64 (C,) brightness per cell: the mean of its hq b0, b1, b2 values (9 channels)."""
    return cell_means(texels[:, columns(("b0", "b1", "b2"), ("hq",))], cells).mean(axis=1)


def flatten_cells(texels: np.ndarray, cells: Cells, selected: np.ndarray) -> np.ndarray:
    """float32 (N, 30) copy of `texels` where every member of a selected cell (bool (C,))
    takes its cell's mean: the threshold experiment's stand-in for merging."""
    out = texels.copy()
    mean = cell_means(texels, cells).astype(np.float32)
    pick = selected[cells.cell]
    out[pick] = mean[cells.cell[pick]]
    return out


def select_fraction(statistic: np.ndarray, cells: Cells, fraction: float,
                    among: np.ndarray | None = None) -> np.ndarray:
    """bool (C,): the cells with the lowest statistic, lowest first, covering `fraction` of
    the texels (so every statistic is compared at the same number of replaced texels).

    among: optional bool (C,): choose only among these cells and count the fraction over
    their texels; the other cells are always selected (e.g. constant cells, free for all)."""
    among = np.ones(len(cells), bool) if among is None else among
    candidates = np.flatnonzero(among)
    order = candidates[np.argsort(statistic[candidates], kind="stable")]
    covered = np.cumsum(cells.count[order]) <= fraction * cells.count[candidates].sum()
    selected = ~among.copy()
    selected[order[covered]] = True
    return selected


def outlier_cell(n: int = 16, value: float = 1.0, outlier: float = 2.0) -> dict[str, float]:
    """The four statistics of one cell of n−1 equal texels and one outlier (1 channel)."""
    values = np.full((n, 1), value, np.float32)
    values[-1] = outlier
    cells = atlas_cells(np.zeros((n, 2), np.int64))
    return {k: float(v[0]) for k, v in cell_statistics(values, cells).items()}


def binned_fraction(x: np.ndarray, flag: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """float64 (len(edges)−1,): share of `flag` (bool) among the x in each bin (NaN if empty)."""
    which = np.digitize(x, edges) - 1
    ok = (which >= 0) & (which < len(edges) - 1)
    total = np.bincount(which[ok], minlength=len(edges) - 1)
    hits = np.bincount(which[ok], weights=flag[ok], minlength=len(edges) - 1)
    return np.where(total > 0, hits / np.maximum(total, 1), np.nan)


# ----------------------------------------------------------------------------- directions
def direction_cell_errors(texels: np.ndarray, cells: Cells, config: str = "hq",
                          eps: float = 0.01, abs_tol: float = 1e-3) -> dict[str, np.ndarray]:
    """Per cell (C,): the direction map judged two ways.

    "component_ok": every member's dir components satisfy the merge rule against the mean;
    "max_angle_deg": the largest angle between a member and the normalised mean direction;
    "component_excess": max over members/components of |x−m| / (eps|m| + abs_tol);
    "lit": every member has a direction (unlit texels store dir = 0 and count as angle 0).
    """
    from jaxlm.merge.criterion import excess_ratio, members_ok

    d = texels[:, channel_slice(config, "dir")]
    mean = np.repeat(cell_means(d, cells), cells.count, axis=0)
    members = d[cells.order].astype(np.float64)
    unit_mean = mean / np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-30)
    lit = np.linalg.norm(members, axis=1) > 0
    cos = np.einsum("nj,nj->n", members, unit_mean)
    angle = np.where(lit, np.degrees(np.arccos(np.clip(cos, -1, 1))), 0.0)
    component_excess = np.maximum.reduceat(excess_ratio(members, mean, eps, abs_tol), cells.start)
    ok = np.logical_and.reduceat(members_ok(members, mean, eps, abs_tol), cells.start)
    return {"component_ok": ok, "component_excess": component_excess,
            "lit": np.logical_and.reduceat(lit, cells.start),
            "max_angle_deg": np.maximum.reduceat(angle, cells.start)}


# ----------------------------------------------------------------------------- views and sweeps
def log_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """float64 (P,): max over RGB of |log2(a+1) − log2(b+1)| for float (P, 3) lighting."""
    return np.abs(np.log2(np.maximum(a, 0).astype(np.float64) + 1)
                  - np.log2(np.maximum(b, 0).astype(np.float64) + 1)).max(axis=1)


def error_image(view: View, error: np.ndarray, vmax: float) -> np.ndarray:
    """float (H, W) image of per-pixel `error` (P,) over the hit pixels, NaN on misses,
    clipped to vmax (for imshow with a colormap)."""
    image = np.full(view.texel.shape, np.nan)
    image[view.hit] = np.minimum(error, vmax)
    return image


def level_difference(a: np.ndarray, b: np.ndarray, exposure: float) -> np.ndarray:
    """int (P,): the largest 8-bit difference over RGB between lighting a and b (float (P, 3))
    tone-mapped with the same exposure: what a viewer of the renders sees."""
    return np.abs(tonemap(a, exposure).astype(np.int16) - tonemap(b, exposure)).max(axis=1)


VISIBLE_LEVELS = 2   # a pixel differing by more than this many 8-bit levels counts as visible


def relative_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """float64 (P,): max over RGB of |a − b| / max(|b|, REL_FLOOR): the error a viewer sees
    once exposure (or adaptation) brings the region up, dark or bright alike."""
    a, b = a.astype(np.float64), b.astype(np.float64)
    return (np.abs(a - b) / np.maximum(np.abs(b), REL_FLOOR)).max(axis=1)


@dataclass(frozen=True)
class SweepPoint:
    """One merge run: its parameters, the result size and wall time, and the view error."""

    eps: float
    abs_tol: float
    n: int
    m: int
    seconds: float
    mean_error: float    # mean per-pixel log2 error of the merged view
    p99_error: float     # its 99th percentile
    visible_pct: float   # % of pixels more than VISIBLE_LEVELS 8-bit levels off

    @property
    def reduction(self) -> float:
        return 1 - self.m / self.n if self.n else 0.0


def merge_sweep(texels: np.ndarray, settings: list[tuple[float, float]],
                merge: Callable[..., np.ndarray], *, view: View | None = None,
                baked: dict | None = None, seed: int = 0) -> list[SweepPoint]:
    """Run `merge(texels, eps=, abs_tol=, seed=)` → group int (N,) for each (eps, abs_tol)
    and measure reduction, time and (given a view and its baked dict) the view error of the
    texels replaced by their group means."""
    from jaxlm.merge.criterion import group_means

    points = []
    if view is not None:
        base = view_lighting(view, baked, baked["texels"])
        exposure = auto_exposure(base)
    for eps, abs_tol in settings:
        start = time.perf_counter()
        group = np.asarray(merge(texels, eps=eps, abs_tol=abs_tol, seed=seed))
        seconds = time.perf_counter() - start
        m = int(group.max()) + 1 if len(group) else 0
        error, visible = np.zeros(1), np.zeros(1, bool)
        if view is not None:
            lit = view_lighting(view, baked, group_means(texels, group, m).astype(np.float32)[group])
            error = log_difference(lit, base)
            visible = level_difference(lit, base, exposure) > VISIBLE_LEVELS
        points.append(SweepPoint(eps, abs_tol, len(texels), m, seconds, float(error.mean()),
                                 float(np.percentile(error, 99)), 100 * float(visible.mean())))
    return points


def merge_function(method: str) -> Callable[..., np.ndarray]:
    """merge(texels, eps=, abs_tol=, seed=) -> group int32 (N,) with jaxlm.merge.merge."""
    from jaxlm.merge import merge

    return lambda texels, **kw: merge(texels, method=method, progress=False, **kw).group


# ----------------------------------------------------------------------------- data
BENCH_DATA = Path(os.environ.get("JAXLM_BENCH_DATA", Path(__file__).resolve().parents[2] / "bench_data"))
CORNELL_RESOLUTION = {"small": 64, "full": 256}
MONASTERY_FILES = {"small": (), "full": ("monastery_1024.npz", "monastery_512.npz")}


# Views for the study: the monastery's courtyard (the automatic camera shows the whole level
# from far above, too small to judge texels by).
STUDY_CAMERAS = {"monastery": Camera(eye=(28.0, 22.0, 34.0), target=(0.0, 4.0, 0.0), fov_deg=55.0)}


def study_camera(name: str, baked: dict, size: tuple[int, int]) -> Camera:
    """The camera of data set `name`: STUDY_CAMERAS, else render's default for the scene."""
    return STUDY_CAMERAS.get(name) or default_camera(baked, size)


def check_size(size: str) -> str:
    if size not in CORNELL_RESOLUTION:
        raise ValueError(f"notebook size {size!r} is not one of {tuple(CORNELL_RESOLUTION)}")
    return size


def bake_cornell(resolution: int) -> dict:
    """The built-in Cornell box baked now at `resolution`², as a baked.npz dict."""
    from bake.bake import bake_scene
    from bake.io import baked_arrays
    from bake.scene import builtin_scene, with_settings

    scene = with_settings(builtin_scene("cornell"), resolution=resolution)
    return baked_arrays(bake_scene(scene, progress=False, log=None))


def study_bakes(size: str) -> dict[str, dict]:
    """The notebook's data: cornell baked now (64² small, 256² full) and, at full size, the
    monastery bake from BENCH_DATA (the first of MONASTERY_FILES present; skipped if none)."""
    bakes = {"cornell": bake_cornell(CORNELL_RESOLUTION[check_size(size)])}
    for name in MONASTERY_FILES[size]:
        if (BENCH_DATA / name).is_file():
            bakes["monastery"] = load_baked(BENCH_DATA / name)
            break
    return bakes
