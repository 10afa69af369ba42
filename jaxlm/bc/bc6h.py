"""BC6H encoder in JAX (mode 11: one region, 10-bit endpoints, 4-bit indices) and decoder.

The encoder works per block, vectorized over blocks and jitted in fixed-size chunks:

1. endpoints at several places along the block's principal axis (the best one scored
   exactly), on the interpolation scale (the decoder interpolates
   unquantized endpoints u = 64·q + 32 and finishes with h = (u·31) >> 6 half-float bits, so
   the palette is linear in half-bit patterns, not in value);
2. `iterations` rounds of: quantize, choose every texel's index by trying all 16 entries of
   the exactly decoded palette in the error metric, then a weighted least-squares refit of
   the endpoints (weights = the metric's secant slope at each texel, squared);
3. `refine_steps` of optax Adam on a differentiable surrogate of the decoded
   block (straight-through estimators for the index choice and every rounding step);
4. `polish_rounds` of exact discrete search: with indices fixed the error separates per
   channel, so each channel tries its endpoints' ±1 neighbours (9 pairs), then indices are
   chosen again.

Every candidate is scored exactly and each block keeps its best, so no stage can make a
block worse. The error metric is log2(1+|x|) ("log", RMSLE, for lighting) or the value
itself ("linear", for direction maps).
"""

from __future__ import annotations

import warnings
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from jaxlm.bc import layout
from jaxlm.contracts.errors import JaxlmError

HALF_MAX = 65504.0
MODE11 = layout.MODES[11]
_W4 = jnp.asarray(layout.WEIGHTS4, jnp.int32)
METRICS = ("log", "linear")


# ---------------------------------------------------------------- input sanitizing

def sanitize(blocks, *, signed: bool = False) -> tuple[np.ndarray, dict[str, int]]:
    """Replace values BC6H cannot hold, counting each kind.

    blocks: float (..., 3). NaN → 0; ±Inf and |x| > 65504 → ±65504; for unsigned (UF16)
    negatives → 0. Returns (float32 array of the same shape, counts
    {"nan", "inf", "over_max", "negative"}).
    """
    x = np.array(blocks, dtype=np.float32)
    nan = np.isnan(x)
    inf = np.isinf(x)
    counts = {"nan": int(nan.sum()), "inf": int(inf.sum()),
              "over_max": int((~inf & (np.abs(x) > HALF_MAX)).sum()),
              "negative": 0 if signed else int((~nan & (x < 0)).sum())}
    x[nan] = 0.0
    np.clip(x, 0.0 if not signed else -HALF_MAX, HALF_MAX, out=x)
    return x, counts


def warn_counts(counts: dict[str, int], what: str = "BC6H input") -> None:
    """warnings.warn one line naming every non-zero count from `sanitize`."""
    bad = {k: v for k, v in counts.items() if v}
    if bad:
        text = ", ".join(f"{v} {k}" for k, v in bad.items())
        warnings.warn(f"{what}: replaced {text} value(s) (NaN→0, Inf/over 65504→±65504, "
                      f"negative→0 in UF16)", RuntimeWarning, stacklevel=3)


# ---------------------------------------------------------------- exact decoder arithmetic (JAX)

def _qmax(signed: bool, bits=10):
    """Largest endpoint magnitude of `bits`-bit endpoints (two's complement when signed).
    bits: a Python int or a traced int32 (the two-region modes scan over their precisions)."""
    return (1 << (bits - 1)) - 1 if signed else (1 << bits) - 1


def _unquantize(q, signed: bool, bits=10):
    """`bits`-bit endpoints (int32) → interpolation scale (int32), as the decoder does
    (layout.unquantize: 10 bits give 64·q + 32; 16 bits are the scale itself)."""
    if not signed:
        unq = jnp.where(q == 0, 0, jnp.where(q == _qmax(False, bits), 0xFFFF,
                                              ((q << 16) + 0x8000) >> bits))
        return jnp.where(bits >= 15, q, unq)
    mag = jnp.abs(q)
    unq = jnp.where(mag == 0, 0, jnp.where(mag >= _qmax(True, bits), 0x7FFF,
                                           ((mag << 15) + 0x4000) >> (bits - 1)))
    return jnp.where(bits >= 16, q, jnp.where(q < 0, -unq, unq))


