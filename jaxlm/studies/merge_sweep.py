"""Merge sweeps: run a merge at several (eps, abs_tol) settings and measure, per setting, the
reduction, the wall time and the error of the merged view (notebooks/merge_criteria.ipynb)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.rendering import View, auto_exposure, view_lighting
from jaxlm.studies.view_error import VISIBLE_LEVELS, level_difference, log_difference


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
                baked: Baked | None = None, seed: int = 0) -> list[SweepPoint]:
    """Run `merge(texels, eps=, abs_tol=, seed=)` → group int (N,) for each (eps, abs_tol)
    and measure reduction, time and (given a view and its bake) the view error of the
    texels (float32 (N, 30)) replaced by their group means."""
    from jaxlm.merging.criterion import group_means

    points = []
    if view is not None:
        base = view_lighting(view, baked, baked.texels)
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
    """merge(texels, eps=, abs_tol=, seed=) -> group int32 (N,) with jaxlm.merging.merge."""
    from jaxlm.merging import merge

    return lambda texels, **kw: merge(texels, method=method, progress=False, **kw).group
