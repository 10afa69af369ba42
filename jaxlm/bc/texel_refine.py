"""BC6H lighting maps fitted to the texels the runtime reads, and refined end to end.

The runtime (jaxlm/runtime/lightmap.glsl; its reference jaxlm.rendering.sampling) reads a
packed lightmap through the indirection: each of the four bilinear taps is an original-atlas
pixel (a texel, or a padding pixel beside a chart, which reads what its nearest texel does)
that fetches one packed pixel. A *read* here is one original-atlas pixel a tap can read
(jaxlm.blocks.shared.reachable_pixels), weighted ω_r: 1 for a texel, PADDING_WEIGHT for a
padding pixel (a tap reads it only from the chart's edge). At a read's centre the filter
returns that pixel alone, so the error of the decoded lightmap at every read against its baked
value, in RMSLE space (m(x) = log2(1 + x)), separates per packed pixel p:

    Σ_reads ω_r Σ_c (m(d[p(r)]) − m(x_r))²  =  Σ_p w_p Σ_c (m(d_p) − ȳ_p)²  +  const,

w_p the summed weight of p's reads (`read_weights`; `pixel_weights` counts texels: every texel
counts once, a pixel standing for 5,000 texels weighs 5,000) and ȳ_p their weighted mean of m(x)
(`pixel_targets`; the stored value 2^ȳ − 1, the texels' mean in log space, not the merge's
linear mean). The sum over the ten maps separates per map (direction maps stay BC7). So:

1. `encode_read` encodes a map with the compiled BC6H encoder of every mode
   (jaxlm.bc.bc6h_compiled with READ_ENCODER: two-region modes hold the chart edges and
   shadow edges that one mode-11 line cannot) on those targets, each texel's error weighted
   by w_p: the encoder's objective is then exactly that error;
2. `refine` (steps > 0, off in `jaxlm optimize`) continues from the weighted mode-11 blocks
   of the JAX encoder (jaxlm.bc.bc6h) with `steps` of optax Adam on the same weighted loss
   (straight-through estimators for the index choice and the quantization, as the
   encoder's own refinement), then exact ±1 endpoint polish. Every candidate is scored with
   the exact decode and each block keeps its best, so no step makes the output worse; each
   block then keeps the better of that and 1.

Jitted in fixed-size chunks (one compilation per run). Deterministic. `jaxlm optimize` runs
`encode_read` with refinement off (DEFAULT_STEPS: its gain is small for its time, measured).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from jaxlm.bc import bc6h, bc6h_compiled, blocks_to_image, encode_texture, encoding, image_to_blocks
from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.dds import BC6H_UF16, EncodedTexture
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import packed_pixels

# `refine` options of `jaxlm optimize`: off. benchmarks/refine.py, 16 steps + 1 polish round after
# the weighted encoder: weighted loss -0.5 % (GI crop 256²), -1.4 % (monastery 512²), -1.3 % (1024²),
# render error -0.2 %, -1.3 %, -1.5 %, for 2.2x the encode's time (1024²: 13.8 s -> 44.8 s, 8 maps):
# at 12 M texels that does not fit optimize's 5 min on 2 cores. The weighting by reads is what helps.
DEFAULT_STEPS = 0
DEFAULT_POLISH_ROUNDS = 0
LEARNING_RATE = 256.0   # on the 16-bit interpolation scale, as bc6h.encode's
CHUNK = 16384
# How much a padding pixel's read counts against a texel's: a bilinear tap gives a pixel beside
# a straight chart edge 1/8 of the weight an interior texel gets, integrated over the chart
# (the tent's ∫ over the half texel beyond the edge); benchmarks/refine.py --padding-weight.
PADDING_WEIGHT = 0.125
# The encoder of `encode_read`: jaxlm.bc.encoding's default preset with every axis start and two
# refit rounds per one-region mode. On the 1024² monastery's optimized layout (8 lighting maps):
# weighted loss 215.4 in 0.61 s, against 219.4 in 0.35 s for the default preset and 211.9 in
# 4.0 s for what it replaced (the weighted JAX mode-11 encoder and the unweighted default preset,
# the better per block); 8 refit iterations instead of 2 gain 0.3 % more.
READ_ENCODER = dict(encoding.PRESETS["default"][1], axis_starts=10, iterations=2, rounds=2)


@dataclass
class Reads:
    """The runtime's reads of a packed atlas of size (W', H'): rows int64 (K,), the baked texel
    each read shows (the nearest for a padding pixel); pixel int64 (K,), the packed pixel it
    fetches, flat (y·W' + x); size (W', H'); weight float64 (K,) or None (all 1): how much each
    read counts (a texel 1, a padding pixel PADDING_WEIGHT)."""

    rows: np.ndarray
    pixel: np.ndarray
    size: tuple[int, int]
    weight: np.ndarray | None = None


def runtime_reads(texel_xy: np.ndarray, readable: np.ndarray, size, indirection: np.ndarray | None = None,
                  layout: str | None = None, padding_weight: float = PADDING_WEIGHT) -> Reads:
    """The reads (module doc) of a packed atlas of size (W', H').

    texel_xy int (N, 2): the baked texels' pixels; readable bool (H, W): the original-atlas
    pixels a tap can read (for the identity layout, no indirection, the W'×H' atlas itself);
    indirection uint16 and its layout name as in jaxlm.contracts.optimized.packed_pixels;
    padding_weight: each padding pixel's read weight (a texel's is 1).
    """
    readable = np.asarray(readable, bool)
    height, width = readable.shape
    y, x = np.nonzero(readable)
    rows = fill_index(texel_xy, (width, height))[y, x]
    texel = (texel_xy[rows, 0] == x) & (texel_xy[rows, 1] == y)
    weight = np.where(texel, 1.0, padding_weight)
    if indirection is not None:
        x, y = packed_pixels(indirection, layout, x, y)
    w, h = (int(s) for s in size)
    if len(x) and (x.max() >= w or y.max() >= h):
        raise JaxlmError(f"runtime_reads: a read falls outside the {w}x{h} packed atlas")
    return Reads(rows.astype(np.int64), y.astype(np.int64) * w + x, (w, h), weight)


def pixel_weights(remap_xy: np.ndarray, size) -> np.ndarray:
    """How many reads fetch each packed pixel: float32 (H', W') for pixels remap_xy int (K, 2)
    (x, y) of K reads (a Layout's remap_xy: one per texel; `Reads` adds the padding taps) in
    an atlas of size (W', H')."""
    w, h = (int(s) for s in size)
    xy = np.asarray(remap_xy, np.int64)
    return _counts(xy[:, 1] * w + xy[:, 0], (w, h))


def read_weights(reads: Reads) -> np.ndarray:
    """`pixel_weights` of `reads`, each read counting its weight: float32 (H', W')."""
    return _counts(reads.pixel, reads.size, reads.weight)


def _counts(pixel: np.ndarray, size, weight=None) -> np.ndarray:
    """Occurrences (or summed weights) of each flat pixel int64 (K,) in an atlas of size
    (W', H'): float32 (H', W')."""
    w, h = size
    return np.bincount(pixel, weights=weight, minlength=w * h).astype(np.float32).reshape(h, w)


def log_value(x: np.ndarray) -> np.ndarray:
    """m(x) = log2(1 + max(x, 0)) in float64 (UF16 lighting cannot hold negatives)."""
    return np.log2(1.0 + np.maximum(np.asarray(x, np.float64), 0.0))


def pixel_targets(values: np.ndarray, reads: Reads, unread: np.ndarray) -> np.ndarray:
    """The value each packed pixel should hold: float32 (H', W', 3), 2^ȳ − 1 with ȳ the mean of
    m(values) over its reads, weighted by their weights (values float (K, 3), one row per read,
    accumulated in float64); `unread` (H', W', 3) where no read fetches the pixel (its value
    matters to no one)."""
    w, h = reads.size
    weight = np.ones(len(reads.pixel)) if reads.weight is None else reads.weight
    count = np.bincount(reads.pixel, weights=weight, minlength=w * h)
    out = np.asarray(unread, np.float32).reshape(-1, 3).copy()
    read = count > 0
    for c in range(3):
        total = np.bincount(reads.pixel, weights=weight * log_value(values[:, c]), minlength=w * h)
        out[read, c] = np.exp2(total[read] / count[read]) - 1.0
    return out.reshape(h, w, 3)


def encode_read(image: np.ndarray, values: np.ndarray, reads: Reads, weights: np.ndarray | None = None,
                *, steps: int = DEFAULT_STEPS, polish_rounds: int = DEFAULT_POLISH_ROUNDS,
                all_modes: bool = True, progress: bool = False) -> EncodedTexture:
    """One lighting map of a packed atlas encoded for its reads and refined.

    image float32 (H', W', 3): the packed map as laid out (its value stays where no read
    lands); values float (K, 3): the baked value of every read; weights: `read_weights`
    (computed when None); steps, polish_rounds: `refine`'s (both 0: no refinement);
    all_modes: READ_ENCODER (module doc, 1); False: the JAX mode-11 encoder alone.
    Returns the BC6H UF16 EncodedTexture.
    """
    weights = read_weights(reads) if weights is None else weights
    target = pixel_targets(values, reads, image)
    refined = None
    if not all_modes or steps or polish_rounds:
        refined = encode_texture(target, "lighting", weights=texel_blocks(weights), progress=progress)
        if steps or polish_rounds:
            refined = refine(refined, target, weights, steps=steps, polish_rounds=polish_rounds, progress=progress)
    if not all_modes:
        return refined
    # The compiled encoder's thresholds (skip_below, retry_above) are on one texel's scale:
    # the weights are scaled to a mean of 1 over the pixels read (no choice within a block moves).
    read = weights[weights > 0]
    scale = 1.0 / float(read.mean(dtype=np.float64)) if len(read) else 1.0
    clean, stats = bc6h.sanitize(target)
    bc6h.warn_counts(stats, "encode_read")
    data = bc6h_compiled.encode(image_to_blocks(clean), progress=progress, weights=texel_blocks(weights) * scale,
                                **READ_ENCODER).reshape(-1)
    h, w = weights.shape
    encoded = EncodedTexture(data, BC6H_UF16, w, h, "lighting", stats=stats)
    return encoded if refined is None else _blockwise_best(refined, data.reshape(-1, 16), target, weights)


def block_losses(data: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """`weighted_loss` per block, float64 (B,): data BC6H UF16 uint8 (B·16,) or (B, 16) of a
    map, target float32 (H', W', 3), weights (H', W')."""
    h, w = weights.shape
    decoded = blocks_to_image(bc6h.decode(np.asarray(data).reshape(-1)).astype(np.float32), h, w)
    diff = log_value(decoded) - log_value(target)
    per_pixel = np.asarray(weights, np.float64) * np.sum(diff * diff, axis=2)
    return image_to_blocks(per_pixel[..., None])[..., 0].sum(axis=1)


def _blockwise_best(encoded: EncodedTexture, other: np.ndarray, target: np.ndarray,
                    weights: np.ndarray) -> EncodedTexture:
    """encoded with each block replaced by other's (uint8 (B, 16), the same map's blocks)
    where that has the lower `block_losses`; ties keep encoded's."""
    mine = encoded.data.reshape(-1, 16)
    better = block_losses(other, target, weights) < block_losses(mine, target, weights)
    data = np.where(better[:, None], other, mine).reshape(-1)
    return EncodedTexture(data, encoded.dxgi_format, encoded.width, encoded.height, encoded.kind,
                          encoded.scale, encoded.offset, dict(encoded.stats))


