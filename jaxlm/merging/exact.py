"""The study's exact merge, made strict: the reference the fast merge is measured against.

For a random unprocessed texel p (seeded order), a binary search in each coordinate's sorted
array finds the texels within the rule's window of p (|x_k - p_k| <= eps|p_k| + abs_tol), the
windows are intersected, and members are dropped (the worst first) until the group satisfies
the rule against its own mean. Merged texels take no part in later groups.

All 30 sorted arrays live in one uint64 array of (channel << 32 | order-preserving float
key), so the 60 binary searches of one seed are a single `np.searchsorted` call; the
intersection scans the narrowest window only and checks the other channels directly.
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from jaxlm.merging import criterion


def float_keys(values: np.ndarray) -> np.ndarray:
    """uint64 keys of float32 values that sort like the values (-0.0 counts as +0.0)."""
    bits = (np.asarray(values, np.float32) + np.float32(0.0)).view(np.uint32)
    flip = np.where(bits >> 31, np.uint32(0xFFFFFFFF), np.uint32(0x80000000))
    return (bits ^ flip).astype(np.uint64)


class SortedChannels:
    """Per-channel sorted texel ids of the texels still alive, searchable all at once.

    keys: uint64 (C*L,) channel-major; ids: int32 (C*L,) texel id at each position.
    """

    def __init__(self, texels: np.ndarray, alive: np.ndarray):
        rows = np.flatnonzero(alive).astype(np.int32)
        n_channels = texels.shape[1]
        self.length = len(rows)
        self.ids = np.empty(n_channels * len(rows), np.int32)
        self.keys = np.empty(n_channels * len(rows), np.uint64)
        for k in range(n_channels):
            col = texels[rows, k]
            order = np.argsort(col, kind="stable")
            sl = slice(k * len(rows), (k + 1) * len(rows))
            self.ids[sl] = rows[order]
            self.keys[sl] = float_keys(col[order]) | (np.uint64(k) << np.uint64(32))
        self.channel_base = np.uint64(1 << 32) * np.arange(n_channels, dtype=np.uint64)

    def window(self, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """int32 ids of alive-at-build texels with low_k <= x_k <= high_k in the narrowest channel.

        low, high: float64 (C,); they are widened to float32 outward, so the result is a
        superset of the float64 window in that channel (the caller filters exactly).
        """
        lo32 = np.nextafter(low.astype(np.float32), np.float32(-np.inf))
        hi32 = np.nextafter(high.astype(np.float32), np.float32(np.inf))
        queries = np.concatenate([float_keys(lo32), float_keys(hi32)]) | np.concatenate([self.channel_base] * 2)
        pos = np.searchsorted(self.keys, queries)
        n = len(low)
        start, stop = pos[:n], pos[n:]
        k = int(np.argmin(stop - start))
        return self.ids[start[k]:stop[k]]


def prune(x: np.ndarray, eps: float, abs_tol: float) -> np.ndarray:
    """bool (n,): members kept so that the kept rows satisfy the rule against their own mean.

    x: float64 (n, C) with the seed in row 0, which is never dropped. Drops the worst member
    (largest excess ratio) one at a time, a quarter of the violators at once when many.
    """
    keep = np.ones(len(x), bool)
    while True:
        rows = np.flatnonzero(keep)
        mean = x[rows].mean(axis=0)
        ratio = criterion.excess_ratio(x[rows], mean, eps, abs_tol)
        ok = criterion.members_ok(x[rows], mean, eps, abs_tol)
        if ok.all():
            return keep
        ratio[0] = -1.0  # the seed stays
        ratio[ok] = -1.0
        n_drop = max(1, int((~ok).sum()) // 4)
        keep[rows[np.argsort(-ratio, kind="stable")[:n_drop]]] = False


def exact_merge(texels: np.ndarray, *, eps: float, abs_tol: float, seed: int,
                progress: bool = True) -> np.ndarray:
    """int32 (N,) group id per texel (0..M-1 in the order the seeds were taken).

    texels: float32 (N, C). Seeded: the order in which unprocessed texels are taken as seeds
    is a permutation drawn from `seed`. The result is valid (checked and, where float
    rounding of the mean disagrees with the final validator, repaired).
    """
    n = len(texels)
    group = np.full(n, -1, np.int64)
    if n == 0:
        return group.astype(np.int32)
    alive = np.ones(n, bool)
    index = SortedChannels(texels, alive)
    order = np.random.default_rng(seed).permutation(n)
    next_id = 0
    n_alive = n
    with tqdm(total=n, desc="exact merge", unit="texel", disable=None if progress else True,
              mininterval=0.5) as bar:
        for i in order:
            if not alive[i]:
                continue
            p = texels[i].astype(np.float64)
            half = criterion.allowed(p, eps, abs_tol)
            cand = index.window(p - half, p + half)
            cand = cand[alive[cand]]
            cand = cand[criterion.members_ok(texels[cand], p, eps, abs_tol)] if len(cand) > 1 else cand
            # The seed first: prune never drops row 0.
            cand = np.concatenate([[i], cand[cand != i]])
            if len(cand) > 1:
                cand = cand[prune(texels[cand].astype(np.float64), eps, abs_tol)]
            group[cand] = next_id
            next_id += 1
            alive[cand] = False
            n_alive -= len(cand)
            bar.update(len(cand))
            # Dead entries slow every later scan; rebuild once they outnumber the living.
            if n_alive and index.length > 2 * n_alive + 1024:
                index = SortedChannels(texels, alive)
    return criterion.repair(texels, group, eps, abs_tol)[0]
