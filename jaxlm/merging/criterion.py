"""The merge rule, its parameters and the one validator every other module uses.

**The rule.** A group G of texels with mean m (computed in float64) is valid iff for every
member x and channel k:

    |x_k - m_k| <= eps * |m_k| + abs_tol

The check multiplies and compares only (no division, so no NaN at m = 0), runs in float64
on float32 inputs, and a tie (equality) is valid.

**eps** (DEFAULT_EPS = 0.01) is the study's 1 % relative tolerance.

**abs_tol** (DEFAULT_ABS_TOL = 1e-3) is an absolute floor for values near zero; `abs_tol=0`
gives the study's pure relative rule. Why 1e-3:

- Direction components cross zero, where a purely relative rule allows no difference at
  all: two unit vectors 0.01 degrees apart can never merge if one component is near 0.
  1e-3 on a unit-vector component is 0.057 degrees, 8x below the 2/255 = 7.8e-3 step of the
  8-bit BC7 direction textures (x*0.5+0.5), so the floor never shows after encoding.
- Lighting is judged in log2(x+1) space (the project's RMSLE). There the rule's error is
  at most (eps*m + abs_tol) / ((1+m) ln 2), which is <= eps/ln 2 at every magnitude as long
  as abs_tol <= eps, and tends to abs_tol/ln 2 = 1.4e-3 for dark texels: dark texels stay
  10x tighter than the 1.4e-2 that the relative part allows for bright ones.
- The floor only changes the rule where eps*|m| < abs_tol, i.e. |m| < 0.1. Below the
  smallest normal half float (6.1e-5) BC6H's UF16 storage itself steps in absolute units
  (the first 10-bit mode-11 endpoint is 46 half ULPs = 2.7e-6), so a purely relative rule
  there would keep apart texels that the texture cannot tell apart anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from jaxlm.contracts.errors import JaxlmError

DEFAULT_EPS = 0.01
DEFAULT_ABS_TOL = 1e-3
_CHUNK = 1 << 18  # rows per validation chunk: 2**18 x 30 float64 = 63 MB temporaries


def check_params(eps: float, abs_tol: float) -> tuple[float, float]:
    """Return (eps, abs_tol) as floats; raise JaxlmError unless 0 < eps < 1 and 0 <= abs_tol < inf."""
    eps, abs_tol = float(eps), float(abs_tol)
    if not (0.0 < eps < 1.0):
        raise JaxlmError(f"eps must lie strictly between 0 and 1, got {eps}")
    if not (0.0 <= abs_tol < np.inf):
        raise JaxlmError(f"abs_tol must be finite and >= 0, got {abs_tol}")
    return eps, abs_tol


def allowed(mean: np.ndarray, eps: float, abs_tol: float) -> np.ndarray:
    """The rule's bound eps*|m| + abs_tol, float64, same shape as `mean`."""
    return eps * np.abs(np.asarray(mean, np.float64)) + abs_tol


def members_ok(x: np.ndarray, mean: np.ndarray, eps: float, abs_tol: float) -> np.ndarray:
    """bool (n,): whether each row of x (n, C) lies within the rule of `mean` ((C,) or (n, C))."""
    x = np.asarray(x, np.float64)
    mean = np.asarray(mean, np.float64)
    return (np.abs(x - mean) <= allowed(mean, eps, abs_tol)).all(axis=-1)


def excess_ratio(x: np.ndarray, mean: np.ndarray, eps: float, abs_tol: float) -> np.ndarray:
    """float64 (n,): max over channels of |x - m| / (eps|m| + abs_tol); > 1 means a violation.

    Used only to rank members (which one to drop first) and to report; the decision itself
    is `members_ok`. A zero bound gives 0 for an exact match and inf otherwise (no 0/0).
    """
    x = np.asarray(x, np.float64)
    mean = np.asarray(mean, np.float64)
    dev = np.abs(x - mean)
    bound = allowed(mean, eps, abs_tol)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bound > 0, dev / np.where(bound > 0, bound, 1.0), np.where(dev > 0, np.inf, 0.0))
    return ratio.max(axis=-1) if ratio.shape[-1] else np.zeros(ratio.shape[:-1])