def texel_blocks(weights: np.ndarray) -> np.ndarray:
    """Per-pixel weights (H', W') → per block texel weights float32 (B, 16), blocks row-major."""
    return image_to_blocks(np.asarray(weights, np.float32)[..., None])[..., 0]


def weighted_loss(encoded: EncodedTexture, target: np.ndarray, weights: np.ndarray) -> float:
    """Σ_pixels weights · Σ_c (m(decoded) − m(target))², float64: the refinement's objective
    (module doc, less its constant) for an encoded map, target (H', W', 3), weights (H', W')."""
    return float(block_losses(encoded.data, target, weights).sum())


def refine(encoded: EncodedTexture, target: np.ndarray, weights: np.ndarray, *, steps: int = DEFAULT_STEPS,
           polish_rounds: int = DEFAULT_POLISH_ROUNDS, learning_rate: float = LEARNING_RATE,
           chunk: int = CHUNK, progress: bool = False) -> EncodedTexture:
    """Refine a mode-11 BC6H UF16 map against target float32 (H', W', 3) with pixel weights
    (H', W') (module doc): Adam steps then polish rounds, each block keeping its best, so the
    weighted loss of no block rises. Returns a new EncodedTexture of the same size and format."""
    if encoded.dxgi_format != BC6H_UF16 or encoded.kind != "lighting":
        raise JaxlmError("refine: only BC6H UF16 lighting maps are refined")
    if steps < 0 or polish_rounds < 0:
        raise JaxlmError(f"refine: steps and polish_rounds must be ≥ 0, got {steps}, {polish_rounds}")
    h, w = encoded.height, encoded.width
    if target.shape != (h, w, 3) or weights.shape != (h, w):
        raise JaxlmError(f"refine: target {target.shape} / weights {weights.shape} do not match the "
                         f"{w}x{h} map")
    x, counts = bc6h.sanitize(image_to_blocks(np.asarray(target, np.float32)))
    bc6h.warn_counts(counts, "refine target")
    texel_weight = bc6h.check_weights(texel_blocks(weights), len(x))
    q0, q1, index = bc6h.unpack_mode11(encoded.data)
    n = len(x)
    size = bc6h.chunk_size(n, chunk)
    out = np.empty((n, 16), np.uint8)
    for start in tqdm(range(0, n, size), desc="refine", unit="chunk", disable=None if progress else True):
        part = slice(start, start + size)
        keep = min(size, n - start)
        args = [bc6h.padded(a[part], size) for a in (x, texel_weight, q0, q1, index)]
        result = _refine_chunk(*(jnp.asarray(a.transpose(2, 1, 0) if a.ndim == 3 else a.T) for a in args),
                               steps=steps, polish_rounds=polish_rounds, learning_rate=learning_rate)
        out[start:start + keep] = bc6h.pack_mode11(*(np.asarray(r).T for r in result))[:keep]
    return EncodedTexture(out.reshape(-1), encoded.dxgi_format, w, h, encoded.kind, encoded.scale,
                          encoded.offset, dict(encoded.stats))


@partial(jax.jit, static_argnames=("steps", "polish_rounds", "learning_rate"))
def _refine_chunk(x, texel_weight, q0, q1, index, *, steps, polish_rounds, learning_rate):
    """One chunk: targets float32 (3,16,C), texel weights (16,C), the encoded endpoints int32
    (3,C) ×2 and indices (16,C) → the refined ones, anchored (bc6h.anchored)."""
    target = bc6h._targets(x, False, "log")[0]
    err = bc6h._texel_error(q0, q1, index, target, False, "log", texel_weight=texel_weight).sum(axis=0)
    best = (q0, q1, index, err)
    if steps:
        best = bc6h._refine(best, target, False, "log", steps, learning_rate, texel_weight)
    best = bc6h.polished(best, target, False, "log", polish_rounds, texel_weight)
    return bc6h.anchored(*best[:3])
