"""Compiled (numba) BC6H encoder for every mode: the `fast` and `default` presets of
`jaxlm encode`.

The same search as the JAX encoder (bc6h.py, bc6h_modes.py), written per block and run in
parallel over blocks, because XLA's CPU code for it is memory-bound (it materializes every
candidate's (3,16,B) arrays): mode 11 from endpoints along the principal axis, weighted LS
refits (secant weights) and an exact ±1 polish; modes 12-14 from its endpoints, shrunk into
their delta range; modes 1-10 in each block's best-estimated partitions (the closed-form
estimate of bc6h_modes.partition_estimates: per subset the spread off its principal axis
plus the 8-level quantization along it), each subset fitted at full precision, then
quantized in every mode with the deltas clamped.

Every candidate is scored on the decoder's exact integer arithmetic; the metric of a decoded
value is looked up in a table over all 31744 non-negative half bit patterns (the decoder's
output is one of them), so scoring costs no log2. Errors are summed in float64.
"""

from __future__ import annotations

from collections import namedtuple

import numba
import numpy as np
from tqdm import tqdm

from jaxlm.bc import bc6h, layout
from jaxlm.contracts.errors import JaxlmError

_W3 = layout.WEIGHTS3.astype(np.int64)
_W4 = layout.WEIGHTS4.astype(np.int64)
_PARTITIONS = layout.PARTITIONS.astype(np.int64)
_ANCHOR2 = layout.ANCHOR2.astype(np.int64)
_SUBSET1_COUNT = layout.PARTITIONS.sum(1).astype(np.int64)
_SUBSET1 = np.array([np.flatnonzero(row).tolist() + [0] * (16 - row.sum())
                     for row in layout.PARTITIONS], np.int64)   # (32,16): subset-1 texels first
_BITS = np.array([0] + [layout.MODES[n].endpoint_bits for n in range(1, 15)], np.int64)
_DELTA_HI = np.array([[0, 0, 0]] + [[(1 << (d - 1)) - 1 for d in layout.MODES[n].delta_bits]
                                     for n in range(1, 15)], np.int64)
_TRANSFORMED = np.array([False] + [layout.MODES[n].transformed for n in range(1, 15)])
FULL_BITS = 16
# Packing tables per mode (row 0 unused): mode field, its width, and the header's (field,
# bit) pairs in stream order (layout.Mode), padded to 82.
_MODE_VALUE = np.array([0] + [layout.MODES[n].mode_value for n in range(1, 15)], np.int64)
_MODE_WIDTH = np.array([0] + [layout.MODES[n].mode_bits for n in range(1, 15)], np.int64)
_HEADER_LEN = np.array([0] + [len(layout.MODES[n].header_fields) for n in range(1, 15)], np.int64)
_HEADER_FIELD = np.zeros((15, 82), np.int64)
_HEADER_BIT = np.zeros((15, 82), np.int64)
for _n in range(1, 15):
    _HEADER_FIELD[_n, :_HEADER_LEN[_n]] = layout.MODES[_n].header_fields
    _HEADER_BIT[_n, :_HEADER_LEN[_n]] = layout.MODES[_n].header_bits
# Read-only constants of the searches: texels all in subset 0; palette sizes per texel (one
# region; two regions, the anchors limited to the first half, per partition); no delta limit.
_ONE_SUBSET = np.zeros(16, np.int64)
_ALL16 = np.full(16, 16, np.int64)
_ANCHOR_LIMIT = np.full((32, 16), 8, np.int64)
_ANCHOR_LIMIT[:, 0] = 4
_ANCHOR_LIMIT[np.arange(32), layout.ANCHOR2] = 4
_SUBSET_LIMIT = np.stack([8 * (layout.PARTITIONS == s) for s in (0, 1)], 1).astype(np.int64)
_NO_LIMIT = np.full(3, -1, np.int64)
# The spacing of half values of each exponent field (2^(e-25), subnormals as e = 1), and ln 2.
_HALF_STEP = np.exp2(np.maximum(np.arange(32), 1) - 25.0)
_LN2 = float(np.log(2.0))
# The quantization step of each endpoint precision on the 16-bit interpolation scale.
_STEP = 2.0 ** (16 - np.arange(17))
# The search options of one call (encode_scored builds it with fixed types; see `encode`).
Search = namedtuple("Search", "fractions iterations polish keep11 delta_modes delta_rounds "
                    "delta_slack delta_budget partitions two_modes mode_budget "
                    "two_region_slack skip_below fit_iterations")
# Per-thread work arrays of the block search (see _scratch), so that no block allocates.
Scratch = namedtuple("Scratch", "pal cont trial trial_index polish_u polish_err polish_used "
                     "polish_count polish_mean axis "
                     "q11 e11 qd index2 estimates order moments sums ends2 q2 words "
                     "targets ends index")


def metric_table(metric: str) -> np.ndarray:
    """float64 (31744,): the metric (log2(1+x) or x) of each non-negative half bit pattern
    0..0x7BFF, the values BC6H's finish-unquantize can produce."""
    value = np.arange(0x7C00, dtype=np.uint16).view(np.float16).astype(np.float64)
    return np.log2(1.0 + value) if metric == "log" else value