def _half_value(bits):
    """Non-negative half-float bit patterns (int32 ≤ 0x7BFF) → float32 values.

    Built from the float32 bit pattern (XLA's CPU float16 conversion is much slower).
    """
    exponent = bits >> 10
    mantissa = bits & 1023
    normal = jax.lax.bitcast_convert_type(((exponent + 112) << 23) | (mantissa << 13),
                                          jnp.float32)
    return jnp.where(exponent == 0, mantissa.astype(jnp.float32) * 2.0 ** -24, normal)


def _decoded(u0, u1, weight, signed: bool):
    """Exact decoded value of interpolating unquantized endpoints u0, u1 with `weight`/64."""
    v = (u0 * (64 - weight) + u1 * weight + 32) >> 6
    mag = (jnp.abs(v) * 31) >> (5 if signed else 6)
    value = _half_value(mag)
    return jnp.where(v < 0, -value, value)


def _metric(x, metric: str):
    if metric == "log":
        return jnp.sign(x) * jnp.log2(1.0 + jnp.abs(x))
    return x


def _quantize(e, signed: bool, bits: int = 10):
    """Continuous endpoints on the interpolation scale → nearest `bits`-bit endpoints (int32)."""
    step = jnp.exp2(jnp.float32(16) - bits)    # interpolation-scale units per step (signed too)
    offset = jnp.where(bits >= 16, 0.0, step / 2)
    mag = jnp.clip(jnp.round((jnp.abs(e) - offset) / step), 0, _qmax(signed, bits))
    mag = mag.astype(jnp.int32)
    return jnp.where(e < 0, -mag, mag) if signed else mag


def _palette_metric(q0, q1, signed, metric, bits=10, weights=_W4):
    """Endpoints int32 (3,B) of `bits` bits → metric of the decoded palette entries for
    interpolation `weights` int32 (K,), float32 (3,K,B)."""
    u0 = _unquantize(q0, signed, bits)[:, None]
    u1 = _unquantize(q1, signed, bits)[:, None]
    return _metric(_decoded(u0, u1, weights[None, :, None], signed), metric)


def _pick_texels(palette, target):
    """Best palette entry per texel: palette (3,K,B), target (3,16,B) metric values.

    Returns index int32 (16,B) and each texel's squared error float32 (16,B). A running
    minimum over the K entries (cheaper on CPU than materializing and argmin-ing).
    """
    best = jnp.full(target.shape[1:], jnp.inf, jnp.float32)
    index = jnp.zeros(target.shape[1:], jnp.int32)
    for k in range(palette.shape[1]):
        err = sum((target[c] - palette[c, k]) ** 2 for c in range(3))
        better = err < best
        best = jnp.where(better, err, best)
        index = jnp.where(better, k, index)
    return index, best


def _weighted(err, texel_weight):
    """Squared errors (..., 16, B) times the texels' weights (16,B); unchanged for None."""
    return err if texel_weight is None else err * texel_weight


def _pick(palette, target, texel_weight=None):
    """`_pick_texels` with the error summed per block: index (16,B), error (B,), each texel's
    error times its weight (float32 (16,B); None: every texel 1)."""
    index, err = _pick_texels(palette, target)
    return index, _weighted(err, texel_weight).sum(axis=0)


def _texel_error(q0, q1, index, target, signed, metric, bits=10, weights=_W4, texel_weight=None):
    """Per-channel squared error of `bits`-bit endpoints (3,B) with fixed indices (16,B)
    into `weights`, each texel's times its weight (16,B) (None: 1): (3,B)."""
    u0 = _unquantize(q0, signed, bits)[:, None]
    u1 = _unquantize(q1, signed, bits)[:, None]
    value = _decoded(u0, u1, weights[index][None], signed)
    return jnp.sum(_weighted((_metric(value, metric) - target) ** 2, texel_weight), axis=1)


# ---------------------------------------------------------------- fitting
# Inside the jitted encoder, arrays are laid out block-last, (3 channels, 16 texels, B), so
# that XLA vectorizes over blocks (8x faster on CPU than channel-last).

