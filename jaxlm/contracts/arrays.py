"""Array helpers every stage shares: unit rows, and the nearest covered texel of a pixel."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from jaxlm.contracts.errors import JaxlmError


def unit_and_length(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectors v (..., 3) scaled to unit length, and their lengths (...,), in v's dtype.

    The one policy for degenerate rows: where the length is zero or not finite, both the
    unit vector and the length are zero (never NaN).
    """
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = np.isfinite(length) & (length > 0)
    unit = np.divide(v, length, out=np.zeros_like(v), where=ok)
    return unit, np.where(ok, length, 0)[..., 0]


def unit_or_zero(v: np.ndarray) -> np.ndarray:
    """Vectors v (..., 3) scaled to unit length; zero where the length is zero or not finite."""
    return unit_and_length(v)[0]


def texel_index(texel_xy: np.ndarray, size) -> np.ndarray:
    """int64 (H, W): the row of the texel at each pixel, -1 where none. texel_xy int (N, 2)
    pixel (x, y) inside size (W, H). Raises JaxlmError when two texels share a pixel."""
    width, height = (int(s) for s in size)
    index = np.full((height, width), -1, np.int64)
    index[texel_xy[:, 1], texel_xy[:, 0]] = np.arange(len(texel_xy))
    if int((index >= 0).sum()) != len(texel_xy):
        raise JaxlmError("texel_xy holds duplicate pixels; a pixel holds at most one texel")
    return index


def nearest_covered(empty: np.ndarray, distances: bool = False):
    """For every pixel of a bool (H, W) mask, the nearest pixel where `empty` is False (itself
    if covered), Euclidean (scipy's distance transform): (iy, ix) int64 (H, W) each, and with
    `distances` also float64 (H, W) distances first."""
    if distances:
        dist, (iy, ix) = ndimage.distance_transform_edt(empty, return_indices=True)
        return dist, (iy, ix)
    iy, ix = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
    return iy, ix


def fill_index(texel_xy: np.ndarray, size) -> np.ndarray:
    """int64 (H, W): for every pixel of an atlas of size (W, H), the texel row at it or, for
    an empty pixel, at the nearest covered one, so filtering at chart borders reads no black.
    Raises JaxlmError without texels or with two texels on one pixel."""
    if len(texel_xy) == 0:
        raise JaxlmError("no texels to fill the atlas from")
    index = texel_index(texel_xy, size)
    empty = index < 0
    if not empty.any():
        return index
    iy, ix = nearest_covered(empty)
    return index[iy, ix]