@numba.njit(cache=True)
def _block_targets(x, half, signed, log, target, interp, tangent):
    """Per-texel targets of one sanitized block x float32 (16,3) with its half bit patterns
    half uint16 (16,3), as bc6h._targets, into float64 (16,3) arrays: the metric value, the
    interpolation-scale value and the metric's squared slope along that scale (≥ 1e-16)."""
    scale = 32.0 if signed else 64.0
    for t in range(16):
        for c in range(3):
            v = np.float64(x[t, c])
            bits = np.int64(half[t, c]) & 0x7FFF
            sign = -1.0 if v < 0 else (1.0 if v > 0 else 0.0)
            interp[t, c] = sign * bits * (scale / 31.0)
            dvalue = _HALF_STEP[bits >> 10] * (31.0 / scale)
            if log:
                magnitude = 1.0 + abs(v)
                target[t, c] = sign * np.log2(magnitude)
                dvalue /= magnitude * _LN2
            else:
                target[t, c] = v
            tangent[t, c] = dvalue * dvalue


# ---------------------------------------------------------------- decoder arithmetic

@numba.njit(cache=True)
def _qmax(signed, bits):
    return (1 << (bits - 1)) - 1 if signed else (1 << bits) - 1


@numba.njit(cache=True)
def _unquantize(q, signed, bits):
    """One `bits`-bit endpoint → the interpolation scale (layout.unquantize)."""
    if not signed:
        if bits >= 15 or q == 0:
            return q
        if q == (1 << bits) - 1:
            return 0xFFFF
        return ((q << 16) + 0x8000) >> bits
    if bits >= 16:
        return q
    mag = abs(q)
    if mag == 0:
        return 0
    u = 0x7FFF if mag >= (1 << (bits - 1)) - 1 else ((mag << 15) + 0x4000) >> (bits - 1)
    return -u if q < 0 else u


@numba.njit(cache=True)
def _decoded_metric(v, signed, table):
    """Metric of the decoded value of interpolated v (finish-unquantize, then `table`)."""
    mag = (abs(v) * 31) >> (5 if signed else 6)
    return -table[mag] if v < 0 else table[mag]


@numba.njit(cache=True)
def _quantize(e, signed, bits):
    """Continuous endpoint on the interpolation scale → nearest `bits`-bit endpoint."""
    step = _STEP[bits]
    offset = 0.0 if bits >= 16 else step / 2
    if not signed and e < 0:
        e = 0.0
    mag = min(max(np.floor((abs(e) - offset) / step + 0.5), 0.0), _qmax(signed, bits))
    mag = np.int64(mag)
    return -mag if e < 0 else mag


@numba.njit(cache=True)
def _palette(q0, q1, signed, bits, weights, table, out):
    """Metric of the decoded palette of endpoints int64 (3,) into out float64 (K,3)."""
    for c in range(3):
        u0 = _unquantize(q0[c], signed, bits)
        u1 = _unquantize(q1[c], signed, bits)
        for k in range(len(weights)):
            w = weights[k]
            out[k, c] = _decoded_metric((u0 * (64 - w) + u1 * w + 32) >> 6, signed, table)


@numba.njit(cache=True)
def _pick(pal0, pal1, subset, limit, target, weight, index):
    """Each texel's best entry of its subset's palette (pal0/pal1 float64 (K,3)), among the
    first limit[t] entries: writes index int64 (16,), returns the block's squared error,
    each texel's weighted by weight float64 (16,) (a texel with limit 0 is skipped: index 0,
    error inf)."""
    total = 0.0
    for t in range(16):
        pal = pal1 if subset[t] else pal0
        t0, t1, t2 = target[t, 0], target[t, 1], target[t, 2]
        best, chosen = np.inf, 0
        for k in range(limit[t]):
            d0, d1, d2 = t0 - pal[k, 0], t1 - pal[k, 1], t2 - pal[k, 2]
            err = d0 * d0 + d1 * d1 + d2 * d2
            if err < best:
                best, chosen = err, k
        index[t] = chosen
        total += weight[t] * best if limit[t] else np.inf
    return total


@numba.njit(cache=True)
def _refit(q0, q1, bits, weights, index, subset, s, target, interp, tangent, texel_weight,
           signed, table, e0, e1):
    """Weighted LS endpoints (into e0, e1 float64 (3,)) of subset s's texels for the
    fractions of their indices, weights = the texel's weight (16,) x the metric's squared
    secant slope between target and current decoded value (tangent when closer than a
    10-bit step), as bc6h._secant_weights; e0, e1 are kept where the system is singular."""
    for c in range(3):
        u0 = _unquantize(q0[c], signed, bits)
        u1 = _unquantize(q1[c], signed, bits)
        a11 = a12 = a22 = r1 = r2 = 0.0
        for t in range(16):
            if subset[t] != s:
                continue
            w = weights[index[t]]
            v = (u0 * (64 - w) + u1 * w + 32) >> 6
            du = v - interp[t, c]
            weight = tangent[t, c]
            if abs(du) > 64.0:
                secant = (_decoded_metric(v, signed, table) - target[t, c]) / du
                weight = max(weight, secant * secant)
            weight *= texel_weight[t]
            f = w / 64.0
            g = 1.0 - f
            a11 += weight * g * g
            a12 += weight * g * f
            a22 += weight * f * f
            r1 += weight * g * interp[t, c]
            r2 += weight * f * interp[t, c]
        det = a11 * a22 - a12 * a12
        if det > 1e-4 * a11 * a22 and det > 0:
            e0[c] = (a22 * r1 - a12 * r2) / det
            e1[c] = (a11 * r2 - a12 * r1) / det