def _targets(x, signed, metric):
    """Per-texel targets (3,16,B): metric values, interpolation-scale values, and the
    squared slope of the metric along the interpolation scale there (≥ 1e-16, float32-safe)."""
    scale = 32.0 if signed else 64.0
    bits = jax.lax.bitcast_convert_type(x.astype(jnp.float16), jnp.uint16).astype(jnp.int32)
    bits = bits & 0x7FFF
    interp = jnp.sign(x) * bits.astype(jnp.float32) * (scale / 31.0)
    # Metric slope per unit of the interpolation scale, at the target (half spacing there).
    exponent = jnp.maximum(bits >> 10, 1).astype(jnp.float32)
    dvalue = jnp.exp2(exponent - 25.0) * (31.0 / scale)
    dmetric = 1.0 / ((1.0 + jnp.abs(x)) * np.log(2.0)) if metric == "log" else 1.0
    return _metric(x, metric), interp, (dvalue * dmetric) ** 2


# Where to put the endpoints along the principal axis, as fractions of the texels' extent:
# the extremes, and pairs that give up the far tail on one side (a few black or very bright
# texels) so the 16 entries crowd where most texels are. Each is scored exactly.
AXIS_FRACTIONS = ((0.0, 1.0), (0.2, 1.0), (0.4, 1.0), (0.55, 1.0), (0.7, 1.0), (0.8, 1.0),
                  (0.0, 0.8), (0.0, 0.6), (0.0, 0.45), (0.2, 0.8))


def _principal_axis(interp):
    """Mean (3,B), unit principal axis (3,B) and the texels' extent along it (B,) ×2.

    Written per channel on (16,B) planes: batched 3×3 einsums are slow on XLA's CPU backend.
    """
    mean = interp.mean(axis=1)
    dev = interp - mean[:, None]
    cov = {(a, b): jnp.sum(dev[a] * dev[b], axis=0) for a in range(3) for b in range(a, 3)}
    axis = [interp[c].max(0) - interp[c].min(0) + 1e-3 for c in range(3)]
    for _ in range(6):  # power iteration from the bounding-box diagonal
        axis = [sum(cov[min(a, b), max(a, b)] * axis[b] for b in range(3)) + 1e-6 * axis[a]
                for a in range(3)]
        norm = jnp.sqrt(sum(v * v for v in axis))
        axis = [v / norm for v in axis]
    axis = jnp.stack(axis)
    proj = jnp.sum(dev * axis[:, None], axis=0)                        # (16,B)
    return mean, axis, proj.min(axis=0), proj.max(axis=0)


def _least_squares(interp, weight, t, e0, e1):
    """Weighted LS endpoints (3,B) per channel for texels' interpolation fractions t (16,B).

    Keeps e0/e1 where the system is singular (e.g. every texel on one endpoint).
    """
    t = t[None]
    s = 1.0 - t
    a11 = jnp.sum(weight * s * s, 1)
    a12 = jnp.sum(weight * s * t, 1)
    a22 = jnp.sum(weight * t * t, 1)
    r1 = jnp.sum(weight * s * interp, 1)
    r2 = jnp.sum(weight * t * interp, 1)
    det = a11 * a22 - a12 * a12
    ok = det > 1e-4 * a11 * a22
    safe = jnp.where(ok, det, 1.0)
    return (jnp.where(ok, (a22 * r1 - a12 * r2) / safe, e0),
            jnp.where(ok, (a11 * r2 - a12 * r1) / safe, e1))


def _secant_weights(q0, q1, index, target, interp, tangent, signed, metric, bits=10,
                    weights=_W4, texel_weight=None):
    """LS weights (3,16,B) from the metric's secant slope between each texel's target and
    its current decoded value (the squared metric change per unit of the interpolation
    scale). The tangent at the target (`tangent`) is far too small for dark texels, whose
    value grows exponentially along the scale; the secant sees the error actually made.
    Endpoints (3,B) have `bits` bits, indices (16,B) pick from `weights`; texel_weight
    (16,B) (None: 1) scales each texel's (a block of zero weights keeps its endpoints).
    """
    u0 = _unquantize(q0, signed, bits)[:, None]
    u1 = _unquantize(q1, signed, bits)[:, None]
    w = weights[index][None]
    current = ((u0 * (64 - w) + u1 * w + 32) >> 6).astype(jnp.float32)
    du = current - interp
    dm = _metric(_decoded(u0, u1, w, signed), metric) - target
    far = jnp.abs(du) > 64.0   # closer than one 10-bit step: the tangent is accurate
    secant = jnp.where(far, (dm / jnp.where(far, du, 1.0)) ** 2, 0.0)
    weight = jnp.maximum(secant, tangent)
    if texel_weight is None:
        return weight / jnp.max(weight, axis=1, keepdims=True)
    weight = weight * texel_weight
    return weight / jnp.maximum(jnp.max(weight, axis=1, keepdims=True), 1e-30)


