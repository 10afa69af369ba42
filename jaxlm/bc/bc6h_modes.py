"""BC6H modes beyond 11, fitted in JAX: the delta-coded single-region modes 12-14 and the
two-region modes 1-10 with a partition search.

Arrays are block-last, as in bc6h.py: targets (3,16,B), endpoints (3,B). A candidate is
(err (B,), mode (B,), endpoints int32 (4,3,B) in the mode's own quantized units,
absolute (deltas are applied when packing), partition (B,), index (16,B)); every candidate
is scored exactly on the decoder's arithmetic, and each block keeps its best.

- Modes 12-14 (11, 12, 16-bit base endpoint, 9/8/4-bit signed delta) start from the
  continuous endpoints of the mode-11 fit: quantize, shrink the pair to the delta range,
  choose indices, then `rounds` of weighted LS refit and ±1 polish.
- Modes 1-10 (3-bit indices, 32 partitions): the partitions are ranked by an estimate (each
  subset's spread off its principal axis plus the 8-level quantization along it, on the
  interpolation scale); the best `partitions` of them per block are fitted (masked principal
  axis, weighted LS at 16-bit precision), then quantized in every mode asked for, the
  deltas clamped to the mode's range, indices chosen with the anchors' top bit clear.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxlm.bc import bc6h, layout
from jaxlm.contracts.errors import JaxlmError

_W3 = jnp.asarray(layout.WEIGHTS3, jnp.int32)
_W4 = jnp.asarray(layout.WEIGHTS4, jnp.int32)
_PARTITIONS = jnp.asarray(layout.PARTITIONS, jnp.int32)          # (32, 16): subset of each texel
_ANCHOR2 = jnp.asarray(layout.ANCHOR2, jnp.int32)                # (32,)
SINGLE_DELTA_MODES = (12, 13, 14)
TWO_REGION_MODES = tuple(range(1, 11))
FULL_BITS = 16   # the interpolation scale itself: an unquantized fit decodes exactly


def mode_table(numbers) -> dict[str, jnp.ndarray]:
    """The precisions of modes `numbers`, stacked for a lax.scan over them: number, bits
    (M,) int32; transformed (M,) bool; lo, hi (M,3,1) int32, the range of the signed deltas
    per channel; limit (M,3,1) = min(−lo, hi) (symmetric, so that swapping a pair's
    endpoints keeps it storable)."""
    modes = [layout.MODES[n] for n in numbers]
    hi = np.array([[[(1 << (d - 1)) - 1] for d in m.delta_bits] for m in modes], np.int32)
    return {"number": jnp.asarray(numbers, jnp.int32),
            "bits": jnp.asarray([m.endpoint_bits for m in modes], jnp.int32),
            "transformed": jnp.asarray([m.transformed for m in modes]),
            "lo": jnp.asarray(-hi - 1), "hi": jnp.asarray(hi), "limit": jnp.asarray(hi)}


def _fit_into(a0, a1, limit):
    """Move int (3,B) endpoints toward each other until |a1 − a0| ≤ limit (3,1), splitting
    the excess between them (the pair keeps its middle)."""
    d = a1 - a0
    over = jnp.maximum(jnp.abs(d) - limit, 0)
    s = jnp.sign(d)
    return a0 + s * ((over + 1) // 2), a1 - s * (over // 2)


# ---------------------------------------------------------------- modes 12-14

def _single_region_mode(table, e0, e1, target, interp, tangent, signed, metric, rounds):
    """One of modes 12-14 (`table`: one row of mode_table, traced) from continuous
    endpoints e0, e1 (3,B) on the interpolation scale: candidate tuple, texel 0's index < 8
    (endpoints swapped if needed)."""
    bits, limit = table["bits"], table["limit"]

    def scored(a0, a1):
        a0, a1 = _fit_into(a0, a1, limit)
        index, err = bc6h._pick(bc6h._palette_metric(a0, a1, signed, metric, bits), target)
        return a0, a1, index, err

    best = scored(bc6h._quantize(e0, signed, bits), bc6h._quantize(e1, signed, bits))
    for _ in range(rounds):
        a0, a1, index, _ = best
        weight = bc6h._secant_weights(a0, a1, index, target, interp, tangent, signed, metric,
                                      bits)
        c0, c1 = bc6h._least_squares(interp, weight, _W4[index] / 64.0,
                                     bc6h._unquantize(a0, signed, bits).astype(jnp.float32),
                                     bc6h._unquantize(a1, signed, bits).astype(jnp.float32))
        best = bc6h._keep_better(best, scored(bc6h._quantize(c0, signed, bits),
                                              bc6h._quantize(c1, signed, bits)))
        p0, p1 = bc6h._polish(*best[:3], target, signed, metric, bits, limit=limit)
        best = bc6h._keep_better(best, scored(p0, p1))
    a0, a1, index, err = best
    flip = index[0] >= 8
    zeros = jnp.zeros_like(a0)
    ends = jnp.stack([jnp.where(flip, a1, a0), jnp.where(flip, a0, a1), zeros, zeros])
    return (err, jnp.full(err.shape, table["number"], jnp.int32), ends,
            jnp.zeros(err.shape, jnp.int32), jnp.where(flip, 15 - index, index))


def single_region(best, table, e0, e1, target, interp, tangent, signed, metric, rounds):
    """`best` (candidate tuple) improved by the modes of `table` (mode_table of modes from
    12-14), a lax.scan over them."""
    def body(carry, table):
        return keep_better(carry, _single_region_mode(table, e0, e1, target, interp, tangent,
                                                      signed, metric, rounds)), None

    return jax.lax.scan(body, best, table)[0]


# ---------------------------------------------------------------- modes 1-10

def _masked_axis(interp, member):
    """Subset endpoints along its principal axis: interp (3,16,B), member float (16,B) 0/1.

    Returns e0, e1 (3,B) at the members' extreme projections (the subset's mean when empty)."""
    count = jnp.maximum(member.sum(0), 1.0)
    mean = (interp * member).sum(1) / count
    dev = (interp - mean[:, None]) * member
    cov = {(a, b): jnp.sum(dev[a] * dev[b], axis=0) for a in range(3) for b in range(a, 3)}
    axis = [jnp.max(jnp.where(member > 0, interp[c], -jnp.inf), 0)
            - jnp.min(jnp.where(member > 0, interp[c], jnp.inf), 0) + 1e-3 for c in range(3)]
    axis = [jnp.where(jnp.isfinite(v), v, 1.0) for v in axis]
    for _ in range(4):   # power iteration from the bounding-box diagonal
        axis = [sum(cov[min(a, b), max(a, b)] * axis[b] for b in range(3)) + 1e-6 * axis[a]
                for a in range(3)]
        norm = jnp.sqrt(sum(v * v for v in axis))
        axis = [v / norm for v in axis]
    axis = jnp.stack(axis)
    proj = jnp.sum((interp - mean[:, None]) * axis[:, None], axis=0)
    lo = jnp.min(jnp.where(member > 0, proj, jnp.inf), 0)
    hi = jnp.max(jnp.where(member > 0, proj, -jnp.inf), 0)
    lo, hi = jnp.where(jnp.isfinite(lo), lo, 0.0), jnp.where(jnp.isfinite(hi), hi, 0.0)
    return mean + lo * axis, mean + hi * axis


def partition_estimates(interp):
    """Estimated two-region error of each of the 32 partitions, float32 (32,B): per subset,
    the spread off its principal axis (trace − largest eigenvalue of its scatter matrix)
    plus the 8-level quantization along the axis (≈ 1/49 of the spread along it).

    The subsets' moments are (32,16)×(16,B) matrix products of the texels' deviations from
    the block mean (centred: float32 scatter sums of raw values would cancel).
    """
    dev = interp - interp.mean(axis=1, keepdims=True)                   # (3,16,B)
    cost = 0.0
    for member in (_PARTITIONS == 0, _PARTITIONS == 1):
        member = member.astype(jnp.float32)                             # (32,16)
        count = jnp.maximum(member.sum(1), 1.0)[:, None]
        first = [member @ dev[c] for c in range(3)]                     # (32,B) each
        scatter = {(a, b): member @ (dev[a] * dev[b]) - first[a] * first[b] / count
                   for a in range(3) for b in range(a, 3)}
        axis = [jnp.ones_like(first[0]) for _ in range(3)]
        for _ in range(3):   # power iteration for the largest eigenvalue
            axis = [sum(scatter[min(a, b), max(a, b)] * axis[b] for b in range(3))
                    for a in range(3)]
            norm = jnp.sqrt(sum(v * v for v in axis)) + 1e-20
            axis = [v / norm for v in axis]
        along = sum(scatter[min(a, b), max(a, b)] * axis[a] * axis[b]
                    for a in range(3) for b in range(3))
        trace = scatter[0, 0] + scatter[1, 1] + scatter[2, 2]
        cost = cost + jnp.maximum(trace - along, 0.0) + along / 49.0
    return cost


def _pick_anchored(palette, target, anchor):
    """`bc6h._pick_texels` over 8 entries with the anchor texels (bool (16,B)) limited to
    entries 0-3 (their index's top bit is implicit)."""
    best = jnp.full(target.shape[1:], jnp.inf, jnp.float32)
    index = jnp.zeros(target.shape[1:], jnp.int32)
    for k in range(palette.shape[1]):
        err = sum((target[c] - palette[c, k]) ** 2 for c in range(3))
        if k >= palette.shape[1] // 2:
            err = jnp.where(anchor, jnp.inf, err)
        better = err < best
        best = jnp.where(better, err, best)
        index = jnp.where(better, k, index)
    return index, best


def _two_region_score(ends, bits, member1, anchor, target, signed, metric):
    """Exact error of endpoints int32 (4,3,B) (w, x: subset 0; y, z: subset 1) of `bits`
    bits: index (16,B), err (B,)."""
    i0, err0 = _pick_anchored(bc6h._palette_metric(ends[0], ends[1], signed, metric, bits, _W3),
                              target, anchor)
    i1, err1 = _pick_anchored(bc6h._palette_metric(ends[2], ends[3], signed, metric, bits, _W3),
                              target, anchor)
    return jnp.where(member1, i1, i0), jnp.where(member1, err1, err0).sum(0)


def _fit_partition(partition, target, interp, tangent, signed, metric, iterations):
    """Continuous endpoints (4,3,B) of each block's `partition` (B,): per subset the masked
    principal axis, then weighted LS refits at 16-bit precision; each subset oriented so that
    its anchor texel sits in the first half of the palette. Also member1, anchor (16,B)."""
    subset = _PARTITIONS[partition].T                                     # (16,B)
    member1 = subset == 1
    texel = jnp.arange(16)[:, None]
    anchor = (texel == 0) | (texel == _ANCHOR2[partition][None])
    ends = []
    for s in (0, 1):
        member = (subset == s).astype(jnp.float32)
        e0, e1 = _masked_axis(interp, member)
        for _ in range(iterations):
            q0, q1 = bc6h._quantize(e0, signed, FULL_BITS), bc6h._quantize(e1, signed, FULL_BITS)
            index, _ = bc6h._pick_texels(bc6h._palette_metric(q0, q1, signed, metric, FULL_BITS,
                                                              _W3), target)
            weight = bc6h._secant_weights(q0, q1, index, target, interp, tangent, signed,
                                          metric, FULL_BITS, _W3) * member
            e0, e1 = bc6h._least_squares(interp, weight, _W3[index] / 64.0, e0, e1)
        # Orientation: the anchor (texel 0 or the subset-1 anchor) nearer e0.
        a = jnp.where(member1 if s else texel == 0, anchor, False)
        at = jnp.sum(jnp.where(a[None], interp, 0.0), axis=1)                # (3,B)
        flip = jnp.sum((at - e0) ** 2, 0) > jnp.sum((at - e1) ** 2, 0)
        ends += [jnp.where(flip, e1, e0), jnp.where(flip, e0, e1)]
    return jnp.stack(ends), member1, anchor


def _quantize_two_region(table, ends, signed):
    """Continuous (4,3,B) → the endpoints int32 (4,3,B) of the mode in `table` (a traced row
    of mode_table): w quantized, the others clamped into w ± the mode's delta range (and
    the endpoint range) when delta-coded."""
    bits = table["bits"]
    q = bc6h._quantize(ends, signed, bits)
    top = bc6h._qmax(signed, bits)
    rest = jnp.clip(q[0] + jnp.clip(q[1:] - q[0], table["lo"], table["hi"]),
                    -top if signed else 0, top)
    return jnp.concatenate([q[:1], jnp.where(table["transformed"], rest, q[1:])])


def _refit_two_region(q, index, bits, member1, target, interp, tangent, signed, metric):
    """Continuous endpoints (4,3,B) refitted by weighted LS to the indices (16,B) chosen for
    quantized endpoints q (4,3,B) of `bits` bits, per subset."""
    ends = []
    for s in (0, 1):
        member = (member1 if s else ~member1).astype(jnp.float32)
        weight = bc6h._secant_weights(q[2 * s], q[2 * s + 1], index, target, interp, tangent,
                                      signed, metric, bits, _W3) * member
        e0 = bc6h._unquantize(q[2 * s], signed, bits).astype(jnp.float32)
        e1 = bc6h._unquantize(q[2 * s + 1], signed, bits).astype(jnp.float32)
        ends += list(bc6h._least_squares(interp, weight, _W3[index] / 64.0, e0, e1))
    return jnp.stack(ends)


def two_region(best, partitions, table, target, interp, tangent, signed, metric, iterations,
               refits):
    """`best` (candidate tuple) improved by the modes of `table` (mode_table of modes from
    1-10) in each block's partitions int32 (K,B): lax.scans over the partitions and modes.
    Each partition's fit takes `iterations` LS rounds at full precision; each mode's
    quantized endpoints then take `refits` rounds of LS refit to their indices."""

    def per_partition(carry, partition):
        cont, member1, anchor = _fit_partition(partition, target, interp, tangent, signed,
                                               metric, iterations)

        def per_mode(inner, row):
            def scored(ends):
                q = _quantize_two_region(row, ends, signed)
                index, err = _two_region_score(q, row["bits"], member1, anchor, target,
                                               signed, metric)
                return err, jnp.full(err.shape, row["number"], jnp.int32), q, partition, index

            cand = scored(cont)
            for _ in range(refits):
                cand = keep_better(cand, scored(_refit_two_region(
                    cand[2], cand[4], row["bits"], member1, target, interp, tangent, signed,
                    metric)))
            return keep_better(inner, cand), None

        return jax.lax.scan(per_mode, carry, table)[0], None

    return jax.lax.scan(per_partition, best, partitions)[0]


def keep_better(best, cand):
    """Per block, the candidate tuple (err first, B last) with the lower error."""
    better = cand[0] < best[0]
    return tuple(jnp.where(better, c, b) for b, c in zip(best, cand))


def best_partitions(interp, count):
    """int32 (count,B): each block's `count` partitions of lowest estimate."""
    return jax.lax.top_k(-partition_estimates(interp).T, count)[1].T.astype(jnp.int32)


# ---------------------------------------------------------------- packing

def pack(mode_of_block: np.ndarray, ends: np.ndarray, partition: np.ndarray,
         index: np.ndarray) -> np.ndarray:
    """Blocks of any modes from the encoder's candidates: mode int (B,), endpoints int
    (B,4,3) absolute in each mode's units, partition int (B,), index int (B,16). uint8 (B,16)."""
    out = np.empty((len(mode_of_block), 16), np.uint8)
    for number in np.unique(mode_of_block):
        mode = layout.MODES[int(number)]
        sel = np.flatnonzero(mode_of_block == number)
        e = np.asarray(ends[sel], np.int64)
        n_end = 2 * mode.regions
        fields = np.zeros((len(sel), 13), np.int64)
        stored = e[:, :n_end].copy()
        if mode.transformed:
            stored[:, 1:] -= stored[:, :1]
        fields[:, :3 * n_end] = stored.reshape(len(sel), -1)
        fields[:, 12] = partition[sel]
        out[sel] = layout.pack(mode, fields, index[sel])
    return out


# ---------------------------------------------------------------- the encoder

@partial(jax.jit, static_argnames=("signed", "metric", "modes", "partitions", "rounds",
                                   "refits", "iterations", "polish_rounds", "refine_steps",
                                   "learning_rate"))
def _encode_chunk(x, *, signed, metric, modes, partitions, rounds, refits, **mode11):
    """Sanitized blocks float32 (3,16,B) → the best candidate of `modes` per block: err (B,),
    mode (B,), endpoints (4,3,B), partition (B,), index (16,B)."""
    (target, interp, tangent), (q0, q1, index, err) = bc6h.mode11_fit(
        x, signed=signed, metric=metric, **mode11)
    flip = index[0] >= 8
    zeros = jnp.zeros_like(q0)
    best = (jnp.where(11 in modes, err, jnp.inf), jnp.full(err.shape, 11, jnp.int32),
            jnp.stack([jnp.where(flip, q1, q0), jnp.where(flip, q0, q1), zeros, zeros]),
            jnp.zeros(err.shape, jnp.int32), jnp.where(flip, 15 - index, index))
    e0 = bc6h._unquantize(q0, signed).astype(jnp.float32)
    e1 = bc6h._unquantize(q1, signed).astype(jnp.float32)
    single = tuple(n for n in modes if n in SINGLE_DELTA_MODES)
    if single:
        best = single_region(best, mode_table(single), e0, e1, target, interp, tangent, signed, metric,
                             rounds)
    two = tuple(n for n in modes if n in TWO_REGION_MODES)
    if two and partitions:
        best = two_region(best, best_partitions(interp, partitions), mode_table(two), target, interp,
                          tangent, signed, metric, rounds + 1, refits)
    return best


def _pack_chunk(err, mode_of_block, ends, partition, index) -> np.ndarray:
    """`_encode_chunk`'s block-last candidate → uint8 (B,16) blocks (pack)."""
    return pack(np.asarray(mode_of_block), np.asarray(ends).transpose(2, 0, 1),
                np.asarray(partition), np.asarray(index).T)


def encode(blocks, *, modes=(11,), partitions: int = 4, rounds: int = 1, refits: int = 0,
           signed: bool = False, metric: str = "log", iterations: int = 2,
           polish_rounds: int = 2, refine_steps: int = 4, learning_rate: float = 256.0,
           chunk: int = 16384, progress: bool = False) -> np.ndarray:
    """Encode 4×4 blocks float (B,16,3) as BC6H, each block in the best of `modes` (1-14).

    Mode 11 is always fitted first (bc6h.encode's options: iterations ... learning_rate);
    modes 12-14 start from its endpoints and take `rounds` of LS refit and polish; modes
    1-10 try each block's `partitions` best-estimated partitions (rounds + 1 LS rounds each
    at full precision, then `refits` LS refits of each mode's quantized endpoints to their
    indices: about 2.5x the two-region time for 0.5% lower RMSLE). The mode-11 result counts
    only if 11 is in `modes`. Returns uint8 (B,16); the same input and options give the same
    bytes.
    """
    modes = tuple(sorted(set(modes)))
    if not modes or not set(modes) <= set(layout.MODES):
        raise JaxlmError(f"BC6H encode: modes must be a non-empty subset of 1..14, got {modes}")
    if modes == (11,):
        return bc6h.encode(blocks, signed=signed, metric=metric, iterations=iterations,
                           polish_rounds=polish_rounds, refine_steps=refine_steps,
                           learning_rate=learning_rate, chunk=chunk, progress=progress)
    if not 1 <= partitions <= 32 and set(modes) & set(TWO_REGION_MODES):
        raise JaxlmError(f"BC6H encode: partitions must be 1..32, got {partitions}")
    if metric not in bc6h.METRICS:
        raise JaxlmError(f"BC6H encode: metric must be one of {bc6h.METRICS}, got {metric!r}")
    options = dict(signed=signed, metric=metric, modes=modes, partitions=partitions,
                   rounds=rounds, refits=refits, iterations=iterations, polish_rounds=polish_rounds,
                   refine_steps=refine_steps, learning_rate=learning_rate)
    return bc6h.encode_chunks(blocks, signed, lambda part: _encode_chunk(part, **options),
                              _pack_chunk, chunk, progress)