@numba.njit(cache=True)
def _principal_extremes(interp, subset, s, iterations, e0, e1):
    """Endpoints (into e0, e1 float64 (3,)) at subset s's extreme projections on its
    principal axis (power iteration from the bounding-box diagonal); the mean if empty."""
    n, m0, m1, m2 = 0, 0.0, 0.0, 0.0
    lo0 = lo1 = lo2 = np.inf
    hi0 = hi1 = hi2 = -np.inf
    for t in range(16):
        if subset[t] == s:
            n += 1
            x, y, z = interp[t, 0], interp[t, 1], interp[t, 2]
            m0, m1, m2 = m0 + x, m1 + y, m2 + z
            lo0, lo1, lo2 = min(lo0, x), min(lo1, y), min(lo2, z)
            hi0, hi1, hi2 = max(hi0, x), max(hi1, y), max(hi2, z)
    if n == 0:
        e0[:] = 0.0
        e1[:] = 0.0
        return
    m0, m1, m2 = m0 / n, m1 / n, m2 / n
    sxx = sxy = sxz = syy = syz = szz = 0.0
    for t in range(16):
        if subset[t] == s:
            x, y, z = interp[t, 0] - m0, interp[t, 1] - m1, interp[t, 2] - m2
            sxx, sxy, sxz = sxx + x * x, sxy + x * y, sxz + x * z
            syy, syz, szz = syy + y * y, syz + y * z, szz + z * z
    a0, a1, a2 = hi0 - lo0 + 1e-3, hi1 - lo1 + 1e-3, hi2 - lo2 + 1e-3
    for _ in range(iterations):
        x = sxx * a0 + sxy * a1 + sxz * a2 + 1e-6 * a0
        y = sxy * a0 + syy * a1 + syz * a2 + 1e-6 * a1
        z = sxz * a0 + syz * a1 + szz * a2 + 1e-6 * a2
        norm = np.sqrt(x * x + y * y + z * z)
        a0, a1, a2 = x / norm, y / norm, z / norm
    pmin, pmax = np.inf, -np.inf
    for t in range(16):
        if subset[t] == s:
            p = (interp[t, 0] - m0) * a0 + (interp[t, 1] - m1) * a1 + (interp[t, 2] - m2) * a2
            pmin, pmax = min(pmin, p), max(pmax, p)
    e0[0], e0[1], e0[2] = m0 + pmin * a0, m1 + pmin * a1, m2 + pmin * a2
    e1[0], e1[1], e1[2] = m0 + pmax * a0, m1 + pmax * a1, m2 + pmax * a2


# ---------------------------------------------------------------- one region (modes 11-14)