def _keep_better(best, cand):
    """Per block, keep the candidate (q0, q1, index, err) with the lower error (B last)."""
    better = cand[3] < best[3]
    return tuple(jnp.where(better, c, b) for b, c in zip(best, cand))


_NEIGHBOURS = tuple((d0, d1) for d0 in (-1, 0, 1) for d1 in (-1, 0, 1))


def _polish(q0, q1, index, target, signed, metric, bits=10, weights=_W4, limit=None,
            texel_weight=None):
    """Exact search over each channel's endpoint pairs within ±1, indices fixed.

    Endpoints (3,B) of `bits` bits; `limit` (None, or int (3,1)): the largest |q1 − q0| a
    delta-coded mode stores, per channel; texel_weight (16,B) or None as in `_pick`. A lax.scan over the 9 pairs: unrolled, XLA's
    fusion makes it 5x slower on CPU.
    """
    top = _qmax(signed, bits)
    lo, hi = (-top if signed else 0), top

    def body(carry, delta):
        best_err, best0, best1 = carry
        c0 = jnp.clip(q0 + delta[0], lo, hi)
        c1 = jnp.clip(q1 + delta[1], lo, hi)
        err = _texel_error(c0, c1, index, target, signed, metric, bits, weights, texel_weight)
        better = err < best_err
        if limit is not None:
            better &= jnp.abs(c1 - c0) <= limit
        return (jnp.where(better, err, best_err), jnp.where(better, c0, best0),
                jnp.where(better, c1, best1)), None

    init = (jnp.full(q0.shape, jnp.inf, jnp.float32), q0, q1)
    (_, best0, best1), _ = jax.lax.scan(body, init, jnp.asarray(_NEIGHBOURS, jnp.int32))
    return best0, best1


# ---------------------------------------------------------------- optax refinement

def _half_value_smooth(h):
    """Half bit pattern as a continuous float → value, piecewise linear (differentiable)."""
    exponent = jax.lax.stop_gradient(jnp.clip(jnp.floor(h / 1024.0), 0.0, 30.0))
    mantissa = h - 1024.0 * exponent
    return jnp.where(exponent == 0, h * 2.0 ** -24,
                     jnp.exp2(exponent - 15.0) * (1.0 + mantissa / 1024.0))


def _surrogate(e0, e1, index, signed):
    """Decoded block (3,16,B) from continuous endpoints (3,B): exact forward, smooth backward."""
    scale = 32.0 if signed else 64.0
    w = _W4[index][None]
    exact = _decoded(_unquantize(_quantize(e0, signed), signed)[:, None],
                     _unquantize(_quantize(e1, signed), signed)[:, None], w, signed)
    t = w.astype(jnp.float32) / 64.0
    v = e0[:, None] * (1.0 - t) + e1[:, None] * t
    smooth = jnp.sign(v) * _half_value_smooth(jnp.abs(v) * 31.0 / scale)
    return smooth + jax.lax.stop_gradient(exact - smooth)


def _scored(e0, e1, target, signed, metric, texel_weight=None):
    """Continuous endpoints (3,B) quantized and scored exactly: (q0, q1, index, err (B,))."""
    q0, q1 = _quantize(e0, signed), _quantize(e1, signed)
    index, err = _pick(_palette_metric(q0, q1, signed, metric), target, texel_weight)
    return q0, q1, index, err


