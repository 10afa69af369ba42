"""The study's exact merge, made strict: the reference the fast merge is measured against.

For a random unprocessed texel p (seeded order), a binary search in each coordinate's sorted
array finds the texels within the rule's window of p (|x_k - p_k| <= eps|p_k| + abs_tol), the
windows are intersected, and members are dropped (the worst first) until the group satisfies
the rule against its own mean. Merged texels take no part in later groups.

All 30 sorted arrays live in one uint32 array of order-preserving float keys, channel after
channel. Of the 60 binary searches of one seed, all but two go to a sketch of every
SKETCH_STRIDE-th key, held as channel << 32 | key so that one search covers every channel
(small enough to stay in cache: a search in the whole array waits on memory at every step),
which finds the narrowest window to within SKETCH_STRIDE at each end;
the exact search then runs in that channel only, in the stride the sketch found. The
intersection scans that window only and checks the other channels directly; its texels are
taken in id order, so the groups do not depend on which channel's window was scanned. The
scan is compiled (`_scan`), and so is a seed that is a group of its own, most of them; a
seed with candidates goes back to numpy's `prune`.

Rows of P positions (the blocks layout's 4x4 blocks: 16 positions x 30 channels, `pool=16`)
are indexed by their mean over the positions instead: a row within the rule of a seed at every
position is within the mean of the allowed widths in the mean (|mean(x - s)| <= mean|x - s|), so
the windows still hold every candidate, and the scan checks all P x C values. The groups are the
same; the index is P times smaller (at 12 M texels, 0.24 GB instead of 3.8 GB) and a seed
searches C channels, not P x C.
"""

from __future__ import annotations

import numba
import numpy as np
from tqdm import tqdm

from jaxlm.merging import criterion


def float_keys(values: np.ndarray) -> np.ndarray:
    """uint32 keys of float32 values that sort like the values (-0.0 counts as +0.0)."""
    bits = (np.asarray(values, np.float32) + np.float32(0.0)).view(np.uint32)
    flip = np.where(bits >> 31, np.uint32(0xFFFFFFFF), np.uint32(0x80000000))
    return bits ^ flip


SKETCH_STRIDE = 64
WINDOW_BATCH = 1024   # seeds whose windows are searched at once


