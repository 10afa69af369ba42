"""jaxlm.studies.cells: the 4×4-cell statistics and experiments of the merge-criteria notebook."""

from __future__ import annotations

import numpy as np
import pytest

from jaxlm.contracts.baked import Baked
from jaxlm.studies import cells as RS
from synthetic_baked import synthetic_baked


def test_atlas_cells_group_4x4_blocks():
    xy = np.array([[0, 0], [3, 3], [4, 0], [0, 4], [7, 7], [5, 1]])
    cells = RS.atlas_cells(xy)
    assert len(cells) == 4
    assert cells.cell[0] == cells.cell[1] and cells.cell[2] == cells.cell[5] != cells.cell[0]
    assert len({cells.cell[3], cells.cell[4], cells.cell[0], cells.cell[2]}) == 4
    np.testing.assert_array_equal(np.sort(cells.count), [1, 1, 2, 2])
    np.testing.assert_array_equal(np.sort(cells.order[cells.start[cells.cell[0]]:][:2]), [0, 1])


def test_cell_statistics_by_hand():
    # One cell: values 1, 1, 1, 3 in one channel: m = 1.5, deviations -.5,-.5,-.5, 1.5.
    values = np.array([[1.0], [1.0], [1.0], [3.0]], np.float32)
    stats = RS.cell_statistics(values, RS.atlas_cells(np.zeros((4, 2), int)))
    assert stats["std"][0] == pytest.approx(np.sqrt((3 * 0.25 + 2.25) / 4))
    assert stats["max_sq_dev"][0] == pytest.approx(2.25)
    assert stats["mean_rel_dev_pct"][0] == pytest.approx(100 * (3 * 0.5 + 1.5) / 4 / 1.5)
    assert stats["max_rel_dev_mapped"][0] == pytest.approx(1.0 / 2.0)   # r = 1 -> 0.5


def test_zeros_give_zero_statistics_not_nan():
    stats = RS.cell_statistics(np.zeros((16, 3), np.float32), RS.atlas_cells(np.zeros((16, 2), int)))
    for value in stats.values():
        assert value[0] == 0.0


def test_one_outlier_hides_in_the_mean_but_not_the_max():
    stats = RS.outlier_cell(n=16, outlier=2.0)   # 15 texels at 1, one at 2: mean 1.0625
    assert stats["mean_rel_dev_pct"] < 12 and stats["max_rel_dev_mapped"] > 0.45
    # The mean-based value shrinks as the cell grows; the max stays near 0.88/(1+0.88).
    big = RS.outlier_cell(n=256, outlier=2.0)
    assert big["mean_rel_dev_pct"] < stats["mean_rel_dev_pct"] / 8
    assert big["max_rel_dev_mapped"] > stats["max_rel_dev_mapped"]


def test_flatten_cells_replaces_selected_cells_by_their_mean():
    baked = Baked.from_arrays(synthetic_baked(chart=8, pad=0))
    cells = RS.atlas_cells(baked.texel_xy)
    selected = np.zeros(len(cells), bool)
    selected[::2] = True
    flat = RS.flatten_cells(baked.texels, cells, selected)
    picked = selected[cells.cell]
    np.testing.assert_array_equal(flat[~picked], baked.texels[~picked])
    means = RS.cell_means(baked.texels, cells)
    np.testing.assert_allclose(flat[picked], means[cells.cell[picked]], rtol=1e-6)


def test_select_fraction_covers_the_cheapest_cells_up_to_the_fraction():
    cells = RS.atlas_cells(np.array([[0, 0], [1, 0], [4, 0], [8, 0], [9, 0], [10, 0]]))
    statistic = np.array([0.3, 0.1, 0.2])   # cells of 2, 1, 3 texels
    np.testing.assert_array_equal(RS.select_fraction(statistic, cells, 0.5), [False, True, False])
    np.testing.assert_array_equal(RS.select_fraction(statistic, cells, 1.0), [True, True, True])
    # Among cells 0 and 2 only (5 texels): cell 1 is always in; 0.6 of 5 texels = cell 2 (lower).
    among = np.array([True, False, True])
    np.testing.assert_array_equal(RS.select_fraction(statistic, cells, 0.6, among), [False, True, True])
    np.testing.assert_array_equal(RS.select_fraction(statistic, cells, 0.4, among), [False, True, False])


def test_binned_fraction():
    x = np.array([0.1, 0.2, 0.6, 0.7, 5.0])
    flag = np.array([True, False, True, True, True])
    np.testing.assert_allclose(RS.binned_fraction(x, flag, np.array([0, 0.5, 1, 2])), [0.5, 1.0, np.nan])


def test_direction_errors_angle_and_components():
    angle = np.radians(10)
    texels = np.zeros((4, 30), np.float32)
    texels[:, 0:3] = [[0, 0, 1], [0, 0, 1], [np.sin(angle), 0, np.cos(angle)], [0, 0, 1]]
    cells = RS.atlas_cells(np.zeros((4, 2), int))
    errors = RS.direction_cell_errors(texels, cells)
    mean = texels[:, :3].astype(np.float64).mean(0)
    expected = np.degrees(np.arccos(texels[2, :3] @ (mean / np.linalg.norm(mean))))
    assert errors["max_angle_deg"][0] == pytest.approx(expected, rel=1e-5)
    assert not errors["component_ok"][0] and errors["lit"][0]
    same = RS.direction_cell_errors(np.tile(texels[:1], (4, 1)), cells)
    assert same["component_ok"][0] and same["max_angle_deg"][0] == pytest.approx(0, abs=1e-3)


def test_lighting_cell_statistics_judge_the_24_lighting_columns():
    baked = Baked.from_arrays(synthetic_baked(chart=8, pad=0))
    cells, stats = RS.lighting_cell_statistics(baked)
    assert len(RS.LIGHTING_COLUMNS) == 24 and not set(RS.LIGHTING_COLUMNS) & {0, 1, 2, 15, 16, 17}
    expected = RS.cell_statistics(baked.texels[:, RS.LIGHTING_COLUMNS], cells)
    assert all(np.array_equal(stats[k], expected[k]) for k in RS.STATISTICS)