def group_means(texels: np.ndarray, group: np.ndarray, n_groups: int | None = None) -> np.ndarray:
    """float64 (M, C): each group's mean, summed in float64 in input order (deterministic).

    texels: float (N, C); group: int (N,) with values in [0, M). Every merge output and the
    validator use this one function so that a borderline group cannot pass in one place
    and fail in another by a last-bit difference of summation order.
    """
    group = np.asarray(group)
    n_groups = int(group.max()) + 1 if n_groups is None and len(group) else int(n_groups or 0)
    sums, counts = _group_sums(texels, group, n_groups)
    with np.errstate(invalid="ignore", divide="ignore"):
        sums /= counts[:, None]  # in place: (M, C) float64 is about the input's size when M ~ N/2
    return sums


@numba.njit(cache=True)
def _group_sums(texels, group, n_groups):
    # One sequential pass in input order: the same float64 sums as np.bincount, 5x faster on
    # 12 M scattered ids (one cache miss per row instead of one per row and channel).
    sums = np.zeros((n_groups, texels.shape[1]))
    counts = np.zeros(n_groups)
    for i in range(texels.shape[0]):
        g = group[i]
        counts[g] += 1.0
        for k in range(texels.shape[1]):
            sums[g, k] += np.float64(texels[i, k])
    return sums, counts


@dataclass(frozen=True)
class Violations:
    """What `validate` found. Falsy when the grouping is valid.

    count: members (texels) breaking the rule; worst_ratio: max |x-m|/(eps|m|+abs_tol) over
    all members (<= 1 when valid); first_group: the lowest offending group id or -1;
    bad_groups: how many groups hold a violation; problems: structural errors (bad shapes,
    ids out of range, empty groups, `merged` not equal to the group means).
    """

    count: int
    worst_ratio: float
    first_group: int
    bad_groups: int
    problems: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return self.count > 0 or bool(self.problems)

    def __str__(self) -> str:
        if not self:
            return f"valid (worst ratio {self.worst_ratio:.4g})"
        parts = list(self.problems)
        if self.count:
            parts.append(f"{self.count} texels in {self.bad_groups} groups break the rule "
                         f"(worst ratio {self.worst_ratio:.4g}, first group {self.first_group})")
        return "; ".join(parts)


def member_violations(texels: np.ndarray, group: np.ndarray, means: np.ndarray,
                      eps: float, abs_tol: float) -> np.ndarray:
    """bool (N,): which texels break the rule against their group's float64 mean.

    The same float64 test as `members_ok`, fused into one parallel pass with no temporaries.
    """
    return _member_violations(texels, np.asarray(group), np.asarray(means, np.float64),
                              float(eps), float(abs_tol))


@numba.njit(parallel=True, cache=True)
def _member_violations(texels, group, means, eps, abs_tol):
    bad = np.zeros(texels.shape[0], np.bool_)
    for i in numba.prange(texels.shape[0]):
        g = group[i]
        for k in range(texels.shape[1]):
            m = means[g, k]
            if not abs(np.float64(texels[i, k]) - m) <= eps * abs(m) + abs_tol:  # NaN is a violation
                bad[i] = True
                break
    return bad


