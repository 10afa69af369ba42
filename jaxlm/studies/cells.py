"""Statistics of 4×4 atlas cells: the study's histograms (Figs. 4–7), the threshold
experiment and the direction criteria behind notebooks/merge_criteria.ipynb.

A "cell" is a 4×4 block of the baked atlas: the neighbourhood a merge criterion would judge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS, MAPS, N_CHANNELS, map_columns
from jaxlm.studies.view_error import REL_FLOOR

STATISTICS = {
    "std": "(a) standard deviation (worst channel)",
    "max_sq_dev": "(b) maximum squared deviation",
    "mean_rel_dev_pct": "(c) mean relative deviation, %",
    "max_rel_dev_mapped": "(d) maximum relative deviation r, as r/(r+1)",
}


def columns(maps: tuple[str, ...], configs: tuple[str, ...] = CONFIGS) -> np.ndarray:
    """int (K,) texel columns of `maps` (names from MAPS) in each config."""
    return np.concatenate([np.arange(N_CHANNELS)[map_columns(c, m)] for c in configs for m in maps])


LIGHTING_COLUMNS = columns(MAPS[1:])   # dom, b0, b1, b2 of hq and lq: 24 columns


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

    values: float (N, K), e.g. texels[:, LIGHTING_COLUMNS]. Per cell with mean m over its
    members: std = max over channels of sqrt(mean (x−m)²); max_sq_dev = max (x−m)²;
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


def lighting_cell_statistics(baked: Baked) -> tuple[Cells, dict[str, np.ndarray]]:
    """A bake's 4×4 cells and the four statistics of their lighting (LIGHTING_COLUMNS)."""
    cells = atlas_cells(baked.texel_xy)
    return cells, cell_statistics(baked.texels[:, LIGHTING_COLUMNS], cells)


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


def direction_cell_errors(texels: np.ndarray, cells: Cells, config: str = "hq",
                          eps: float = 0.01, abs_tol: float = 1e-3) -> dict[str, np.ndarray]:
    """Per cell (C,): the direction map judged two ways.

    "component_ok": every member's dir components satisfy the merge rule against the mean;
    "max_angle_deg": the largest angle between a member and the normalised mean direction;
    "component_excess": max over members/components of |x−m| / (eps|m| + abs_tol);
    "lit": every member has a direction (unlit texels store dir = 0 and count as angle 0).
    """
    from jaxlm.merging.criterion import excess_ratio, members_ok

    d = texels[:, map_columns(config, "dir")]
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
