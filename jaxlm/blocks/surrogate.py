"""The error space and a fast surrogate of the BC6H error of a 4x4 block.

Error space: every channel is mapped to the space the errors are scored in (RMSLE):
lighting values x >= 0 to log2(x + 1); direction components d in [-1, 1] to
log2((d * 0.5 + 0.5) + 1), i.e. the same log2(v + 1) applied to the [0, 1] value a
direction texture stores. A squared distance in this space is what RMSLE sums.

Surrogate: BC6H mode 11 stores one line segment per block per texture and puts every texel
on one of 16 points along it, so a block compresses well when, in each of the ten 3-channel
textures, its 16 texels lie near one line. The surrogate cost of a block is the sum over the
ten textures of the squared residual of its texels off their best-fit line (least squares,
through the mean, along the principal axis): the error that remains even with unquantized
endpoints and indices, plus SPREAD_WEIGHT times the squared spread along the line, for the
index and endpoint quantization (and the half-float palette's curvature) that grow with the
segment's length. SPREAD_WEIGHT is a least-squares fit of jaxlm.bc.bc6h's real per-block
squared log error to (residual, spread) on 2,500 blocks of synthetic lightmap texels
(jaxlm.merging.synthetic; real error ~ 1.59 residual + 0.0047 spread).
"""

from __future__ import annotations

import numpy as np

from jaxlm.contracts.channels import MAPS, N_CHANNELS