@numba.njit(cache=True)
def _quantize_pair(e0, e1, signed, bits, limit, q0, q1):
    """Continuous endpoints (3,) → `bits`-bit q0, q1 int64 (3,), moved toward each other
    until |q1 − q0| ≤ limit (3,) per channel (keeping the pair's middle); no limit when
    limit[0] < 0."""
    for c in range(3):
        a, b = _quantize(e0[c], signed, bits), _quantize(e1[c], signed, bits)
        if limit[0] >= 0:
            d = b - a
            over = max(abs(d) - limit[c], 0)
            sign = 1 if d > 0 else (-1 if d < 0 else 0)
            a, b = a + sign * ((over + 1) // 2), b - sign * (over // 2)
        q0[c], q1[c] = a, b


@numba.njit(cache=True)
def _polish(q0, q1, bits, index, limit, target, texel_weight, signed, table, s):
    """Exact search over each channel's endpoint pairs within ±1, indices fixed (the error
    separates per channel); q0, q1 int64 (3,) updated in place. limit as _quantize_pair.

    The texels that share an index share its decoded value p, so a candidate's error is
    Σ_k n_k (p_k − mean_k)² (n_k their summed texel_weight (16,), mean_k their weighted
    mean) plus the texels' spread about their index's mean, the same for
    every candidate: each candidate costs one decode per index in use, not per texel.
    s: Scratch (polish_u, polish_err, polish_used, polish_count, polish_mean)."""
    top = _qmax(signed, bits)
    bottom = -top if signed else 0
    u, err, used, count, mean = (s.polish_u, s.polish_err, s.polish_used, s.polish_count,
                                 s.polish_mean)
    count[:] = 0.0
    mean[:] = 0.0
    for t in range(16):
        count[index[t]] += texel_weight[t]
        for c in range(3):
            mean[index[t], c] += texel_weight[t] * target[t, c]
    n_used = 0
    for k in range(16):
        if count[k] > 0:
            used[n_used] = k
            n_used += 1
            for c in range(3):
                mean[k, c] /= count[k]
    for c in range(3):
        for i in range(3):
            u[0, i] = _unquantize(min(max(q0[c] + i - 1, bottom), top), signed, bits)
            u[1, i] = _unquantize(min(max(q1[c] + i - 1, bottom), top), signed, bits)
        err[:] = 0.0
        for g in range(n_used):
            k = used[g]
            w = _W4[k]
            n, mu = count[k], mean[k, c]
            for i in range(3):
                a = u[0, i] * (64 - w) + 32
                for j in range(3):
                    d = _decoded_metric((a + u[1, j] * w) >> 6, signed, table) - mu
                    err[3 * i + j] += n * d * d
        best, b0, b1 = np.inf, q0[c], q1[c]
        for n in range(9):
            c0 = min(max(q0[c] + n // 3 - 1, bottom), top)
            c1 = min(max(q1[c] + n % 3 - 1, bottom), top)
            if limit[0] >= 0 and abs(c1 - c0) > limit[c]:
                continue
            if err[n] < best:
                best, b0, b1 = err[n], c0, c1
        q0[c], q1[c] = b0, b1


@numba.njit(cache=True)
def _same_pair(a0, a1, b0, b1):
    """Whether endpoint pairs a0, a1 and b0, b1 int64 (3,) are equal."""
    for c in range(3):
        if a0[c] != b0[c] or a1[c] != b1[c]:
            return False
    return True


@numba.njit(cache=True)
def _fit_one_region(mode, e0, e1, start, rounds, polish, target, interp, tangent,
                    texel_weight, signed, table, q0, q1, index, s):
    """Mode `mode` (11-14) from continuous endpoints e0, e1 (3,): quantize (into the delta
    range), then `rounds` of LS refit and, if `polish`, a ±1 polish, keeping the best.
    A finite `start` is the error of the quantized q0, q1, index passed in (not scored
    again). Writes q0, q1 int64 (3,) and index int64 (16,); returns the best's error.
    s: Scratch (pal[0], cont rows 0-3, trial, trial_index, polish_*)."""
    bits = _BITS[mode]
    limit = _DELTA_HI[mode] if _TRANSFORMED[mode] else _NO_LIMIT
    zeros, full = _ONE_SUBSET, _ALL16
    pal = s.pal[0]
    c0, c1, n0, n1 = s.cont[0], s.cont[1], s.cont[2], s.cont[3]
    t0, t1, ti = s.trial[0], s.trial[1], s.trial_index
    c0[:], c1[:] = e0, e1
    best = start
    if not np.isfinite(start):
        _quantize_pair(c0, c1, signed, bits, limit, q0, q1)
        _palette(q0, q1, signed, bits, _W4, table, pal)
        best = _pick(pal, pal, zeros, full, target, texel_weight, index)
    for _ in range(rounds):
        n0[:], n1[:] = c0, c1
        _refit(q0, q1, bits, _W4, index, zeros, 0, target, interp, tangent, texel_weight,
               signed, table, n0, n1)
        _quantize_pair(n0, n1, signed, bits, limit, t0, t1)
        if not _same_pair(t0, t1, q0, q1):    # (the same pair would score the same)
            _palette(t0, t1, signed, bits, _W4, table, pal)
            err = _pick(pal, pal, zeros, full, target, texel_weight, ti)
            if err < best:
                best = err
                c0[:], c1[:] = n0, n1
                q0[:], q1[:], index[:] = t0, t1, ti
        if polish:
            t0[:], t1[:] = q0, q1
            _polish(t0, t1, bits, index, limit, target, texel_weight, signed, table, s)
            if not _same_pair(t0, t1, q0, q1):
                _palette(t0, t1, signed, bits, _W4, table, pal)
                err = _pick(pal, pal, zeros, full, target, texel_weight, ti)
                if err < best:
                    best = err
                    q0[:], q1[:], index[:] = t0, t1, ti
    return best


@numba.njit(cache=True)
def _axis_start(target, interp, tangent, texel_weight, signed, table, fractions, q0, q1, index,
                e0, e1, s):
    """Mode-11 endpoints at `fractions` (F,2) of the block's extent along its principal axis,
    the best scored: writes q0, q1, index and its continuous e0, e1; returns its error.
    s: Scratch (pal[0], axis, trial, trial_index)."""
    everyone, full = _ONE_SUBSET, _ALL16
    lo, hi, c0, c1 = s.axis[0], s.axis[1], s.axis[2], s.axis[3]
    _principal_extremes(interp, everyone, 0, 6, lo, hi)
    pal = s.pal[0]
    t0, t1, ti = s.trial[0], s.trial[1], s.trial_index
    best = np.inf
    for f in range(len(fractions)):
        for c in range(3):
            c0[c] = lo[c] + fractions[f, 0] * (hi[c] - lo[c])
            c1[c] = lo[c] + fractions[f, 1] * (hi[c] - lo[c])
        _quantize_pair(c0, c1, signed, 10, _NO_LIMIT, t0, t1)
        _palette(t0, t1, signed, 10, _W4, table, pal)
        err = _pick(pal, pal, everyone, full, target, texel_weight, ti)
        if err < best:
            best = err
            q0[:], q1[:], index[:], e0[:], e1[:] = t0, t1, ti, c0, c1
    return best


@numba.njit(cache=True)
def _delta_excess(mode, e0, e1, signed):
    """How far the continuous pair e0, e1 (3,) overflows delta mode `mode`'s range: the
    largest per-channel |q1 − q0| / delta limit at its precision (≤ 1: stored unclamped)."""
    bits = _BITS[mode]
    excess = 0.0
    for c in range(3):
        span = abs(_quantize(e1[c], signed, bits) - _quantize(e0[c], signed, bits))
        excess = max(excess, span / _DELTA_HI[mode, c])
    return excess


# ---------------------------------------------------------------- two regions (modes 1-10)

@numba.njit(cache=True)
def _scatter_cost(m, n):
    """A subset's estimated error from its moments m float64 (9,) (sums of x, y, z, xx, xy,
    xz, yy, yz, zz of the deviations) over n texels: trace − largest eigenvalue of its
    scatter matrix plus 1/49 of that eigenvalue (power iteration, 3 steps from (1,1,1))."""
    inv = 1.0 / max(n, 1.0)
    sxx = m[3] - m[0] * m[0] * inv
    sxy = m[4] - m[0] * m[1] * inv
    sxz = m[5] - m[0] * m[2] * inv
    syy = m[6] - m[1] * m[1] * inv
    syz = m[7] - m[1] * m[2] * inv
    szz = m[8] - m[2] * m[2] * inv
    x = y = z = 1.0
    for _ in range(3):   # unnormalized (float64 has the range): one division at the end
        x, y, z = sxx * x + sxy * y + sxz * z, sxy * x + syy * y + syz * z, sxz * x + syz * y + szz * z
    norm = x * x + y * y + z * z
    along = (x * (sxx * x + sxy * y + sxz * z) + y * (sxy * x + syy * y + syz * z)
             + z * (sxz * x + syz * y + szz * z)) / norm if norm > 0 else 0.0
    return max(sxx + syy + szz - along, 0.0) + along / 49.0


@numba.njit(cache=True)
def _partition_estimates(interp, moments, sums, out):
    """Estimated two-region error of each of the 32 partitions into out float64 (32,), as
    bc6h_modes.partition_estimates (per subset `_scatter_cost`), from the block's texels'
    moments about its mean; moments (16,9) and sums (3,9) float64 are scratch."""
    mean0 = mean1 = mean2 = 0.0
    for t in range(16):
        mean0 += interp[t, 0]
        mean1 += interp[t, 1]
        mean2 += interp[t, 2]
    mean0, mean1, mean2 = mean0 / 16.0, mean1 / 16.0, mean2 / 16.0
    for t in range(16):
        x, y, z = interp[t, 0] - mean0, interp[t, 1] - mean1, interp[t, 2] - mean2
        moments[t, 0], moments[t, 1], moments[t, 2] = x, y, z
        moments[t, 3], moments[t, 4], moments[t, 5] = x * x, x * y, x * z
        moments[t, 6], moments[t, 7], moments[t, 8] = y * y, y * z, z * z
    total = sums[0]
    total[:] = 0.0
    for t in range(16):
        for k in range(9):
            total[k] += moments[t, k]
    part, rest = sums[1], sums[2]
    for p in range(32):
        part[:] = 0.0
        n1 = _SUBSET1_COUNT[p]
        for j in range(n1):
            t = _SUBSET1[p, j]
            for k in range(9):
                part[k] += moments[t, k]
        for k in range(9):
            rest[k] = total[k] - part[k]
        out[p] = _scatter_cost(rest, 16.0 - n1) + _scatter_cost(part, n1)


@numba.njit(cache=True)
def _fit_partition(p, iterations, target, interp, tangent, texel_weight, signed, table, ends, s):
    """Continuous endpoints of partition p into ends float64 (4,3) (w, x: subset 0; y, z:
    subset 1): masked principal axis, `iterations` weighted LS refits at full precision,
    each subset oriented so that its anchor texel is nearer its first endpoint.
    s: Scratch (pal[0], trial, trial_index)."""
    subset = _PARTITIONS[p]
    pal = s.pal[0, :8]
    q0, q1, index = s.trial[0], s.trial[1], s.trial_index
    for region in range(2):
        e0, e1 = ends[2 * region], ends[2 * region + 1]
        _principal_extremes(interp, subset, region, 4, e0, e1)
        for _ in range(iterations):
            _quantize_pair(e0, e1, signed, FULL_BITS, _NO_LIMIT, q0, q1)
            _palette(q0, q1, signed, FULL_BITS, _W3, table, pal)
            # indices of this region's texels only (the others' are not read)
            _pick(pal, pal, subset, _SUBSET_LIMIT[p, region], target, texel_weight, index)
            _refit(q0, q1, FULL_BITS, _W3, index, subset, region, target, interp, tangent,
                   texel_weight, signed, table, e0, e1)
        anchor = _ANCHOR2[p] if region else 0
        d0 = d1 = 0.0
        for c in range(3):
            d0 += (interp[anchor, c] - e0[c]) ** 2
            d1 += (interp[anchor, c] - e1[c]) ** 2
        if d0 > d1:
            for c in range(3):
                e0[c], e1[c] = e1[c], e0[c]


@numba.njit(cache=True)
def _quantize_two_region(mode, ends, signed, q):
    """Continuous ends (4,3) → mode's endpoints int64 (4,3): w quantized, the others clamped
    into w ± the delta range (and the endpoint range) when the mode is delta-coded.
    Returns how far the deltas overflowed that range: the largest |delta| / its limit
    (> 1: an endpoint was clamped; 0 for mode 10)."""
    bits = _BITS[mode]
    top = _qmax(signed, bits)
    excess = 0.0
    for c in range(3):
        w = _quantize(ends[0, c], signed, bits)
        q[0, c] = w
        for e in range(1, 4):
            v = _quantize(ends[e, c], signed, bits)
            if _TRANSFORMED[mode]:
                hi = _DELTA_HI[mode, c]
                excess = max(excess, (v - w) / hi if v > w else (w - v) / (hi + 1))
                v = min(max(w + min(max(v - w, -hi - 1), hi), -top if signed else 0), top)
            q[e, c] = v
    return excess


@numba.njit(cache=True)
def _score_two_region(mode, q, p, target, texel_weight, signed, table, index, pal):
    """Exact error of mode's endpoints q (4,3) in partition p, the anchors' indices < 4,
    weighted by texel_weight (16,); pal float64 (2,≥8,3) is scratch."""
    bits = _BITS[mode]
    pal0, pal1 = pal[0, :8], pal[1, :8]
    _palette(q[0], q[1], signed, bits, _W3, table, pal0)
    _palette(q[2], q[3], signed, bits, _W3, table, pal1)
    return _pick(pal0, pal1, _PARTITIONS[p], _ANCHOR_LIMIT[p], target, texel_weight, index)


# ---------------------------------------------------------------- packing

@numba.njit(cache=True)
def _put(words, position, value, width):
    """Write the low `width` (≤ 16) bits of value at bit `position` of the 128-bit block
    held as two uint64 words (little-endian); returns the next position."""
    bits = np.uint64(value & ((1 << width) - 1))
    word, shift = position >> 6, position & 63
    words[word] |= bits << np.uint64(shift)
    if shift + width > 64:
        words[word + 1] |= bits >> np.uint64(64 - shift)
    return position + width


@numba.njit(cache=True)
def _pack_block(mode, ends, partition, index, out, words):
    """One block in `mode` into out uint8 (16,): endpoints int64 (4,3) absolute in the mode's
    units (delta-coded here), partition, indices int64 (16,) (the anchors' fit their
    shortened width), as bc6h_modes.pack and layout.pack do; words uint64 (2,) is scratch."""
    words[:] = 0
    position = _put(words, 0, _MODE_VALUE[mode], _MODE_WIDTH[mode])
    for h in range(_HEADER_LEN[mode]):
        field = _HEADER_FIELD[mode, h]
        if field == 12:
            value = partition
        else:
            value = ends[field // 3, field % 3]
            if _TRANSFORMED[mode] and field >= 3:
                value -= ends[0, field % 3]
        position = _put(words, position, (value >> _HEADER_BIT[mode, h]) & 1, 1)
    width = 3 if mode <= 10 else 4
    anchor = _ANCHOR2[partition] if mode <= 10 else 0
    for t in range(16):
        position = _put(words, position, index[t], width - (t == 0 or t == anchor))
    for i in range(16):
        out[i] = (words[i >> 3] >> np.uint64(8 * (i & 7))) & np.uint64(0xFF)


# ---------------------------------------------------------------- one block, all blocks

@numba.njit(cache=True)
def _scratch():
    """A Scratch: the work arrays of one thread's blocks (each function names the fields
    it uses; callers and callees use disjoint ones)."""
    return Scratch(np.empty((2, 16, 3)), np.empty((4, 3)), np.empty((2, 3), np.int64),
                   np.empty(16, np.int64), np.empty((2, 3), np.int64), np.empty(9),
                   np.empty(16, np.int64), np.empty(16), np.empty((16, 3)), np.empty((4, 3)),
                   np.empty((2, 3), np.int64), np.empty((2, 3)),
                   np.empty((2, 3), np.int64), np.empty((2, 16), np.int64), np.empty(32),
                   np.empty(32, np.int64), np.empty((16, 9)), np.empty((3, 9)),
                   np.empty((4, 3)), np.empty((4, 3), np.int64), np.empty(2, np.uint64),
                   np.empty((3, 16, 3)), np.empty((4, 3), np.int64), np.empty(16, np.int64))


@numba.njit(cache=True)
def _smallest(values, k, order):
    """The indices of the k smallest values float64 (N,) into order int64 (≥k,), ascending,
    ties to the lower index (selection: k is small)."""
    n = len(values)
    for r in range(k):
        chosen = -1
        for i in range(n):
            taken = False
            for j in range(r):
                taken |= order[j] == i
            if not taken and (chosen < 0 or values[i] < values[chosen]):
                chosen = i
        order[r] = chosen


@numba.njit(cache=True)
def _encode_block(target, interp, tangent, texel_weight, signed, table, o, ends_out, index_out, s):
    """The best candidate of one block (target, interp, tangent float64 (16,3); each texel's
    error weighted by texel_weight float64 (16,)) under the Search options o: writes its
    endpoints int64 (4,3) and indices (16,); returns (error, mode, partition). s: Scratch (q11, e11, qd, index2, estimates, order, moments, sums,
    ends2, q2, and those of the functions it calls)."""
    q0, q1, index = s.q11[0], s.q11[1], s.index2[0]
    e0, e1 = s.e11[0], s.e11[1]
    best = _axis_start(target, interp, tangent, texel_weight, signed, table, o.fractions, q0, q1,
                       index, e0, e1, s)
    best = _fit_one_region(11, e0, e1, best, o.iterations, o.polish, target, interp, tangent,
                           texel_weight, signed, table, q0, q1, index, s)
    ends_out[:] = 0
    ends_out[0], ends_out[1], index_out[:] = q0, q1, index
    mode, partition = 11, 0
    if not o.keep11:      # the other modes' starting point only
        best = np.inf
    for c in range(3):
        e0[c] = _unquantize(q0[c], signed, 10)
        e1[c] = _unquantize(q1[c], signed, 10)
    d0, d1, di = s.qd[0], s.qd[1], s.index2[1]
    unclamped = 0
    for m in o.delta_modes:       # highest precision first
        if o.delta_budget and unclamped == o.delta_budget:
            break
        excess = _delta_excess(m, e0, e1, signed)
        if excess > 1.0 + o.delta_slack and np.isfinite(best):   # (a block gets a mode)
            continue
        err = _fit_one_region(m, e0, e1, np.inf, o.delta_rounds, o.polish, target, interp,
                              tangent, texel_weight, signed, table, d0, d1, di, s)
        if err < best:
            best, mode = err, m
            ends_out[0], ends_out[1], index_out[:] = d0, d1, di
        unclamped += excess <= 1.0
    if mode >= 11 and index_out[0] >= 8:       # texel 0's index top bit is implicit
        for c in range(3):
            ends_out[0, c], ends_out[1, c] = ends_out[1, c], ends_out[0, c]
        for t in range(16):
            index_out[t] = 15 - index_out[t]
    if o.partitions == 0 or len(o.two_modes) == 0 or best <= o.skip_below:
        return best, mode, partition
    _partition_estimates(interp, s.moments, s.sums, s.estimates)
    _smallest(s.estimates, o.partitions, s.order)
    cont, q = s.ends2, s.q2
    for k in range(o.partitions):
        p = s.order[k]
        _fit_partition(p, o.fit_iterations, target, interp, tangent, texel_weight, signed, table,
                       cont, s)
        stored = 0
        for m in o.two_modes:
            if o.mode_budget and stored == o.mode_budget:
                break
            excess = _quantize_two_region(m, cont, signed, q)
            stored += excess <= 1.0
            if excess > 1.0 + o.two_region_slack and np.isfinite(best):
                continue
            err = _score_two_region(m, q, p, target, texel_weight, signed, table, di, s.pal)
            if err < best:
                best, mode, partition = err, m, p
                ends_out[:], index_out[:] = q, di
    return best, mode, partition


_CHUNK = 64   # blocks per parallel task (each task allocates its Scratch once)


@numba.njit(cache=True, parallel=True)
def _encode_blocks(x, half, weight, signed, log, table, search):
    """`_encode_block` of every sanitized block x float32 (B,16,3) (half: its half bit
    patterns uint16; weight float64 (B,16) its texels' weights) under the Search options:
    the blocks uint8 (B,16), their scored errors float64 (B,) and modes int64 (B,). Each block is encoded alone: the same bytes at any
    thread count."""
    n = x.shape[0]
    out = np.empty((n, 16), np.uint8)
    err = np.empty(n)
    mode = np.empty(n, np.int64)
    for task in numba.prange((n + _CHUNK - 1) // _CHUNK):
        s = _scratch()
        target, interp, tangent = s.targets[0], s.targets[1], s.targets[2]
        for b in range(task * _CHUNK, min(n, (task + 1) * _CHUNK)):
            _block_targets(x[b], half[b], signed, log, target, interp, tangent)
            err[b], mode[b], partition = _encode_block(
                target, interp, tangent, weight[b], signed, table, search, s.ends, s.index, s)
            _pack_block(mode[b], s.ends, partition, s.index, out[b], s.words)
    return out, err, mode


def _by_precision(modes) -> np.ndarray:
    """The two-region modes among `modes`, highest endpoint precision first, int64 (M,)."""
    two = [m for m in modes if m <= 10]
    return np.array(sorted(two, key=lambda m: (-layout.MODES[m].endpoint_bits, m)), np.int64)


def encode_scored(x: np.ndarray, *, modes=tuple(range(1, 15)), partitions: int = 2,
                  mode_budget: int = 0, skip_below: float = 0.0, signed: bool = False,
                  metric: str = "log", axis_starts: int = 10, iterations: int = 2,
                  polish: bool = True, rounds: int = 1, fit_iterations: int = 2,
                  delta_slack: float = np.inf, delta_budget: int = 0,
                  two_region_slack: float = np.inf, weights: np.ndarray | None = None):
    """Sanitized blocks float32 (B,16,3) → (blocks uint8 (B,16), each block's error as
    scored float64 (B,), its mode int64 (B,)); options as `encode`, not checked."""
    x = np.ascontiguousarray(x, np.float32)
    weights = np.ones((len(x), 16)) if weights is None else np.ascontiguousarray(weights, np.float64)
    # Fixed argument types: numba compiles once per type signature (an int skip_below
    # would compile the whole encoder again).
    search = Search(
        np.array(bc6h.AXIS_FRACTIONS[:axis_starts], np.float64), int(iterations),
        bool(polish), 11 in modes, np.array([m for m in (14, 13, 12) if m in modes], np.int64),
        int(rounds), float(delta_slack), int(delta_budget), int(partitions),
        _by_precision(modes), int(mode_budget), float(two_region_slack),
        float(skip_below), int(fit_iterations))
    return _encode_blocks(x, x.astype(np.float16).view(np.uint16), weights, bool(signed),
                          metric == "log", metric_table(metric), search)


def encode(blocks, *, signed: bool = False, metric: str = "log", retry_above: float = np.inf,
           retry: dict | None = None, progress: bool = False, chunk: int = 16384,
           weights: np.ndarray | None = None, **options) -> np.ndarray:
    """Encode 4×4 blocks float (B,16,3) as BC6H, each block in the best of `modes` (1-14;
    mode 11 is always fitted first, the others start from it, and it counts only if in
    `modes`). Options (`encode_scored`):

    - mode 11 starts from the best of the first `axis_starts` of bc6h.AXIS_FRACTIONS, then
      `iterations` of LS refit (each followed by a ±1 polish if `polish`);
    - modes 14, 13, 12 (highest precision first) take `rounds` of the same from its
      endpoints. A mode whose delta range the mode-11 endpoints overflow by more than the
      fraction `delta_slack` is skipped; with `delta_budget` > 0 the search stops after
      that many modes that hold them unclamped;
    - modes 1-10 are tried in each block's `partitions` best-estimated partitions, each
      fitted with `fit_iterations` LS rounds, in order of endpoint precision: with
      `mode_budget` > 0 a partition stops after that many modes that stored its endpoints
      unclamped (a lower precision rarely does better), and a mode whose deltas overflow
      their range by more than the fraction `two_region_slack` is not scored; blocks whose
      one-region squared error (summed over texels and channels, in the metric) is
      ≤ `skip_below` skip them.

    Blocks whose error is still above `retry_above` are encoded again with the options
    `retry` (a wider search) and keep the better of the two: the error of an image sits in
    few blocks (on the benchmark's HDR images the worst 5% hold three quarters of it).
    Blocks go through in chunks of `chunk` (a progress bar if `progress`). weights float
    (B,16), finite and ≥ 0, or None (all 1): how much each texel's error counts (the scored
    errors above are the weighted sums; a texel of weight 0 only takes its nearest index).
    Values BC6H cannot hold are replaced and warned about (bc6h.sanitize). Returns uint8
    (B,16); the same input and options give the same bytes (each block is encoded alone).
    """
    blocks = np.asarray(blocks)
    if blocks.ndim != 3 or blocks.shape[1:] != (16, 3):
        raise JaxlmError(f"BC6H encode: blocks must have shape (B, 16, 3), got {blocks.shape}")
    for each in (options, retry or {}):
        check_options(metric=metric, **each)
    x, counts = bc6h.sanitize(blocks, signed=signed)
    bc6h.warn_counts(counts)
    weights = np.ones((len(x), 16)) if weights is None else bc6h.check_weights(weights, len(x))
    data = np.empty((len(x), 16), np.uint8)
    for start in tqdm(range(0, len(x), chunk), desc="BC6H", unit="chunk",
                      disable=None if progress else True):
        part, weight = x[start:start + chunk], weights[start:start + chunk]
        out, err, _ = encode_scored(part, signed=signed, metric=metric, weights=weight, **options)
        hard = np.flatnonzero(err > retry_above) if retry is not None else []
        if len(hard):
            again, err_again, _ = encode_scored(part[hard], signed=signed, metric=metric,
                                                weights=weight[hard], **retry)
            better = err_again < err[hard]
            out[hard[better]] = again[better]
        data[start:start + len(part)] = out
    return data


def check_options(*, metric="log", modes=(11,), partitions=0, axis_starts=1,
                  delta_slack=np.inf, two_region_slack=np.inf, **_) -> None:
    """JaxlmError naming the first impossible option of `encode`."""
    if not set(modes) <= set(layout.MODES):
        raise JaxlmError(f"BC6H encode: modes must be a subset of 1..14, got {modes}")
    if not 0 <= partitions <= 32:
        raise JaxlmError(f"BC6H encode: partitions must be 0..32, got {partitions}")
    if not 1 <= axis_starts <= len(bc6h.AXIS_FRACTIONS):
        raise JaxlmError(f"BC6H encode: axis_starts must be 1..{len(bc6h.AXIS_FRACTIONS)}, "
                         f"got {axis_starts}")
    if metric not in bc6h.METRICS:
        raise JaxlmError(f"BC6H encode: metric must be one of {bc6h.METRICS}, got {metric!r}")
    for name, slack in (("delta_slack", delta_slack), ("two_region_slack", two_region_slack)):
        if not slack >= 0:
            raise JaxlmError(f"BC6H encode: {name} must be ≥ 0, got {slack}")
