"""kmeans++ pre-clustering of texels in the rule's log space (jitted, chunked, sharded by rows).

Features are u(x) of grid.log_transform in natural-log units (inv_w = 1), centred on the
subsample mean so that float32 sums and ||c||^2 - 2 z.c distances stay well conditioned.
Seeding (kmeans++) and Lloyd iterations run on a seeded subsample; one chunked pass then
labels every texel. Guards: no 0/0 (counts clamp at 1), empty clusters are re-seeded at the
points farthest from their centres, inputs are finite (checked by the callers' loaders).
Clusters above `max_size` are split along their widest feature.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxlm.merging import devices, grid

SUBSAMPLE = 1 << 16


def feature_params(eps: float, abs_tol: float) -> dict:
    """Static parameters of the feature transform (u in natural-log units)."""
    c, _, offset = grid.transform_params(eps, abs_tol)
    return dict(c=c, inv_w=1.0, offset=offset * np.log1p(eps))


@functools.partial(jax.jit, static_argnames=("k",))
def kmeanspp(z: jax.Array, key: jax.Array, k: int) -> jax.Array:
    """float32 (k, C) kmeans++ seeds drawn from z float32 (S, C) (vectorized D^2 sampling)."""
    first = z[jax.random.randint(key, (), 0, z.shape[0])]
    d2 = jnp.sum((z - first) ** 2, axis=1)
    centers = jnp.zeros((k, z.shape[1]), z.dtype).at[0].set(first)

    def step(i, state):
        centers, d2 = state
        total = jnp.sum(d2)
        u = jax.random.uniform(jax.random.fold_in(key, i)) * total
        # All points equal to chosen centres (total 0): any point will do, no 0/0.
        idx = jnp.where(total > 0, jnp.searchsorted(jnp.cumsum(d2), u, side="right"), i)
        c = z[jnp.clip(idx, 0, z.shape[0] - 1)]
        return centers.at[i].set(c), jnp.minimum(d2, jnp.sum((z - c) ** 2, axis=1))

    return jax.lax.fori_loop(1, k, step, (centers, d2))[0]


def _nearest(z: jax.Array, centers: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(label int32 (n,), squared distance float32 (n,)) of the nearest centre."""
    d = jnp.sum(centers ** 2, axis=1)[None, :] - 2.0 * z @ centers.T
    label = jnp.argmin(d, axis=1).astype(jnp.int32)
    dist = jnp.maximum(jnp.take_along_axis(d, label[:, None], 1)[:, 0] + jnp.sum(z ** 2, axis=1), 0.0)
    return label, dist


@functools.partial(jax.jit, static_argnames=("iters",))
def lloyd(z: jax.Array, centers: jax.Array, iters: int) -> jax.Array:
    """float32 (k, C) centres after `iters` Lloyd steps on z (S, C); empty clusters re-seeded."""
    k = centers.shape[0]

    def step(_, centers):
        label, dist = _nearest(z, centers)
        count = jax.ops.segment_sum(jnp.ones_like(dist), label, k)
        sums = jax.ops.segment_sum(z, label, k)
        new = sums / jnp.maximum(count, 1.0)[:, None]
        # The j-th empty cluster takes the j-th farthest point.
        empty = count == 0
        far = jax.lax.top_k(dist, k)[1]
        rank = jnp.cumsum(empty) - 1
        return jnp.where(empty[:, None], z[far[jnp.clip(rank, 0, k - 1)]], new)

    return jax.lax.fori_loop(0, iters, step, centers)


def _assign_chunk(x, centre, centers, *, c, inv_w, offset):
    z = grid.log_transform(x, c, inv_w, offset) - centre
    return _nearest(z, centers)[0]


@functools.lru_cache(maxsize=None)
def _sharded_assign(c: float, inv_w: float, offset: float):
    """(_assign_chunk jitted over devices.mesh() with rows split and labels replicated, the mesh)."""
    mesh = devices.mesh()
    fn = jax.jit(functools.partial(_assign_chunk, c=c, inv_w=inv_w, offset=offset),
                 in_shardings=(devices.by_rows(mesh), devices.replicated(mesh), devices.replicated(mesh)),
                 out_shardings=devices.replicated(mesh))
    return fn, mesh


