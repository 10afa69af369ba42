"""Texel-to-block assignment: which 16 merged texels share each 4x4 BC block, and where.

`assign(merged, method="optimized", pixels=...)` runs
  1. surrogate.error_space: texels to log2(x+1) space (the space RMSLE scores),
  2. a start: of two candidates, the one of lower surrogate cost:
     - "tree": principal components, then recursive median splits to 16-texel leaves (groups
       texels by value, across charts and shadow edges);
     - "zorder" (when `pixels` is given): the texels in Morton order of a pixel of theirs in
       the baked atlas, so runs of 16 are spatial patches as in the identity layout (smooth
       2D gradients make near-linear 4x4 patches that the value tree cuts into slabs),
  3. refine: balanced two-line Lloyd on pairs of blocks, under the line-residual surrogate,
and `method="sorted"` keeps the merged texels in their given order (the unoptimized
baseline). Both return the padded slot order; layout places the blocks in the atlas.

No step draws random numbers: the assignment is a deterministic function of `merged`.

The blocks layout (`jaxlm optimize --layout blocks`) keeps the baked atlas's own 4x4 blocks
instead; its geometry (which blocks a tap reads, sharing, the per-block indirection) is
jaxlm.blocks.shared.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from jaxlm.blocks.layout import atlas_image, block_cells, remap_pixels, slot_pixels, zorder
from jaxlm.blocks.partition import BLOCK, N_COMPONENTS, median_split_order, pad_order, principal_components
from jaxlm.blocks.refine import PassStats, refine
from jaxlm.blocks.surrogate import error_space, total_cost
from jaxlm.contracts.errors import JaxlmError

METHODS = ("optimized", "sorted")

__all__ = ["Assignment", "METHODS", "assign", "atlas_image", "block_cells", "remap_pixels",
           "slot_pixels", "error_space", "total_cost"]


@dataclass
class Assignment:
    """A block assignment.

    order: int64 (16*B,) slot -> merged texel index; slot 16b+t is texel t (row-major) of
    block b. Every index in range(M) occurs; the last block's missing slots repeat its first
    texel. stats: surrogate cost and seconds per step; passes: per refinement pass.
    """

    order: np.ndarray
    stats: dict = field(default_factory=dict)
    passes: list[PassStats] = field(default_factory=list)


def assign(merged: np.ndarray, *, method: str = "optimized", pixels: np.ndarray | None = None,
           n_components: int = N_COMPONENTS, passes=None, progress: bool = True) -> Assignment:
    """Partition merged texels float32 (M, 30) into 16-texel blocks (see module doc).

    pixels: optional int (M, 2), a baked-atlas pixel (x, y) of each merged texel (e.g. its
    first member's), for the "zorder" start. passes: refinement passes, default
    refine.passes_for(number of full blocks). n_components: principal components the tree
    splits in (see partition.N_COMPONENTS).
    """
    if method not in METHODS:
        raise JaxlmError(f"unknown block method {method!r}; expected one of {', '.join(METHODS)}")
    m = len(merged)
    t0 = time.perf_counter()
    features = error_space(merged)
    stats = {"error_space_s": time.perf_counter() - t0}
    if method == "sorted":
        order = pad_order(np.arange(m, dtype=np.int64))
        stats["surrogate_sorted"] = total_cost(features, order)
        return Assignment(order, stats)
    t = time.perf_counter()
    z = principal_components(features, n_components)
    order = pad_order(median_split_order(z, progress=progress))
    del z
    stats["partition_s"] = time.perf_counter() - t
    stats["surrogate_tree"] = stats["surrogate_partition"] = total_cost(features, order)
    stats["start"] = "tree"
    if pixels is not None:
        t = time.perf_counter()
        spatial = pad_order(zorder(np.asarray(pixels)))
        stats["surrogate_zorder"] = total_cost(features, spatial)
        stats["zorder_s"] = time.perf_counter() - t
        if stats["surrogate_zorder"] < stats["surrogate_tree"]:
            order, stats["start"], stats["surrogate_partition"] = spatial, "zorder", stats["surrogate_zorder"]
    t = time.perf_counter()
    order, pass_stats = refine(features, order, m // BLOCK, passes=passes, progress=progress)
    stats["refine_s"] = time.perf_counter() - t
    stats["surrogate_refined"] = total_cost(features, order)
    return Assignment(order, stats, pass_stats)
