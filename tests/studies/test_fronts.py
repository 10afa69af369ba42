"""jaxlm.studies.fronts: the helpers of the accuracy-vs-time notebook (the notebook test runs the rest)."""

from __future__ import annotations

import pytest

from jaxlm.contracts.baked import Baked
from jaxlm.studies import fronts as F
from synthetic_baked import synthetic_baked


def test_pareto_keeps_only_undominated_points_fastest_first():
    p = lambda s, v: F.Point("x", f"{s},{v}", s, v)  # noqa: E731
    points = [p(3, 0.5), p(1, 0.2), p(2, 0.1), p(4, 0.6), p(5, 0.55)]
    assert [q.setting for q in F.pareto(points, higher_is_better=True)] == ["1,0.2", "3,0.5", "4,0.6"]
    assert [q.setting for q in F.pareto(points, higher_is_better=False)] == ["1,0.2", "2,0.1"]


@pytest.mark.slow
def test_bc6h_front_scores_the_bakes_lighting_blocks():
    baked = Baked.from_arrays(synthetic_baked(chart=8, pad=0), source="the box")
    settings = {k: F.BC6H_SETTINGS[k] for k in ("PCA endpoints only", "LS + 2 polish rounds")}
    points, source = F.bc6h_front(baked, 64, settings, repeats=1)
    assert source.startswith("the box (8 lighting maps") and [p.setting for p in points] == list(settings)
    assert all(p.seconds > 0 and 0 < p.value < 0.1 for p in points)
    assert points[1].value <= points[0].value          # polish never loses to bare PCA endpoints


@pytest.mark.slow
def test_merge_methods_front_runs_each_method_in_its_own_process():
    points = F.merge_methods_front("synthetic:2000", 2000, ("exact", "grid"), repeats=1)
    assert [p.setting for p in points] == ["exact", "grid"]
    assert all(p.seconds > 0 and 0 < p.value < 1 for p in points)