N_TEXTURES = N_CHANNELS // 3  # 10: {hq,lq} x {dir,dom,b0,b1,b2}
# Channel mask of the direction components (x, y, z of hq.dir and lq.dir).
DIRECTION_CHANNELS = np.array([MAPS[(k // 3) % len(MAPS)] == "dir" for k in range(N_CHANNELS)])
_POWER_STEPS = 6
SPREAD_WEIGHT = 0.003


# Feature column i*10 + t holds component i of texture t (CHANNELS column 3t + i): the three
# components of all ten textures each form one contiguous run of 10 columns.
COMPONENT_MAJOR = np.arange(N_CHANNELS).reshape(N_TEXTURES, 3).T.ravel()


def error_space(texels: np.ndarray, chunk: int = 1 << 20) -> np.ndarray:
    """Block features: texels float32 (M, 30) mapped to the error space (see module doc),
    float32 (M, 30) with columns in COMPONENT_MAJOR order.

    Negative lighting values are clamped to 0 (BC6H UF16 cannot store them).
    """
    out = np.empty(texels.shape, np.float32)
    for s in range(0, len(texels), chunk):
        x = texels[s:s + chunk]
        v = np.where(DIRECTION_CHANNELS, x * np.float32(0.5) + np.float32(0.5), np.maximum(x, 0))
        out[s:s + chunk] = np.log2(v + np.float32(1))[:, COMPONENT_MAJOR]
    return out


_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # unique entries of a 3x3 symmetric
_ENTRY = ((0, 3, 4), (3, 1, 5), (4, 5, 2))                    # (i, j) -> index into _PAIRS

# Layout: a texture's three components are kept in separate (..., 10) arrays, and all sums
# over a set's members are one batched matmul of weights against per-point moments. Measured
# here, numpy's batched BLAS matmul is ~10x faster than XLA CPU for these tiny batched sums,
# and both reduce a trailing axis of 3 slowly.


def components(points: np.ndarray) -> list[np.ndarray]:
    """Features (..., n, 30) -> three (..., n, 10): component x/r, y/g, z/b of each texture."""
    return [points[..., 10 * i:10 * i + 10] for i in range(3)]


def moments(points: np.ndarray) -> np.ndarray:
    """Per-point first and second moments: (..., n, 30) -> float32 (..., n, 90).

    Columns: the 3 components (10 each), then the 6 unique products p_i p_j (10 each).
    Centre the points first (e.g. on their set's mean) so the covariance is formed from small
    numbers and does not cancel in float32.
    """
    p = components(points)
    return np.concatenate([points] + [p[i] * p[j] for i, j in _PAIRS], axis=-1)


def fit_lines(q: np.ndarray, weights: np.ndarray) -> tuple[list, list, np.ndarray]:
    """Best-fit line per texture of weighted point sets.

    q float32 (..., n, 90) the members' moments; weights float32 (..., s, n), non-negative
    (0/1 selects members), one row per set. Returns (mean, axis, cost): mean and unit axis as
    three (..., s, 10) arrays each (axis by power iteration; 0 for a single point, where every
    direction fits exactly), and cost float64 (..., s): the weighted squared residual off the
    lines, summed over the ten textures.
    """
    sums = np.matmul(weights, q)                                                 # (..., s, 90)
    total = np.maximum(weights.sum(axis=-1), 1e-30)[..., None]                   # (..., s, 1)
    mean = [sums[..., 10 * i:10 * i + 10] / total for i in range(3)]
    c = [sums[..., 30 + 10 * k:40 + 10 * k] - total * mean[i] * mean[j] for k, (i, j) in enumerate(_PAIRS)]
    cov = [[c[_ENTRY[i][j]] for j in range(3)] for i in range(3)]
    axis = _top_eigenvector(cov)
    along = sum(axis[i] * cov[i][j] * axis[j] for i in range(3) for j in range(3))
    cost = np.maximum(c[0] + c[1] + c[2] - (1 - SPREAD_WEIGHT) * along, 0).sum(axis=-1, dtype=np.float64)
    return mean, axis, cost


def _matmul3(a: list, b: list) -> list:
    """Product of two 3x3 matrices held as nested lists of arrays."""
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _top_eigenvector(cov: list) -> list:
    """Unit principal eigenvector of symmetric 3x3 matrices (nested lists of (...) arrays).

    Power iteration on (C / s)^4, i.e. 4 * _POWER_STEPS steps on C, from the column of
    largest diagonal (C e_j is orthogonal to the top axis only where C vanishes along it).
    s, the sum of |C_ij|, bounds every entry by 1 and lies within 3 trace C for a PSD C, so
    the fourth power neither overflows nor underflows. Returns three arrays; 0 where C = 0.
    """
    scale = 1 / np.maximum(sum(np.abs(v) for row in cov for v in row), 1e-30)
    c = [[v * scale for v in row] for row in cov]
    c2 = _matmul3(c, c)
    c4 = _matmul3(c2, c2)
    first = np.argmax(np.stack([c[0][0], c[1][1], c[2][2]]), axis=0)
    axis = [np.choose(first, c[i]) for i in range(3)]
    for _ in range(_POWER_STEPS):
        axis = [sum(c4[i][j] * axis[j] for j in range(3)) for i in range(3)]
        norm = np.maximum(np.sqrt(sum(a * a for a in axis)), 1e-30)
        axis = [a / norm for a in axis]
    return axis


def line_residual(points: np.ndarray, mean: list, axis: list) -> np.ndarray:
    """Each point's surrogate cost in each set: squared distance to the set's lines plus
    SPREAD_WEIGHT times the squared distance along them, summed over the ten textures.

    points float32 (..., n, 30); mean, axis: three (..., s, 10) arrays (from fit_lines)
    -> float32 (..., s, n).
    """
    d = [p[..., None, :, :] - mu[..., :, None, :] for p, mu in zip(components(points), mean)]
    # In place: these (..., s, n, 10) temporaries dominate the refinement's time.
    along = d[0] * axis[0][..., :, None, :]
    for di, a in zip(d[1:], axis[1:]):
        along += di * a[..., :, None, :]
    sq = np.square(d[0], out=d[0])
    for di in d[1:]:
        sq += np.square(di, out=di)
    np.square(along, out=along)
    along *= np.float32(1 - SPREAD_WEIGHT)
    sq -= along
    return np.maximum(sq, 0, out=sq).sum(axis=-1)


def block_cost(blocks: np.ndarray) -> np.ndarray:
    """Surrogate cost of each block: float32 (B, 16, 30) features (error_space) -> float64 (B,)."""
    centred = blocks - blocks.mean(axis=-2, keepdims=True)
    ones = np.ones((len(blocks), 1, blocks.shape[1]), np.float32)
    return fit_lines(moments(centred), ones)[2][:, 0]


def total_cost(features: np.ndarray, order: np.ndarray, chunk_blocks: int = 1 << 14) -> float:
    """Surrogate cost of a whole assignment, summed over blocks in float64.

    features float32 (M, 30) from error_space; order int (16*B,) slot -> texel index.
    """
    blocks = order.reshape(-1, 16)
    return float(sum(block_cost(features[blocks[s:s + chunk_blocks]]).sum()
                     for s in range(0, len(blocks), chunk_blocks)))