def validate(texels: np.ndarray, group: np.ndarray, eps: float, abs_tol: float,
             merged: np.ndarray | None = None) -> Violations:
    """Check a grouping against the rule; returns Violations (falsy when valid).

    texels: float32 (N, C); group: int (N,) ids into range(M), every id used; merged:
    optional float32 (M, C) that must equal the float64 group means cast to float32.
    """
    eps, abs_tol = check_params(eps, abs_tol)
    texels = np.asarray(texels)
    group = np.asarray(group)
    if texels.ndim != 2 or group.shape != (len(texels),):
        return Violations(0, 0.0, -1, 0, (f"group has shape {group.shape}, texels {texels.shape}",))
    if len(texels) == 0:
        problems = () if merged is None or len(merged) == 0 else ("merged is not empty for N = 0",)
        return Violations(0, 0.0, -1, 0, problems)
    if not np.issubdtype(group.dtype, np.integer) or group.min() < 0:
        return Violations(0, 0.0, -1, 0, ("group ids must be non-negative integers",))
    n_groups = int(group.max()) + 1 if merged is None else len(merged)
    if group.max() >= n_groups:
        return Violations(0, 0.0, -1, 0, (f"group id {int(group.max())} out of range for {n_groups} merged rows",))
    problems = []
    counts = np.bincount(group, minlength=n_groups)
    if (counts == 0).any():
        problems.append(f"{int((counts == 0).sum())} merged rows have no member (first {int(np.argmin(counts))})")
    means = group_means(texels, group, n_groups)
    if merged is not None:
        used = counts > 0
        mismatch = (np.asarray(merged)[used] != means[used].astype(np.float32)).any(axis=1)
        if mismatch.any():
            problems.append(f"merged differs from the group mean in {int(mismatch.sum())} rows")
    bad = member_violations(texels, group, means, eps, abs_tol)
    worst = 0.0
    for s in range(0, len(texels), _CHUNK):
        worst = max(worst, float(excess_ratio(texels[s:s + _CHUNK], means[group[s:s + _CHUNK]], eps, abs_tol).max()))
    bad_ids = np.unique(group[bad])
    return Violations(int(bad.sum()), worst, int(bad_ids[0]) if len(bad_ids) else -1,
                      len(bad_ids), tuple(problems))


def compact(group: np.ndarray) -> np.ndarray:
    """int32 (N,): non-negative group ids renumbered 0..M-1, keeping their order (O(N), no sort)."""
    group = np.asarray(group)
    if len(group) == 0:
        return np.zeros(0, np.int32)
    new_id = np.cumsum(np.bincount(group) > 0) - 1
    return new_id[group].astype(np.int32)


def repair(texels: np.ndarray, group: np.ndarray, eps: float, abs_tol: float,
           means: bool = True) -> tuple[np.ndarray, int, np.ndarray | None]:
    """(group int32 (N,), how many texels moved, means float64 (M, C), or None when not
    asked for) with every violating member of `group` moved to a group of its own, and the
    float64 means of the result.

    Repeats until valid (a singleton is always valid: its float64 mean is itself). It is the
    last safety net after constructions that are valid up to float rounding. It checks one
    group at a time (`group_violations`): (M, C) float64 means are made only if asked for.
    """
    group = compact(group)
    moved = 0
    while len(group):
        bad = np.flatnonzero(group_violations(texels, group, eps, abs_tol))
        if not len(bad):
            break
        moved += len(bad)
        group = group.copy()
        group[bad] = group.max() + 1 + np.arange(len(bad))
        group = compact(group)
    return group, moved, group_means(texels, group, int(group.max(initial=-1)) + 1) if means else None


def group_violations(texels: np.ndarray, group: np.ndarray, eps: float, abs_tol: float) -> np.ndarray:
    """bool (N,): `member_violations` against `group_means`, the same float64 sums (each
    group's members in input order), one group at a time: no (M, C) array of means, which for
    the blocks layout's rows of 480 values at 12 M texels would be ~4 GB."""
    group = np.asarray(group)
    order = np.argsort(group, kind="stable")
    ordered = group[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]]) if len(group) else np.zeros(0, np.int64)
    return _group_violations(texels, order, np.r_[starts, len(group)], float(eps), float(abs_tol))


@numba.njit(parallel=True, cache=True)
def _group_violations(texels, order, bounds, eps, abs_tol):
    bad = np.zeros(texels.shape[0], np.bool_)
    n_channels = texels.shape[1]
    for g in numba.prange(len(bounds) - 1):
        a, b = bounds[g], bounds[g + 1]
        mean = np.zeros(n_channels)
        for j in range(a, b):
            for k in range(n_channels):
                mean[k] += np.float64(texels[order[j], k])
        mean /= np.float64(b - a)
        for j in range(a, b):
            i = order[j]
            for k in range(n_channels):
                m = mean[k]
                if not abs(np.float64(texels[i, k]) - m) <= eps * abs(m) + abs_tol:  # NaN is a violation
                    bad[i] = True
                    break
    return bad
