"""Mip chains: box-filtered in linear light, as Direct3D sizes them (each side halved,
rounded down, at least 1) down to 1×1; and edge-replicated padding to whole 4×4 blocks."""

from __future__ import annotations

import numpy as np


def level_sizes(height: int, width: int) -> list[tuple[int, int]]:
    """(height, width) of every level of a full chain, level 0 first, ending at 1×1."""
    sizes = [(height, width)]
    while sizes[-1] != (1, 1):
        h, w = sizes[-1]
        sizes.append((max(1, h // 2), max(1, w // 2)))
    return sizes


def _box_weights(source: int, target: int) -> np.ndarray:
    """float64 (target, source): each target texel's share of the source texels its
    footprint [i·s/t, (i+1)·s/t) covers, rows summing to 1 (an exact area filter; for an
    odd side the middle texel is split between two targets)."""
    edges = np.arange(target + 1) * (source / target)
    lo, hi = edges[:-1, None], edges[1:, None]
    texel = np.arange(source)[None]
    overlap = np.clip(np.minimum(hi, texel + 1) - np.maximum(lo, texel), 0.0, None)
    return overlap / overlap.sum(axis=1, keepdims=True)


def downsample(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """Area-average float (H, W, C) to float32 (height, width, C), in float64."""
    rows = _box_weights(image.shape[0], height)
    cols = _box_weights(image.shape[1], width)
    x = np.asarray(image, np.float64)
    return np.einsum("ih,hwc,jw->ijc", rows, x, cols, optimize=True).astype(np.float32)


def mip_chain(image: np.ndarray) -> list[np.ndarray]:
    """Every level of float32 (H, W, C), level 0 (the image itself) first, down to 1×1.

    Each level is filtered from the one above (2×2 boxes for even sides), in linear light.
    """
    levels = [np.asarray(image, np.float32)]
    for h, w in level_sizes(*image.shape[:2])[1:]:
        levels.append(downsample(levels[-1], h, w))
    return levels


def pad_to_blocks(image: np.ndarray) -> np.ndarray:
    """(H, W, C) → (⌈H/4⌉·4, ⌈W/4⌉·4, C), the new rows and columns repeating the last ones."""
    h, w = image.shape[:2]
    return np.pad(image, ((0, -h % 4), (0, -w % 4), (0, 0)), mode="edge")