class SortedChannels:
    """Per-channel sorted texel ids of the texels still alive, searchable all at once.

    keys: uint32 (C*L,) `float_keys`, channel-major, each channel's L sorted; ids: int32 (C*L,)
    the texel at each position; sketch: uint64 (ceil(C*L / SKETCH_STRIDE),) every
    SKETCH_STRIDE-th position's channel << 32 | key (sorted: the sketch of the whole index).
    """

    def __init__(self, texels: np.ndarray):
        n, self.n_channels = texels.shape
        self.length = n
        self.ids = np.empty(self.n_channels * n, np.int32)
        self.keys = np.empty(self.n_channels * n, np.uint32)
        for k in range(self.n_channels):
            col = texels[:, k]
            order = np.argsort(col, kind="stable")
            self.ids[k * n:(k + 1) * n] = order
            self.keys[k * n:(k + 1) * n] = float_keys(col[order])
        self._sketch()

    def _sketch(self) -> None:
        at = np.arange(0, len(self.keys), SKETCH_STRIDE)
        channel = (at // max(self.length, 1)).astype(np.uint64)
        self.sketch = channel << np.uint64(32) | self.keys[at].astype(np.uint64)

    def keep(self, alive: np.ndarray) -> None:
        """Drop the texels that are no longer alive (bool (N,)); every channel keeps the same
        texels, so each stays sorted and L long."""
        kept = alive[self.ids]
        self.ids, self.keys = self.ids[kept], self.keys[kept]
        self.length = len(self.ids) // self.n_channels
        self._sketch()

    def windows(self, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """start, stop int64 (S,): where in `ids` the alive-at-build texels with
        low_k <= x_k <= high_k lie, for each of S windows, in the channel k of the narrowest
        window as the sketch sees it (any channel gives a superset).

        low, high: float64 (S, C); they are widened to float32 outward, so each result is a
        superset of the float64 window in that channel (the caller filters exactly).
        """
        n_windows, n_channels = low.shape
        keys = np.concatenate([float_keys(np.nextafter(low.astype(np.float32), np.float32(-np.inf))),
                               float_keys(np.nextafter(high.astype(np.float32), np.float32(np.inf)))], axis=1)
        channel = np.tile(np.arange(n_channels, dtype=np.uint64), 2) << np.uint64(32)
        rough = np.searchsorted(self.sketch, channel | keys.astype(np.uint64))              # (S, 2C)
        k = np.argmin(rough[:, n_channels:] - rough[:, :n_channels], axis=1)
        rows = np.arange(n_windows)
        return tuple(self._positions(k, keys[rows, k + side], rough[rows, k + side]) for side in (0, n_channels))

    def _positions(self, k: np.ndarray, key: np.ndarray, rough: np.ndarray) -> np.ndarray:
        """int64 (S,): where each key (uint32) would go in its channel k, given rough, where it
        goes in the sketch: in the stride before that sketch entry, and in channel k's L."""
        if len(self.keys) == 0:
            return np.zeros(len(key), np.int64)
        lo = np.maximum((rough - 1) * SKETCH_STRIDE, k * self.length)
        hi = np.minimum(rough * SKETCH_STRIDE + 1, (k + 1) * self.length)
        span = lo[:, None] + np.arange(SKETCH_STRIDE + 1)
        below = (self.keys[np.minimum(span, len(self.keys) - 1)] < key[:, None]) & (span < hi[:, None])
        return lo + below.sum(axis=1)


def prune(x: np.ndarray, eps: float, abs_tol: float) -> np.ndarray:
    """bool (n,): members kept so that the kept rows satisfy the rule against their own mean.

    x: float32 (n, C) with the seed in row 0, which is never dropped. Drops the worst member
    (largest excess ratio) one at a time, a quarter of the violators at once when many.
    """
    keep = np.ones(len(x), bool)
    while True:
        rows = np.flatnonzero(keep)
        ok, ratio = _rule_pass(x, rows, eps, abs_tol)
        if ok.all():
            return keep
        ratio[0] = -1.0  # the seed stays
        ratio[ok] = -1.0
        n_drop = max(1, int((~ok).sum()) // 4)
        keep[rows[np.argsort(-ratio, kind="stable")[:n_drop]]] = False


@numba.njit(cache=True)
def _rule_pass(x, rows, eps, abs_tol):
    """(ok bool (k,), ratio float64 (k,)) of the rows x[rows] against their float64 mean:
    criterion.members_ok and criterion.excess_ratio, the same arithmetic (the mean summed row
    after row, as numpy sums axis 0), without (k, C) temporaries: a group of a level's black
    blocks holds 10^5 rows of 480 values."""
    n_channels = x.shape[1]
    mean = np.zeros(n_channels)
    for r in rows:
        for k in range(n_channels):
            mean[k] += np.float64(x[r, k])
    mean /= len(rows)
    bound = eps * np.abs(mean) + abs_tol
    ok = np.empty(len(rows), np.bool_)
    ratio = np.empty(len(rows))
    for i in range(len(rows)):
        good, worst = True, 0.0
        for k in range(n_channels):
            dev = abs(np.float64(x[rows[i], k]) - mean[k])
            if not dev <= bound[k]:
                good = False
            q = dev / bound[k] if bound[k] > 0 else (np.inf if dev > 0 else 0.0)
            worst = max(worst, q)
        ok[i], ratio[i] = good, worst
    return ok, ratio


@numba.njit(cache=True, inline="always")
def _compact_due(length: int, n_alive: int) -> bool:
    return n_alive > 0 and length > 2 * n_alive + 1024


@numba.njit(cache=True)
def _scan(ids, starts, stops, order, positions, b, alive, texels, eps, abs_tol, group, next_id, n_alive,
          length, found):
    """Take the batch's seeds order[positions[b:]] in turn: a seed with no other alive texel
    within the rule (float64: |x - p| <= eps |p| + abs_tol) in its window [starts, stops) of
    ids is a group of its own (group, alive updated in place). Returns (b', count, next_id,
    n_alive) after the seed b' - 1 that has `count` > 0 such texels (in found[:count], window
    order: the caller prunes and groups it), or after which the index is due for compaction,
    or at the batch's end (b' = len(positions), count 0)."""
    n_channels = texels.shape[1]
    while b < len(positions):
        i = order[positions[b]]
        start, stop = starts[b], stops[b]
        b += 1
        if not alive[i]:
            continue
        count = 0
        for at in range(start, stop):
            c = ids[at]
            if c == i or not alive[c]:
                continue
            ok = True
            for k in range(n_channels):
                p = np.float64(texels[i, k])
                if not abs(np.float64(texels[c, k]) - p) <= eps * abs(p) + abs_tol:
                    ok = False
                    break
            if ok:
                found[count] = c
                count += 1
        if count:
            return b, count, next_id, n_alive
        group[i] = next_id
        next_id += 1
        alive[i] = False
        n_alive -= 1
        if _compact_due(length, n_alive):
            break
    return b, 0, next_id, n_alive


def pooled_windows(seeds: np.ndarray, centre: np.ndarray, eps: float, abs_tol: float,
                   pool: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float64 (S, C / pool): the windows, in the index of means over `pool`
    positions (module doc), that hold every row within the rule of each seed.

    seeds: float64 (S, C) rows of pool positions x C / pool channels (position-major);
    centre: float64 (S, C / pool) their means over the positions. The reach, the mean of the
    allowed widths, is widened by 1e-9 of the values' scale: float64 rounding of the means and
    sums is ~1e-15 of it, and a superset only costs a few more rows to check.
    """
    half = criterion.allowed(seeds, eps, abs_tol).reshape(len(seeds), pool, -1)
    scale = np.abs(seeds).reshape(half.shape).mean(axis=1)
    reach = half.mean(axis=1)
    reach += 1e-9 * (scale + reach)
    return centre - reach, centre + reach


def exact_merge(texels: np.ndarray, *, eps: float, abs_tol: float, seed: int,
                progress: bool = True, pool: int = 1) -> np.ndarray:
    """int32 (N,) group id per texel (0..M-1 in the order the seeds were taken).

    texels: float32 (N, C). Seeded: the order in which unprocessed texels are taken as seeds
    is a permutation drawn from `seed`. The result is valid (checked and, where float
    rounding of the mean disagrees with the final validator, repaired). pool: each row is
    `pool` positions of C / pool channels, position-major, and the index holds their means
    (module doc; the same groups as pool=1, with a pool times smaller index).
    """
    n = len(texels)
    group = np.full(n, -1, np.int64)
    if n == 0:
        return group.astype(np.int32)
    if pool < 1 or texels.shape[1] % pool:
        raise ValueError(f"pool {pool} must divide the {texels.shape[1]} channels")
    alive = np.ones(n, bool)
    pooled = texels.reshape(n, pool, -1).mean(axis=1, dtype=np.float64) if pool > 1 else None
    index = SortedChannels(texels if pooled is None else pooled.astype(np.float32))
    order = np.random.default_rng(seed).permutation(n)
    next_id = 0
    n_alive = n
    at = 0   # the next position in `order`
    with tqdm(total=n, desc="exact merge", unit="texel", disable=None if progress else True,
              mininterval=0.5) as bar:
        while at < n:
            # The windows of the next alive seeds at once (they depend on the seed alone); a
            # seed merged into an earlier group of the batch is skipped.
            positions = at + np.flatnonzero(alive[order[at:at + WINDOW_BATCH]])
            at += WINDOW_BATCH
            seeds = texels[order[positions]].astype(np.float64)
            if pooled is None:
                half = criterion.allowed(seeds, eps, abs_tol)
                starts, stops = index.windows(seeds - half, seeds + half)
            else:
                starts, stops = index.windows(*pooled_windows(seeds, pooled[order[positions]], eps, abs_tol, pool))
            found = np.empty(int((stops - starts).max(initial=0)), np.int64)
            b = 0
            while b < len(positions):
                was_alive = n_alive
                b, count, next_id, n_alive = _scan(index.ids, starts, stops, order, positions, b, alive, texels,
                                                   eps, abs_tol, group, next_id, n_alive, index.length, found)
                if count:   # the seed b - 1 has candidates: its group is pruned to the rule
                    # The seed first: prune never drops row 0.
                    cand = np.concatenate([[order[positions[b - 1]]], np.sort(found[:count])])
                    cand = cand[prune(texels[cand], eps, abs_tol)]
                    group[cand] = next_id
                    next_id += 1
                    alive[cand] = False
                    n_alive -= len(cand)
                bar.update(was_alive - n_alive)
                # Dead entries slow every later scan; drop them once they outnumber the living
                # (the batch's windows are then stale: the next batch starts after this seed).
                if _compact_due(index.length, n_alive):
                    index.keep(alive)
                    at = positions[b - 1] + 1
                    break
    return criterion.repair(texels, group, eps, abs_tol, means=False)[0]