def _refine(best, target, signed, metric, steps, learning_rate, texel_weight=None):
    """optax Adam on the surrogate from the endpoints of `best` (q0, q1, index, err: B last);
    indices re-chosen (hard, no gradient) every step. Every step's endpoints are scored
    exactly and each block keeps its best, so the result is never worse than `best`."""
    opt = optax.adam(learning_rate)
    params = jnp.stack([_unquantize(best[0], signed), _unquantize(best[1], signed)]).astype(jnp.float32)

    def loss(p, index):
        value = _surrogate(p[0], p[1], index, signed)
        return jnp.sum(_weighted((_metric(value, metric) - target) ** 2, texel_weight))

    def step(carry, _):
        p, state, kept = carry
        cand = _scored(p[0], p[1], target, signed, metric, texel_weight)
        grad = jax.grad(loss)(p, cand[2])
        updates, state = opt.update(grad, state, p)
        return (optax.apply_updates(p, updates), state, _keep_better(kept, cand)), None

    (params, _, kept), _ = jax.lax.scan(step, (params, opt.init(params), best), None, length=steps)
    return _keep_better(kept, _scored(params[0], params[1], target, signed, metric, texel_weight))


# ---------------------------------------------------------------- per-chunk encoder

def mode11_fit(x, *, signed, metric, iterations, polish_rounds, refine_steps, learning_rate,
               texel_weight=None):
    """The mode-11 fit of sanitized blocks float32 (3,16,B) (traced inside a jit), each
    texel's squared error times texel_weight float32 (16,B) (None: every texel 1).

    Returns the targets (target, interp, tangent: `_targets`) and the best (q0, q1 int32
    (3,B), index int32 (16,B), err float32 (B,)); indices not yet flipped for texel 0.
    """
    target, interp, tangent = _targets(x, signed, metric)
    mean, axis, lo, hi = _principal_axis(interp)

    def scored(e0, e1):
        return _scored(e0, e1, target, signed, metric, texel_weight)

    def improve(state, c0, c1):
        """Keep the candidate endpoints (continuous c0, c1) where they score better."""
        best, e0, e1 = state
        cand = scored(c0, c1)
        better = cand[3] < best[3]
        return (_keep_better(best, cand), jnp.where(better, c0, e0),
                jnp.where(better, c1, e1))

    def along_axis(fraction):
        return mean + (lo + fraction * (hi - lo)) * axis

    starts0 = jnp.stack([along_axis(a) for a, _ in AXIS_FRACTIONS])    # (K,3,B)
    starts1 = jnp.stack([along_axis(b) for _, b in AXIS_FRACTIONS])
    state = (scored(starts0[0], starts1[0]), starts0[0], starts1[0])
    # A scan, not an unrolled loop: XLA's CPU fusion of unrolled candidates is much slower.
    state, _ = jax.lax.scan(lambda st, c: (improve(st, c[0], c[1]), None), state,
                            (starts0[1:], starts1[1:]))
    for _ in range(iterations):
        best, e0, e1 = state
        weight = _secant_weights(*best[:3], target, interp, tangent, signed, metric,
                                 texel_weight=texel_weight)
        state = improve(state, *_least_squares(interp, weight, _W4[best[2]] / 64.0, e0, e1))
    best = state[0]
    if refine_steps:
        best = _refine(best, target, signed, metric, refine_steps, learning_rate, texel_weight)
    return (target, interp, tangent), polished(best, target, signed, metric, polish_rounds,
                                               texel_weight)


def polished(best, target, signed, metric, rounds, texel_weight=None):
    """`rounds` of `_polish` then a fresh index choice, each block keeping its best of
    (q0, q1, index, err) (B last); mode-11 endpoints."""
    for _ in range(rounds):
        q0, q1 = _polish(best[0], best[1], best[2], target, signed, metric,
                         texel_weight=texel_weight)
        index, err = _pick(_palette_metric(q0, q1, signed, metric), target, texel_weight)
        best = _keep_better(best, (q0, q1, index, err))
    return best


@partial(jax.jit, static_argnames=("signed", "metric", "iterations", "polish_rounds",
                                   "refine_steps", "learning_rate"))
def _encode_chunk(x, texel_weight=None, **options):
    """Sanitized blocks float32 (3,16,B) (texel weights (16,B) or None) → mode-11 endpoints
    int32 (3,B) ×2, indices (16,B) (`anchored`)."""
    return anchored(*mode11_fit(x, texel_weight=texel_weight, **options)[1][:3])


