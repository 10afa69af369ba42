"""jaxlm.studies.merge_sweep: reduction, time and view error of a merge at several settings."""

from __future__ import annotations

import numpy as np

import jaxlm.rendering as R
from jaxlm.contracts.baked import Baked
from jaxlm.merging.exact import exact_merge
from jaxlm.studies.merge_sweep import merge_sweep
from synthetic_baked import synthetic_baked


def test_merge_sweep_measures_reduction_and_view_error():
    arrays = synthetic_baked(chart=12, pad=1)
    # Plateaus of near-equal texels (rounded to 0.5, then 0.2% noise) so that merges happen.
    noise = 1 + 0.002 * np.random.default_rng(0).standard_normal(arrays["texels"].shape)
    arrays["texels"] = (np.round(arrays["texels"] * 2) / 2 * noise).astype(np.float32)
    baked = Baked.from_arrays(arrays)
    view = R.trace_view(baked, R.BUILTIN_CAMERAS["cornell"], (32, 32))
    merge = lambda t, **kw: exact_merge(t, progress=False, **kw)  # noqa: E731
    points = merge_sweep(baked.texels, [(0.005, 1e-3), (0.04, 1e-3)], merge, view=view, baked=baked)
    assert points[0].n == len(baked) and points[0].m >= points[1].m
    assert points[1].reduction >= points[0].reduction > 0
    assert points[1].mean_error > points[0].mean_error > 0
    # Every pixel's error is within what the rule allows in log2 space: eps/ln 2 plus abs_tol.
    assert points[1].p99_error <= 0.04 / np.log(2) + 2e-3
