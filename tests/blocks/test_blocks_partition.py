"""Partition, surrogate and refinement of the block assignment."""

import numpy as np
import pytest

from jaxlm.blocks import assign
from jaxlm.blocks.partition import BLOCK, median_split_order, pad_order, principal_components
from jaxlm.blocks.refine import _resplit, refine_pass
from jaxlm.blocks.surrogate import COMPONENT_MAJOR, SPREAD_WEIGHT, block_cost, error_space, total_cost
from jaxlm.contracts.errors import JaxlmError
from jaxlm.merging.synthetic import lightmap_texels


def _features(m, seed=0):
    return error_space(lightmap_texels(m, seed=seed, chart_texels=512))


@pytest.mark.parametrize("m", [0, 1, 15, 16, 17, 33, 1000, 4099])
def test_median_split_is_a_permutation_with_full_leaves(m):
    z = principal_components(_features(max(m, 1))[:m], 4)
    perm = median_split_order(z, progress=False)
    assert np.array_equal(np.sort(perm), np.arange(m))
    order = pad_order(perm)
    assert len(order) == BLOCK * -(-m // BLOCK)
    assert np.array_equal(np.unique(order), np.arange(m))
    if m % BLOCK:  # the padding repeats the last block's first member, inside that block
        last = order[-BLOCK:]
        assert set(last[m % BLOCK:]) == {last[0]}


@pytest.mark.parametrize("m", [0, 5, 16, 100, 3001])
def test_assign_is_a_permutation_each_texel_once(m):
    merged = lightmap_texels(max(m, 1), seed=3, chart_texels=256)[:m]
    for method in ("sorted", "optimized"):
        order = assign(merged, method=method, progress=False).order
        assert order.dtype == np.int64 and len(order) % BLOCK == 0
        first = order[:m] if method == "sorted" else order
        assert np.array_equal(np.unique(first), np.arange(m))
        # every texel exactly once among the real slots (the pads come last in the last block)
        real = order[:len(order) - (-m) % BLOCK]
        assert np.array_equal(np.sort(real), np.arange(m))


def test_assign_deterministic_and_better_than_sorted():
    merged = lightmap_texels(8_000, seed=5, chart_texels=1024)
    a = assign(merged, progress=False)
    b = assign(merged, progress=False)
    assert np.array_equal(a.order, b.order)
    s = a.stats
    assert s["surrogate_refined"] <= s["surrogate_partition"]
    sorted_cost = assign(merged, method="sorted", progress=False).stats["surrogate_sorted"]
    assert s["surrogate_partition"] < 0.5 * sorted_cost
    assert abs(sum(p.gain for p in a.passes) - (s["surrogate_partition"] - s["surrogate_refined"])) \
        <= 1e-3 * s["surrogate_partition"]


def test_assign_rejects_unknown_method():
    with pytest.raises(JaxlmError, match="unknown block method"):
        assign(np.zeros((4, 30), np.float32), method="best")


def _eigen_residual(blocks):
    p = blocks.astype(np.float64).reshape(len(blocks), 16, 3, 10).transpose(0, 3, 1, 2)
    c = p - p.mean(axis=2, keepdims=True)
    eig = np.linalg.eigvalsh(np.einsum("btni,btnj->btij", c, c))
    return (eig[..., 0] + eig[..., 1] + SPREAD_WEIGHT * eig[..., 2]).sum(axis=1), eig[..., 2].sum(axis=1)


def test_block_cost_matches_eigenvalues():
    rng = np.random.default_rng(1)
    # Line-like blocks (the case that matters): a dominant axis per texture plus noise.
    t = rng.normal(size=(50, 16, 1, 1))
    blocks = (t * rng.normal(size=(50, 1, 3, 10)) + 0.05 * rng.normal(size=(50, 16, 3, 10)))
    blocks = blocks.reshape(50, 16, 30).astype(np.float32)
    np.testing.assert_allclose(block_cost(blocks), _eigen_residual(blocks)[0], rtol=1e-3)
    # Isotropic noise, where power iteration converges slowest: still within 1.5 %.
    blocks = rng.normal(size=(50, 16, 30)).astype(np.float32)
    np.testing.assert_allclose(block_cost(blocks), _eigen_residual(blocks)[0], rtol=1.5e-2)


def test_block_cost_zero_on_lines():
    rng = np.random.default_rng(2)
    t = rng.uniform(0, 1, (8, 16, 1, 1))
    start, step = rng.normal(size=(8, 1, 3, 10)), rng.normal(size=(8, 1, 3, 10))
    blocks = (start + t * step).reshape(8, 16, 30).astype(np.float32)
    # only the spread term remains
    np.testing.assert_allclose(block_cost(blocks), SPREAD_WEIGHT * _eigen_residual(blocks)[1], rtol=1e-3)
    assert np.all(block_cost(np.ones((3, 16, 30), np.float32)) == 0)


def test_error_space_columns():
    x = np.zeros((1, 30), np.float32)
    x[0, 3] = 3.0      # hq.dom.r -> log2(4) = 2
    x[0, 0] = 1.0      # hq.dir.x -> log2(1 + 1) = 1
    x[0, 4] = -5.0     # negative lighting clamps to 0
    f = error_space(x)
    back = np.empty_like(f)
    back[:, COMPONENT_MAJOR] = f
    assert back[0, 3] == 2.0 and back[0, 0] == 1.0 and back[0, 4] == 0.0
    assert back[0, 1] == pytest.approx(np.log2(1.5))  # direction 0 -> 0.5 stored


def test_resplit_separates_two_lines():
    rng = np.random.default_rng(4)
    a = np.linspace(0, 1, 16)[:, None] * rng.normal(size=30) + rng.normal(size=30)
    b = np.linspace(0, 1, 16)[:, None] * rng.normal(size=30) + rng.normal(size=30) + 3
    x = np.concatenate([a, b])[rng.permutation(32)].astype(np.float32)[None]
    in_a, cost, old = _resplit(x, 3)
    truth = block_cost(np.stack([a, b]).astype(np.float32)).sum()   # the spread terms only
    assert old[0] > 1 and cost[0] <= truth * (1 + 1e-3)
    assert in_a.sum() == 16


def test_refine_pass_never_increases_cost_and_keeps_members():
    f = _features(4000, seed=7)
    rng = np.random.default_rng(0)
    order = rng.permutation(4000).astype(np.int64)
    before = total_cost(f, order)
    new, stats = refine_pass(f, order, 250, distance=1, offset=1)
    assert np.array_equal(np.sort(new), np.arange(4000))
    after = total_cost(f, new)
    assert after <= before and stats.improved > 0
    assert before - after == pytest.approx(stats.gain, rel=1e-3)
    # blocks outside pairs (block 0 with offset 1) are untouched
    assert np.array_equal(new[:16], order[:16])
