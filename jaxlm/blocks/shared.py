"""The blocks layout's geometry: whole 4x4 blocks of the original atlas, shared between blocks
that are alike, in a packed atlas addressed through one indirection entry per block.

The original atlas (W, H) rounded up to multiples of 4 is a grid of bw x bh blocks, block
b = by * bw + bx holding pixels (4 bx + t mod 4, 4 by + t // 4), t = 0..15 ("position" t).
A sharing gives each block a unique block u (int (B,)); unique block u sits in cell u of the
packed grid (block_cells: Z-order), so original pixel (x, y) of block b is read at packed
pixel 4 * cell[u_b] + (x mod 4, y mod 4): texels keep their neighbours inside a block.
Which blocks are alike (the merge rule on all 16 x 30 values) is jaxlm.pipeline's part: this
module only moves arrays.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from jaxlm.blocks.layout import atlas_image, block_cells
from jaxlm.blocks.partition import BLOCK
from jaxlm.contracts.optimized import BLOCK_SIDE


def atlas_blocks(image: np.ndarray) -> np.ndarray:
    """The 4x4 blocks of an atlas image (4 bh, 4 bw, C), any dtype -> (bh * bw, 16, C), block
    b = by * bw + bx, position t = 4 * (y mod 4) + x mod 4."""
    h, w, c = image.shape
    bh, bw = h // BLOCK_SIDE, w // BLOCK_SIDE
    return image.reshape(bh, BLOCK_SIDE, bw, BLOCK_SIDE, c).transpose(0, 2, 1, 3, 4).reshape(bh * bw, BLOCK, c)


def texel_blocks(texel_xy: np.ndarray, grid_width: int) -> tuple[np.ndarray, np.ndarray]:
    """(block int64 (N,), position int64 (N,)) of texels at pixels texel_xy int (N, 2) in an
    atlas of grid_width blocks per row (atlas_blocks' numbering)."""
    x, y = np.asarray(texel_xy, np.int64).T
    return (y // BLOCK_SIDE) * grid_width + x // BLOCK_SIDE, (y % BLOCK_SIDE) * BLOCK_SIDE + x % BLOCK_SIDE


def collapse_uniform(blocks: np.ndarray, means: np.ndarray, uniform: np.ndarray) -> np.ndarray:
    """Merge keys float32 (B, 16 * C): each block's 16 x C values (blocks float32 (B, 16, C)),
    a uniform block's (bool (B,)) replaced by its mean (means float (B, C)) at every position,
    so uniform blocks compare as flat ones."""
    keys = np.where(uniform[:, None, None], means[:, None, :].astype(np.float32), blocks)
    return np.ascontiguousarray(keys.reshape(len(blocks), -1), np.float32)


def slot_ids(unique: np.ndarray, block: np.ndarray, position: np.ndarray) -> np.ndarray:
    """int64: the packed slot 16 u + t of (block, position) pairs (int arrays) under a sharing
    `unique` int (B,) block -> unique block."""
    return np.asarray(unique, np.int64)[block] * BLOCK + position


def packed_layout(unique: np.ndarray, grid: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int], np.ndarray]:
    """Where the unique blocks go: (cells int64 (U, 2) of each unique block, the packed grid
    (gw, gh), indirection uint16 (bh, bw, 2): per original block its unique block's cell);
    unique int (B,) block -> unique block 0..U-1, grid (bw, bh) the original block grid."""
    n_unique = int(unique.max()) + 1
    cells, packed_grid = block_cells(n_unique)
    bw, bh = grid
    indirection = cells[np.asarray(unique, np.int64)].reshape(bh, bw, 2).astype(np.uint16)
    return cells, packed_grid, indirection


def packed_source(slot_rows: np.ndarray, cells: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """int64 (4 gh, 4 gw): per packed pixel the row of a value table; slot_rows int (16 U,)
    the row of slot 16 u + t, cells/grid of packed_layout (cells without a block repeat the
    last one)."""
    order = np.arange(len(slot_rows), dtype=np.int64)
    return atlas_image(np.asarray(slot_rows, np.int64)[:, None], order, cells, grid)[..., 0]


def slot_pixels_of(slots: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """int32 (P, 2): the packed pixel (x, y) of slots 16 u + t (int (P,))."""
    u, t = np.divmod(np.asarray(slots, np.int64), BLOCK)
    return (cells[u] * BLOCK_SIDE + np.stack([t % BLOCK_SIDE, t // BLOCK_SIDE], axis=1)).astype(np.int32)


def reachable_pixels(texel_xy: np.ndarray, tapped: np.ndarray | None, atlas_size, size) -> np.ndarray:
    """bool (H', W') over an atlas rounded up to size (W', H'): the pixels the runtime's
    bilinear taps can read, tapped bool (H, W) (from the mesh's UV triangles), and every texel
    and its 8 neighbours (a texel is read around its centre, and the taps clamp to the W x H
    atlas). Without the mesh (tapped None) every pixel counts as reachable."""
    width, height = (int(s) for s in size)
    if tapped is None:
        return np.ones((height, width), bool)
    w, h = (int(s) for s in atlas_size)
    texels = np.zeros((height, width), bool)
    texels[texel_xy[:, 1], texel_xy[:, 0]] = True
    reachable = ndimage.binary_dilation(texels, np.ones((3, 3), bool))
    reachable[:h, :w] |= tapped
    reachable[h:], reachable[:, w:] = False, False
    return reachable


def position_masks(reachable_blocks: np.ndarray) -> np.ndarray:
    """int64 (B,): bit t set where position t of a block is reachable (bool (B, 16))."""
    return (reachable_blocks.astype(np.int64) << np.arange(BLOCK, dtype=np.int64)).sum(axis=1)


def overlay_bins(masks: np.ndarray, window: int = 4096) -> np.ndarray:
    """Blocks whose reachable positions (masks int64 (U,), position_masks) are disjoint can
    live in one packed block: each reads only its own positions. First fit by decreasing
    number of positions, among the last `window` bins opened: bin int64 (U,), 0..bins-1."""
    order = np.lexsort((np.arange(len(masks)), -np.array([bin(int(m)).count("1") for m in masks])))
    return _first_fit(np.asarray(masks, np.int64)[order], order, window)


@numba.njit(cache=True)
def _first_fit(masks, order, window):
    full = (1 << BLOCK) - 1
    bins = np.zeros(len(masks), np.int64)
    where = np.empty(len(masks), np.int64)
    n_bins = 0
    for i in range(len(masks)):
        m = masks[i]
        chosen = -1
        for b in range(max(0, n_bins - window), n_bins):
            if bins[b] != full and (bins[b] & m) == 0:
                chosen = b
                break
        if chosen < 0:
            chosen = n_bins
            n_bins += 1
        bins[chosen] |= m
        where[order[i]] = chosen
    return where