def anchored(q0, q1, index):
    """Mode-11 endpoints (3,B) ×2 and indices (16,B) with the first texel's index < 8 (its
    top bit is implicit), swapping the endpoints where needed: the same block."""
    flip = index[0] >= 8
    return (jnp.where(flip, q1, q0), jnp.where(flip, q0, q1),
            jnp.where(flip, 15 - index, index))


def pack_mode11(q0: np.ndarray, q1: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Mode-11 blocks from endpoints q0, q1 int (B,3) (two's complement if signed) and
    indices int (B,16) with index[:, 0] < 8. Returns uint8 (B,16).

    The mode-11 case of `layout.pack` as two 64-bit words (tests check they agree): mode
    bits 0-4, endpoints 10 bits each from bit 5, texel 0's index 3 bits from 65, then 4 each.
    """
    q0 = np.asarray(q0, np.uint64) & np.uint64(0x3FF)
    q1 = np.asarray(q1, np.uint64) & np.uint64(0x3FF)
    index = np.asarray(index, np.uint64)
    u = lambda v: np.uint64(v)  # noqa: E731  (numpy shifts need matching dtypes)
    lo = (u(MODE11.mode_value) | q0[:, 0] << u(5) | q0[:, 1] << u(15) | q0[:, 2] << u(25)
          | q1[:, 0] << u(35) | q1[:, 1] << u(45) | (q1[:, 2] & u(0x1FF)) << u(55))
    shifts = np.array([1] + [4 * k for k in range(1, 16)], np.uint64)
    hi = q1[:, 2] >> u(9) | np.bitwise_or.reduce(index << shifts, axis=1)
    return np.stack([lo, hi], axis=1).astype("<u8").view(np.uint8).reshape(-1, 16)


def unpack_mode11(data: np.ndarray, signed: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of `pack_mode11`: uint8 (B,16) mode-11 blocks → q0, q1 int32 (B,3) (sign
    extended if signed), index int32 (B,16). JaxlmError if a block is of another mode."""
    words = np.ascontiguousarray(np.asarray(data, np.uint8).reshape(-1, 16)).view("<u8")
    lo, hi = words[:, 0].astype(np.uint64), words[:, 1].astype(np.uint64)
    u = lambda v: np.uint64(v)  # noqa: E731
    if np.any(lo & u(0x1F) != u(MODE11.mode_value)):
        raise JaxlmError("unpack_mode11: a block is not a mode-11 block")
    field = lambda word, shift, width: (word >> u(shift)) & u((1 << width) - 1)  # noqa: E731
    q0 = np.stack([field(lo, 5 + 10 * c, 10) for c in range(3)], axis=1)
    q1 = np.stack([field(lo, 35, 10), field(lo, 45, 10),
                   field(lo, 55, 9) | field(hi, 0, 1) << u(9)], axis=1)
    index = np.stack([field(hi, 1, 3)] + [field(hi, 4 * k, 4) for k in range(1, 16)], axis=1)
    q0, q1 = q0.astype(np.int32), q1.astype(np.int32)
    if signed:
        q0, q1 = np.where(q0 >= 512, q0 - 1024, q0), np.where(q1 >= 512, q1 - 1024, q1)
    return q0, q1, index.astype(np.int32)


def encode(blocks, *, signed: bool = False, metric: str = "log", iterations: int = 2,
           polish_rounds: int = 2, refine_steps: int = 4, learning_rate: float = 256.0,
           chunk: int = 16384, progress: bool = False, weights=None) -> np.ndarray:
    """Encode 4×4 blocks as BC6H (mode 11).

    blocks: float (B,16,3), texels row-major inside each block. signed selects SF16 (else
    UF16). metric: "log" (log2(1+|x|), RMSLE) or "linear". refine_steps > 0 adds optax
    refinement (4 by default: it brings real blocks within 10% of an exhaustive search;
    iterations=1, polish_rounds=0, refine_steps=0 is the fastest setting) (learning_rate on the 16-bit interpolation scale, where one 10-bit step is 64;
    256 measured best on real and synthetic blocks, see benchmarks/bc6h.py).
    weights: None (every texel counts the same) or float (B,16), ≥ 0 and finite: each
    texel's squared error is multiplied by its weight in every choice (e.g. how many
    original texels read it: jaxlm.bc.texel_refine.pixel_weights).
    Values BC6H cannot hold are replaced and counted in a RuntimeWarning (see `sanitize`).
    Returns uint8 (B,16). Deterministic: same input and options → same bytes.
    """
    if metric not in METRICS:
        raise JaxlmError(f"BC6H encode: metric must be one of {METRICS}, got {metric!r}")
    options = dict(signed=signed, metric=metric, iterations=iterations,
                   polish_rounds=polish_rounds, refine_steps=refine_steps,
                   learning_rate=learning_rate)
    return encode_chunks(blocks, signed, lambda part, *w: _encode_chunk(part, *w, **options),
                         _pack_chunk, chunk, progress, weights)


def _pack_chunk(q0, q1, index) -> np.ndarray:
    """`_encode_chunk`'s block-last outputs → uint8 (B,16) mode-11 blocks."""
    return pack_mode11(np.asarray(q0).T, np.asarray(q1).T, np.asarray(index).T)


def encode_chunks(blocks, signed: bool, encode_chunk, pack, chunk: int,
                  progress: bool, weights=None) -> np.ndarray:
    """Validate and sanitize blocks float (B,16,3), encode them in chunks, pack them.

    encode_chunk: jitted, float32 (3,16,C) [, texel weights float32 (16,C) when `weights`
    (B,16) is given] → block-last outputs; pack: those outputs → uint8 (C,16). Chunks are
    padded to one power-of-two size (≥ 64, ≤ `chunk`): one compilation per run. Returns
    uint8 (B,16).
    """
    blocks = np.asarray(blocks)
    if blocks.ndim != 3 or blocks.shape[1:] != (16, 3):
        raise JaxlmError(f"BC6H encode: blocks must have shape (B, 16, 3), got {blocks.shape}")
    x, counts = sanitize(blocks, signed=signed)
    warn_counts(counts)
    if weights is not None:
        weights = check_weights(weights, len(x))
    n = len(x)
    out = np.empty((n, 16), np.uint8)
    size = chunk_size(n, chunk)
    for start in tqdm(range(0, n, size), desc="BC6H", unit="chunk",
                      disable=None if progress else True):
        parts = [padded(x[start:start + size], size).transpose(2, 1, 0)]
        if weights is not None:
            parts.append(padded(weights[start:start + size], size).T)
        keep = min(size, n - start)
        out[start:start + keep] = pack(*encode_chunk(*map(jnp.asarray, parts)))[:keep]
    return out


def chunk_size(n: int, chunk: int) -> int:
    """The one chunk size for n blocks: a power of two, ≥ 64, ≤ `chunk` (one compilation)."""
    return min(max(1, chunk), max(64, 1 << max(n - 1, 0).bit_length()))


def padded(part: np.ndarray, size: int) -> np.ndarray:
    """part (C, ...) padded with zeros to (size, ...) (the fixed chunk shape)."""
    if len(part) == size:
        return part
    return np.concatenate([part, np.zeros((size - len(part),) + part.shape[1:], part.dtype)])


def check_weights(weights, n: int) -> np.ndarray:
    """Texel weights float (n,16), finite and ≥ 0, as float32; JaxlmError otherwise."""
    weights = np.asarray(weights, np.float32)
    if weights.shape != (n, 16):
        raise JaxlmError(f"BC6H encode: weights must have shape ({n}, 16), got {weights.shape}")
    if not np.all(np.isfinite(weights)) or np.any(weights < 0):
        raise JaxlmError("BC6H encode: weights must be finite and non-negative")
    return weights


def decode(data, *, signed: bool = False) -> np.ndarray:
    """Decode BC6H blocks (any mode): uint8 (B,16) → float16 (B,16,3), texels row-major."""
    data = np.asarray(data, np.uint8)
    if data.size % 16:
        raise JaxlmError(f"BC6H decode: {data.size} bytes is not a whole number of blocks")
    return layout.decode_bits(data.reshape(-1, 16), signed).view(np.float16)
