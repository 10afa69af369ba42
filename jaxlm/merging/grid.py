"""Log-space grids over texels: cell hashing (jitted), bucket ids (host sort), buckets valid by construction.

**The transform.** u(x) = sign(x) * log1p(|x| / c) / log1p(eps) with c = abs_tol / eps (for
abs_tol = 0: u(x) = sign(x) * (OFFSET + log|x| / log1p(eps)), u(0) = 0, so zeros, positives
and negatives never share a cell). If 0 <= a <= b and u(b) - u(a) <= 1 then
(b + c) <= (1 + eps)(a + c), i.e. b - a <= eps*a + abs_tol, and the mean m >= a of any
members in [a, b] satisfies |x - m| <= b - a <= eps*|m| + abs_tol. Across zero, u is odd,
concave on [0, inf) and u(0) = 0, so it is subadditive: u(b) + u(|a|) < 1 gives
b + |a| < abs_tol. Hence a cell of width <= 1 in u is a valid group by construction (up to
float32 rounding of u, about 1e-3 cell at |x| = 1e30: the cells used for that are shrunk
by VALID_WIDTH and every output is validated in float64 anyway).

**Buckets.** The cell coordinates (30 int32 plus a cluster label) are hashed to two uint32
words inside the jitted kernel (jax x64 stays off). On the host a packed uint64 key
(hash bits | row bits) goes through np.sort, which also orders each bucket by row; the
full 64-bit hash of neighbours is then compared, so a collision of the packed hash bits
only splits a bucket (never joins two).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

VALID_WIDTH = 1.0 - 2e-3  # cell width (in u) that is valid by construction, with a float32 margin
_ZERO_OFFSET = 12_000.0    # > |log(1.4e-45)| / log1p(eps) for eps >= 0.01: keeps u(x != 0) away from 0
_GOLDEN = np.uint32(0x9E3779B1)


def transform_params(eps: float, abs_tol: float) -> tuple[float, float, float]:
    """(c, 1/log1p(eps), zero_offset) defining u for these rule parameters."""
    inv_w = 1.0 / np.log1p(eps)
    offset = 0.0 if abs_tol > 0 else max(_ZERO_OFFSET, 110.0 * inv_w)
    return abs_tol / eps, inv_w, offset


def log_transform(x: jax.Array, c: float, inv_w: float, offset: float, xp=jnp) -> jax.Array:
    """u(x), same shape and dtype as x (see the module docstring); xp=np computes it on the host."""
    a = xp.abs(x)
    if c > 0:
        mag = xp.log1p(a / c) * inv_w
    else:
        mag = xp.where(a > 0, offset + xp.log(xp.where(a > 0, a, 1.0)) * inv_w, 0.0)
    return xp.sign(x) * mag


def _fmix32(h: jax.Array) -> jax.Array:
    """MurmurHash3's 32-bit finalizer (uint32 -> uint32)."""
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
    h = h ^ (h >> 13)
    h = h * jnp.uint32(0xC2B2AE35)
    return h ^ (h >> 16)


@functools.partial(jax.jit, static_argnames=("c", "inv_w", "offset"))
def cell_hash(texels: jax.Array, label: jax.Array, inv_width: jax.Array, shift: jax.Array, *,
              c: float, inv_w: float, offset: float) -> tuple[jax.Array, jax.Array]:
    """Two uint32 (n,) hash words of each row's grid cell.

    texels: float32 (n, C); label: int32 (n,) cluster label (part of the cell);
    inv_width: float32 () 1 / cell width in u; shift: float32 (C,) grid offset in cells.
    """
    cells = jnp.floor(log_transform(texels, c, inv_w, offset) * inv_width + shift).astype(jnp.int32)
    words = jnp.concatenate([cells, label[:, None]], axis=1)
    words = jax.lax.bitcast_convert_type(words, jnp.uint32)

    def fold(seed):
        h = jnp.full(words.shape[:1], seed, jnp.uint32)
        for k in range(words.shape[1]):
            h = _fmix32((h ^ words[:, k]) * _GOLDEN + jnp.uint32(k))
        return h

    return fold(0x12345678), fold(0x9ABCDEF1)


def hash_rows(texels: np.ndarray, rows: np.ndarray | None, label: np.ndarray, width: float, shift: np.ndarray,
              eps: float, abs_tol: float, chunk: int = 1 << 18) -> np.ndarray:
    """uint64 (n,) cell hash of texels[rows] (all rows if None) for a grid of `width` (in u)
    offset by `shift` (C,); label int (N,) is indexed the same way.

    Gathers and runs the jitted kernel chunk by chunk (few compiled shapes, no full copy).
    """
    params = dict(zip(("c", "inv_w", "offset"), transform_params(eps, abs_tol)))
    n = len(texels) if rows is None else len(rows)
    out = np.empty(n, np.uint64)
    inv_width = jnp.float32(1.0 / width)
    shift = jnp.asarray(shift, jnp.float32)
    size = chunk if n > chunk // 4 else 1 << 14  # two compiled shapes only
    x = np.zeros((size, texels.shape[1]), np.float32)
    lab = np.zeros(size, np.int32)
    for s in range(0, n, size):
        m = min(size, n - s)
        sel = slice(s, s + m) if rows is None else rows[s:s + m]
        x[:m] = texels[sel]
        lab[:m] = label[sel]
        h1, h2 = cell_hash(jnp.asarray(x), jnp.asarray(lab), inv_width, shift, **params)
        out[s:s + m] = (np.asarray(h1, np.uint64)[:m] << np.uint64(32)) | np.asarray(h2, np.uint64)[:m]
    return out


def bucket_order(hashes: np.ndarray, rank: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions sorted by bucket, ties by rank, and a segment id per sorted position.

    hashes: uint64 (n,); rank: int (n,) a permutation of range(n) (the order inside a
    bucket). Returns order int64 (n,) (positions into hashes) and seg int32 (n,)
    nondecreasing, seg[i] == seg[i+1] only if both have the same full hash.
    """
    n = len(hashes)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int32)
    row_bits = max(1, int(n - 1).bit_length())
    low = np.uint64((1 << row_bits) - 1)
    packed = (hashes & ~low) | np.asarray(rank, np.uint64)
    packed.sort()
    by_rank = np.empty(n, np.int64)
    by_rank[rank] = np.arange(n)
    order = by_rank[(packed & low).astype(np.int64)]
    full = hashes[order]
    starts = np.empty(n, bool)
    starts[0] = True
    np.not_equal(full[1:], full[:-1], out=starts[1:])
    return order, (np.cumsum(starts) - 1).astype(np.int32)


def grid_shift(seed: int, pass_index: int, n_channels: int) -> np.ndarray:
    """float32 (C,) per-channel grid offsets in [0, 1), different for every pass."""
    return np.random.default_rng([seed, pass_index]).random(n_channels).astype(np.float32)