def fit(texels: np.ndarray, k: int, *, eps: float, abs_tol: float, seed: int, iters: int = 10):
    """(centre float32 (C,), centers float32 (k, C)) fitted on a seeded subsample of texels."""
    params = feature_params(eps, abs_tol)
    rng = np.random.default_rng(seed)
    n = len(texels)
    if n > SUBSAMPLE:
        sub = texels[np.sort(rng.choice(n, SUBSAMPLE, replace=False))]
    else:  # all rows, repeated cyclically up to a power of two: few compiled shapes
        sub = texels[np.arange(1 << max(8, int(n - 1).bit_length())) % n]
    z = grid.log_transform(jnp.asarray(sub), **params)
    centre = jnp.mean(z, axis=0)
    z = z - centre
    k = max(1, min(k, n))
    centers = lloyd(z, kmeanspp(z, jax.random.key(seed), k), iters)
    return np.asarray(centre), np.asarray(centers)


def assign(texels: np.ndarray, centre: np.ndarray, centers: np.ndarray, *, eps: float, abs_tol: float,
           chunk: int = 1 << 17) -> np.ndarray:
    """int32 (N,) nearest-centre label of every texel, chunk by chunk, rows sharded over devices
    (those of all processes with jax.distributed; every process gets all labels).

    A chunk's temporaries hold chunk x k distances: 2**17 rows keep them near 70 MB at
    k = 134 (12 M texels), and measured faster than 2**19 on monastery_3500 (4.9 s vs 6.0 s).
    """
    fn, mesh = _sharded_assign(**feature_params(eps, abs_tol))
    n_dev = mesh.size
    centre = devices.put(np.asarray(centre), devices.replicated(mesh))
    centers = devices.put(np.asarray(centers), devices.replicated(mesh))
    size = max(n_dev, min(chunk, len(texels)))
    size += -size % n_dev
    out = np.empty(len(texels), np.int32)
    for s in range(0, len(texels), size):
        x = texels[s:s + size]
        m = len(x)
        if m < size:
            x = np.concatenate([x, np.zeros((size - m, x.shape[1]), x.dtype)])
        out[s:s + m] = np.asarray(fn(devices.put(x, devices.by_rows(mesh)), centre, centers))[:m]
    return out


def cap_sizes(texels: np.ndarray, label: np.ndarray, max_size: int, *, eps: float, abs_tol: float) -> np.ndarray:
    """int32 (N,) labels where every cluster above max_size is cut into equal runs along its widest feature."""
    counts = np.bincount(label)
    big = np.flatnonzero(counts > max_size)
    if not len(big):
        return label
    params = feature_params(eps, abs_tol)
    order = np.argsort(label, kind="stable")
    starts = np.r_[0, np.cumsum(counts)]
    label = label.copy()
    next_label = len(counts)
    for b in big:
        rows = order[starts[b]:starts[b + 1]]
        # The widest feature from an evenly spaced sample, then u of that one column only
        # (millions of rows: a full float64 feature matrix would be gigabytes).
        sample = rows[::max(1, len(rows) // SUBSAMPLE)]
        widest = int(np.argmax(grid.log_transform(texels[sample].astype(np.float64), **params, xp=np)
                               .var(axis=0)))
        rows = rows[np.argsort(grid.log_transform(texels[rows, widest].astype(np.float64), **params, xp=np),
                               kind="stable")]
        pieces = -(-len(rows) // max_size)
        piece = np.arange(len(rows)) * pieces // len(rows)
        label[rows[piece > 0]] = next_label + piece[piece > 0] - 1
        next_label += pieces - 1
    return label


def cluster(texels: np.ndarray, *, k: int, max_size: int, eps: float, abs_tol: float, seed: int) -> np.ndarray:
    """int32 (N,) cluster label per texel: kmeans++ with k centres, then sizes capped at max_size."""
    if len(texels) == 0:
        return np.zeros(0, np.int32)
    centre, centers = fit(texels, k, eps=eps, abs_tol=abs_tol, seed=seed)
    label = assign(texels, centre, centers, eps=eps, abs_tol=abs_tol)
    return cap_sizes(texels, label, max_size, eps=eps, abs_tol=abs_tol)
