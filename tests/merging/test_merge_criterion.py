"""The rule, the validator and repair (jaxlm.merging.criterion)."""

import numpy as np
import pytest

from jaxlm.contracts.errors import JaxlmError
from jaxlm.merging import criterion


def test_tie_is_valid_and_just_past_it_is_not():
    x = np.array([[0.0], [2.0]], np.float32)  # mean 1, deviation 1
    group = np.zeros(2, np.int32)
    assert not criterion.validate(x, group, eps=0.5, abs_tol=0.5)        # bound 0.5*1 + 0.5 = 1: a tie
    v = criterion.validate(x, group, eps=0.5, abs_tol=0.4999)
    assert v.count == 2 and v.first_group == 0 and v.bad_groups == 1 and v.worst_ratio > 1


def test_zeros_with_no_floor_give_no_nan():
    x = np.zeros((4, 3), np.float32)
    v = criterion.validate(x, np.zeros(4, np.int32), eps=0.01, abs_tol=0.0)
    assert not v and v.worst_ratio == 0.0
    x[0, 0] = 1e-45  # a denormal differs from zero: invalid under the pure relative rule
    v = criterion.validate(x, np.zeros(4, np.int32), eps=0.01, abs_tol=0.0)
    assert v.count >= 1 and v.worst_ratio > 1
    y = np.array([[-1e-45], [1e-45]], np.float32)  # mean exactly 0, bound 0: ratio inf, not NaN
    v = criterion.validate(y, np.zeros(2, np.int32), eps=0.01, abs_tol=0.0)
    assert v.count == 2 and np.isinf(v.worst_ratio)
    assert not criterion.validate(x, np.zeros(4, np.int32), eps=0.01, abs_tol=1e-3)


def test_relative_rule_is_symmetric_in_sign():
    x = np.array([[-1.0], [-1.01]], np.float32)
    assert not criterion.validate(x, np.zeros(2, np.int32), eps=0.01, abs_tol=0.0)
    x = np.array([[-1.0], [1.0]], np.float32)  # mean 0: only the floor could allow it
    assert criterion.validate(x, np.zeros(2, np.int32), eps=0.01, abs_tol=0.5)
    assert not criterion.validate(x, np.zeros(2, np.int32), eps=0.01, abs_tol=1.0)


def test_structural_problems_are_reported():
    x = np.ones((3, 2), np.float32)
    assert criterion.validate(x, np.array([0, 0, 2]), 0.01, 0.0).problems  # group 1 is empty
    assert criterion.validate(x, np.array([0, 0, 1]), 0.01, 0.0, merged=np.ones((1, 2), np.float32)).problems
    assert criterion.validate(x, np.array([0, 0]), 0.01, 0.0).problems
    wrong = np.full((2, 2), 1.5, np.float32)
    v = criterion.validate(x, np.array([0, 0, 1]), 0.01, 0.0, merged=wrong)
    assert "differs" in str(v)
    assert not criterion.validate(x, np.array([0, 0, 1]), 0.01, 0.0, merged=np.ones((2, 2), np.float32))


@pytest.mark.parametrize("eps, abs_tol", [(0, 0), (1, 0), (-0.1, 0), (float("nan"), 0), (0.01, -1), (0.01, float("inf"))])
def test_bad_parameters(eps, abs_tol):
    with pytest.raises(JaxlmError):
        criterion.check_params(eps, abs_tol)


def test_repair_splits_only_violators():
    x = np.array([[1.0], [1.001], [5.0], [7.0]], np.float32)
    group, moved, means = criterion.repair(x, np.zeros(4, np.int32), eps=0.01, abs_tol=0.0)
    assert means.shape == (group.max() + 1, 1)
    assert not criterion.validate(x, group, 0.01, 0.0)
    assert moved >= 2 and group.max() + 1 <= 4


def test_group_means_are_float64_and_deterministic():
    rng = np.random.default_rng(0)
    x = rng.random((1000, 3), dtype=np.float32)
    g = rng.integers(0, 10, 1000)
    m = criterion.group_means(x, g, 10)
    assert m.dtype == np.float64
    np.testing.assert_allclose(m[3], x[g == 3].astype(np.float64).mean(axis=0), rtol=1e-14)


@pytest.mark.parametrize("seed", range(4))
def test_group_violations_are_member_violations_of_the_group_means(seed):
    """The one-group-at-a-time check gives member_violations(group_means) bit for bit, on
    groups whose members straddle the rule's edge (where a last-bit difference would show)."""
    rng = np.random.default_rng(seed)
    n, channels = 3000, 7
    centres = rng.normal(size=(40, channels)) * 10.0 ** rng.uniform(-3, 2, (40, 1))
    group = rng.integers(0, 40, n)
    x = (centres[group] * (1 + 0.0101 * rng.uniform(-1, 1, (n, channels)))).astype(np.float32)
    means = criterion.group_means(x, group, 40)
    expected = criterion.member_violations(x, group, means, 0.01, 1e-3)
    assert 0 < expected.sum() < n
    assert np.array_equal(criterion.group_violations(x, group, 0.01, 1e-3), expected)
    repaired, moved, _ = criterion.repair(x, group, 0.01, 1e-3, means=False)
    assert moved >= expected.sum() and not criterion.validate(x, repaired, 0.01, 1e-3)
