"""The fast merge: kmeans++ clusters, coarse log-space buckets, the exact rule inside them in parallel rounds.

Pipeline (every stage timed in `stats`):
1. kmeans++ clusters (kmeans.py), sizes capped; the label is part of every bucket key, so
   clusters are independent units of work.
2. For each pass (a grid of `width` cells in u, see grid.py, with its own random shift):
   bucket the texels still ungrouped by (cluster, cell) with a host sort of packed keys.
3. Inside every bucket at once, rounds of the study's greedy step: the first remaining
   texel (random priority) is the seed and every texel of its bucket within the rule's
   window of the seed is a candidate (one jitted kernel); violators of the candidate
   group's mean are dropped PRUNE_STEPS times, and a group that still breaks the rule
   falls back to the half window around its seed, valid by construction (a second
   kernel). Groups of one go back to the pool for the next pass, whose shifted, finer
   grid catches neighbours across a wall. Both kernels run over all buckets of all
   clusters as segments, in blocks of whole segments, n_devices blocks per call through
   shard_map over the devices of all processes (devices.py; the result does not depend on
   the device count).
4. Leftover singletons join an existing group whose mean shares their cell in a few more
   grids, where the rule still holds for them and every member against the updated mean.
5. Every group is validated in float64 (criterion.repair) and any violator (float32
   rounding in the kernels) is split off: no violation is ever emitted.

Why not buckets that are valid by construction (grid cells of width <= 1 in u, see
grid.py)? `benchmarks/merge.py` measures them (plus step 4) as its "grid" rows: 30 cell
walls cut smooth regions apart, and they stay below both the exact merge and this one.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P
from tqdm import tqdm

from jaxlm.contracts.stages import Stages
from jaxlm.merging import criterion, devices, grid, kmeans

# Coarse to fine: reduction against time measured on the monastery bakes and synthetic data.
DEFAULT_PASSES = ((32.0, 16), (16.0, 8), (8.0, 8), (32.0, 8), (16.0, 8))  # (bucket width in u, max rounds)
ATTACH_WIDTHS = (4.0, 4.0, 8.0, 8.0, 16.0, 16.0)  # grids that pair leftover singletons with groups
PRUNE_STEPS = 1  # 3 steps changed M by 3 in 287k on monastery_1024, for 20 % more round time
_MARGIN = np.float32(2.0 ** -12)  # float32 decisions are this much stricter than the rule
_MIN_LOCAL = 1 << 12
CHUNK_ROWS = 1 << 18  # rows per device per kernel call


def _ok32(x, m, eps, abs_tol):
    """bool (n,): rows of x within the rule of m (float32, conservative by _MARGIN)."""
    bound = (eps * jnp.abs(m) + abs_tol) * (1 - _MARGIN)
    return jnp.all(jnp.abs(x - m) <= bound, axis=1)


def _window_local(x, seed_of, valid, *, eps, abs_tol):
    """bool (L,): rows within the rule's window around their segment's seed (the study's search)."""
    return valid & _ok32(x, x[seed_of], eps, abs_tol)


def _prune_local(x, seg, seed_of, is_seed, valid, *, eps, abs_tol):
    """The members kept in each segment's group, one device's block of candidate rows.

    x: float32 (L, C) candidate rows sorted by segment; seg: int32 (L,) nondecreasing;
    seed_of: int32 (L,) local row of the segment's seed; is_seed, valid: bool (L,).
    Returns keep bool (L,), each segment's kept rows valid in float32 (conservatively).
    """
    n = x.shape[0]
    seg_sum = functools.partial(jax.ops.segment_sum, segment_ids=seg, num_segments=n, indices_are_sorted=True)
    seg_max = functools.partial(jax.ops.segment_max, segment_ids=seg, num_segments=n, indices_are_sorted=True)
    xs = x[seed_of]
    d = x - xs  # centred on the seed: small values, accurate float32 sums

    def check(keep):
        count = seg_sum(keep.astype(jnp.float32))
        mean = xs + (seg_sum(jnp.where(keep[:, None], d, 0)) / jnp.maximum(count, 1)[:, None])[seg]
        ok = _ok32(x, mean, eps, abs_tol)
        return ok, seg_max((keep & ~ok).astype(jnp.int32))[seg] > 0

    keep = valid
    for _ in range(PRUNE_STEPS):  # drop the violators of groups that break the rule
        ok, seg_bad = check(keep)
        keep = keep & (ok | is_seed | ~seg_bad)
    _, seg_bad = check(keep)
    # Groups still bad fall back to the half window, valid by construction: members within
    # h*b(s) of the seed s (b = eps|s| + abs_tol) have |x - m| <= 2h*b(s) <= b(m) for h = 1/(2 + eps).
    h = 1.0 / (2.0 + eps)
    half = valid & _ok32(x, xs, h * eps, h * abs_tol)
    return jnp.where(seg_bad, half, keep)


@functools.lru_cache(maxsize=None)
def _sharded(kernel, n_args: int, eps: float, abs_tol: float):
    """(kernel jitted and shard_mapped over devices.mesh(), its input sharding).

    The result comes back replicated: every process (with jax.distributed) reads all of it.
    """
    mesh = devices.mesh()
    local = functools.partial(kernel, eps=np.float32(eps), abs_tol=np.float32(abs_tol))
    mapped = jax.shard_map(local, mesh=mesh, in_specs=(P("d"),) * n_args, out_specs=P("d"))
    return jax.jit(mapped, out_shardings=devices.replicated(mesh)), devices.by_rows(mesh)


def _block_bounds(seg: np.ndarray, size: int) -> np.ndarray:
    """int64 boundaries of consecutive blocks of whole segments, each at most `size` rows.

    seg: int32 (n,) nondecreasing, no segment longer than size (clusters are capped).
    """
    n = len(seg)
    starts = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    bounds = [0]
    while bounds[-1] < n:
        target = bounds[-1] + size
        bounds.append(n if target >= n else int(starts[np.searchsorted(starts, target, side="right") - 1]))
    return np.array(bounds)


def _run_blocks(kernel, n_args: int, texels: np.ndarray, rows: np.ndarray, seg: np.ndarray,
                eps: float, abs_tol: float) -> np.ndarray:
    """bool (n,): kernel applied to blocks of whole segments, n_devices blocks per call.

    texels: float32 (N, C); rows: int (n,) the texels to process, in the order of seg
    int32 (n,) nondecreasing; the first row of each segment is its seed. Rows are
    gathered block by block into buffers allocated once, so no (n, C) copy is made.
    Every call has the same shape (blocks padded to a power of two, at most CHUNK_ROWS
    unless a segment is longer), so the kernel compiles once per size class. The kernel
    gets (x, seg, seed_of, is_seed, valid)[:n_args] in block-local indices; padding rows
    are invalid and in a trailing segment of their own, so whatever they hold (stale rows
    of earlier blocks) changes no valid row's result.
    """
    n = len(seg)
    if n == 0:
        return np.zeros(0, bool)
    n_dev = len(jax.devices())
    is_start = np.r_[True, seg[1:] != seg[:-1]]
    longest = int(np.diff(np.r_[np.flatnonzero(is_start), n]).max())
    size = max(_MIN_LOCAL, _pow2(longest), min(CHUNK_ROWS, _pow2(-(-n // n_dev))))
    bounds = _block_bounds(seg, size)
    kernel_fn, rows_sharding = _sharded(kernel, n_args, eps, abs_tol)
    xb = np.zeros((n_dev * size, texels.shape[1]), np.float32)
    segb = np.zeros(n_dev * size, np.int32)
    seed_of = np.zeros(n_dev * size, np.int32)
    is_seed = np.zeros(n_dev * size, bool)
    valid = np.zeros(n_dev * size, bool)
    out = np.empty(n, bool)
    for first_block in range(0, len(bounds) - 1, n_dev):
        blocks = [(bounds[i], bounds[i + 1]) for i in range(first_block, min(first_block + n_dev, len(bounds) - 1))]
        valid[:] = False
        is_seed[:] = False
        segb[:] = 0
        seed_of[:] = 0
        for d, (a, b) in enumerate(blocks):
            o = d * size
            np.take(texels, rows[a:b], axis=0, out=xb[o:o + b - a])
            first = is_start[a:b].copy()
            first[0] = True
            local_seg = np.cumsum(first) - 1
            segb[o:o + b - a] = local_seg
            segb[o + b - a:o + size] = local_seg[-1] + 1  # padding: one trailing segment
            seed_of[o:o + b - a] = np.flatnonzero(first)[local_seg]
            is_seed[o:o + b - a] = first
            valid[o:o + b - a] = True
        args = (xb, segb, seed_of, is_seed, valid) if n_args == 5 else (xb, seed_of, valid)
        res = np.asarray(kernel_fn(*(devices.put(a, rows_sharding) for a in args)))
        for d, (a, b) in enumerate(blocks):
            out[a:b] = res[d * size:d * size + b - a]
    return out


def _pow2(n: int) -> int:
    """The smallest power of two >= n (n >= 1)."""
    return 1 << int(max(n, 1) - 1).bit_length()


def greedy_round(texels: np.ndarray, rows: np.ndarray, seg: np.ndarray, eps: float, abs_tol: float) -> np.ndarray:
    """keep bool (n,): one greedy step in every segment (bucket) at once.

    texels: float32 (N, C); rows: int64 (n,) the texels taking part, sorted by seg int32
    (n,) nondecreasing; the first row of each segment is its seed. The rows within the
    window of their seed are the candidates, which are then pruned until each group
    satisfies the rule against its own mean.
    """
    cand = np.flatnonzero(_run_blocks(_window_local, 3, texels, rows, seg, eps, abs_tol))
    keep = np.zeros(len(seg), bool)
    keep[cand] = _run_blocks(_prune_local, 5, texels, rows[cand], seg[cand], eps, abs_tol)
    return keep


def bucket_pass(texels: np.ndarray, rows: np.ndarray, label: np.ndarray, width: float, rounds: int,
                shift: np.ndarray, rank: np.ndarray, *, eps: float, abs_tol: float, stages: Stages):
    """Greedy groups inside the buckets of one grid: (members, seeds, leftover rows), int64.

    rows: int64 (P,) the texels still ungrouped; rank: their priority (a permutation of
    range(P)). members[i] belongs to the group named by its seed row seeds[i]; every group
    has two or more members. leftover: rows in no group (singletons, or out of rounds).
    stages times "hash", "sort" and "rounds" (summed over the passes).
    """
    with stages.stage("hash"):
        hashes = grid.hash_rows(texels, rows, label, width, shift, eps, abs_tol)
    with stages.stage("sort"):
        order, seg = grid.bucket_order(hashes, rank)
        del hashes
        rows = rows[order]
        del order
    with stages.stage("rounds"):
        empty = np.zeros(0, np.int64)
        members, seeds, leftover = [empty], [empty], []
        for _ in range(rounds):
            if not len(rows):
                break
            keep = greedy_round(texels, rows, seg, eps, abs_tol)
            taken = np.flatnonzero(keep)  # sorted, so each group is a run starting at its seed
            starts = np.r_[True, seg[taken][1:] != seg[taken][:-1]] if len(taken) else np.zeros(0, bool)
            gid = np.cumsum(starts) - 1
            pair = np.bincount(gid)[gid] >= 2
            leftover.append(rows[taken[~pair]])
            members.append(rows[taken[pair]])
            seeds.append(rows[taken[np.flatnonzero(starts)[gid[pair]]]])
            alive = np.flatnonzero(~keep)
            rows, seg = rows[alive], seg[alive]
        leftover.append(rows)
    return np.concatenate(members), np.concatenate(seeds), np.concatenate(leftover)


def attach_singletons(texels: np.ndarray, group: np.ndarray, label: np.ndarray, *, eps: float, abs_tol: float,
                      seed: int) -> tuple[np.ndarray, int]:
    """(group (N,), how many attached): leftover singletons joined to existing groups.

    For each grid of ATTACH_WIDTHS (with its own shift), every singleton is hashed with its
    cluster label and matched to a group of two or more whose float32 mean falls in the
    same cell; one singleton per group per grid is tried, and it joins only if it and every
    member satisfy the rule against the updated float64 mean. Means and counts are updated
    in place, so each grid costs a hash of the groups and of the singletons.
    """
    counts = np.bincount(group)
    multi = np.flatnonzero(counts >= 2)
    single = np.flatnonzero(counts[group] == 1)
    if not len(single) or not len(multi):
        return group, 0
    index = np.full(len(counts), len(multi), np.int64)  # singletons and unused ids -> a spare slot
    index[multi] = np.arange(len(multi))
    means = criterion.group_means(texels, index[group], len(multi) + 1)[:-1]
    n_members = counts[multi].astype(np.float64)
    group_label = np.zeros(len(counts), np.int32)
    group_label[group] = label  # a group never spans two clusters (the label is in every key)
    group_label = group_label[multi]
    group = group.copy()
    attached = 0
    for i, width in enumerate(ATTACH_WIDTHS):
        if not len(single):
            break
        shift = grid.grid_shift(seed, 1000 + i, texels.shape[1])
        group_keys = grid.hash_rows(means.astype(np.float32), None, group_label, width, shift, eps, abs_tol)
        single_keys = grid.hash_rows(texels, single, label, width, shift, eps, abs_tol)
        by_key = np.argsort(group_keys, kind="stable")
        pos = np.minimum(np.searchsorted(group_keys[by_key], single_keys), len(multi) - 1)
        found = np.flatnonzero(group_keys[by_key[pos]] == single_keys)
        target, first = np.unique(by_key[pos[found]], return_index=True)  # one singleton per group
        tried = found[first]  # positions in `single`
        new_mean = (means[target] * n_members[target, None] + texels[single[tried]]) / (n_members[target, None] + 1)
        ok = criterion.members_ok(texels[single[tried]], new_mean, eps, abs_tol)
        slot = np.full(len(counts), -1, np.int64)
        slot[multi[target]] = np.arange(len(target))
        members = np.flatnonzero(slot[group] >= 0)
        for s in range(0, len(members), 1 << 18):  # chunks: float64 temporaries stay small
            rows = members[s:s + (1 << 18)]
            bad = ~criterion.members_ok(texels[rows], new_mean[slot[group[rows]]], eps, abs_tol)
            ok[slot[group[rows[bad]]]] = False
        target, tried = target[ok], tried[ok]
        group[single[tried]] = multi[target]
        means[target] = new_mean[ok]
        n_members[target] += 1
        single = np.delete(single, tried)
        attached += len(tried)
    return group, attached


def fast_merge(texels: np.ndarray, *, eps: float, abs_tol: float, seed: int, max_cluster_size: int,
               passes: tuple[float, ...] = DEFAULT_PASSES, progress: bool = True,
               stats: dict | None = None, stages: Stages | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(group int32 (N,), means float64 (M, C)): group id per texel (0..M-1 ordered by the
    row of each group's seed), valid in float64 (checked and repaired), and the group means.

    texels: float32 (N, C). stats (optional dict) receives counters; stages (optional) times
    kmeans, hash, sort, rounds, attach and validate.
    """
    stats = {} if stats is None else stats
    stages = Stages() if stages is None else stages
    n = len(texels)
    if n == 0:
        return np.zeros(0, np.int32), np.zeros((0, texels.shape[1]))
    with stages.stage("kmeans"):
        label = kmeans.cluster(texels, k=-(-n // max_cluster_size), max_size=max_cluster_size,
                               eps=eps, abs_tol=abs_tol, seed=seed)
    stats["clusters"] = int(label.max()) + 1
    rng = np.random.default_rng(seed)
    group = np.full(n, -1, np.int64)  # the seed's row id names each group until compaction
    rows = np.arange(n, dtype=np.int64)
    for i, (width, rounds) in enumerate(tqdm(passes, desc="fast merge passes", disable=None if progress else True)):
        members, seeds, rows = bucket_pass(texels, rows, label, width, rounds, grid.grid_shift(seed, i, texels.shape[1]),
                                           rng.permutation(len(rows)), eps=eps, abs_tol=abs_tol, stages=stages)
        group[members] = seeds
    group[rows] = rows
    with stages.stage("attach"):
        group = criterion.compact(group)
        group, stats["attached"] = attach_singletons(texels, group, label, eps=eps, abs_tol=abs_tol, seed=seed)
    with stages.stage("validate"):
        checked, stats["repaired"], means = criterion.repair(texels, group, eps, abs_tol)
    return checked, means
