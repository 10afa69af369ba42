"""A bake's maps as 4×4 BC blocks, and the real BC6H error of a block order (the benchmarks
of jaxlm.bc and jaxlm.blocks, and notebooks/accuracy_vs_time)."""

from __future__ import annotations

import numpy as np

from jaxlm import bc
from jaxlm.bc.synthetic import lighting_image
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import LIGHTING, texture_columns


def atlas_blocks(baked: Baked, columns: slice) -> np.ndarray:
    """float32 (B, 16, 3): the fully covered 4×4 blocks of one 3-column map of a bake, its
    texels scattered into the atlas by texel_xy."""
    (w, h), xy = baked.atlas_size, baked.texel_xy
    image = np.zeros((h, w, 3), np.float32)
    covered = np.zeros((h, w, 1), np.float32)
    image[xy[:, 1], xy[:, 0]] = baked.texels[:, columns]
    covered[xy[:, 1], xy[:, 0]] = 1
    h4, w4 = h // 4 * 4, w // 4 * 4
    blocks = bc.image_to_blocks(image[:h4, :w4])
    full = bc.image_to_blocks(covered[:h4, :w4]).min(axis=(1, 2)) > 0
    return blocks[full]


def lighting_blocks(baked: Baked | None, n: int, seed: int) -> tuple[np.ndarray, str]:
    """n float32 (16, 3) blocks of lighting, drawn with `seed`, and where they come from: the
    covered non-black blocks of the bake's eight lighting maps pooled, or (baked None)
    jaxlm.bc.synthetic's lighting image."""
    rng = np.random.default_rng(seed)
    if baked is not None:
        pool = np.concatenate([atlas_blocks(baked, texture_columns(t)) for t in LIGHTING])
        pool = pool[pool.max(axis=(1, 2)) > 0]   # all-black blocks are trivially exact
        source = f"{baked.source} (8 lighting maps, {len(pool)} covered non-black blocks)"
    else:
        side = int(np.ceil(np.sqrt(n))) * 4
        pool = bc.image_to_blocks(lighting_image(side, side, seed=seed))
        source = f"synthetic lighting {side}x{side}"
    return pool[rng.choice(len(pool), size=n, replace=len(pool) < n)], source


def lighting_rmsle(merged: np.ndarray, texels: np.ndarray, group: np.ndarray, order: np.ndarray) -> float:
    """Mean RMSLE over the eight lighting maps of the texels float32 (N, 30) once their merged
    texels float32 (M, 30) (group int (N,)) are placed in blocks by `order` (jaxlm.blocks
    order, padded) and BC6H-encoded and decoded."""
    from jaxlm.pipeline import block_layout, texture_errors

    source, pixel, _ = block_layout(order, len(merged))
    xy = pixel[group]
    errors = []
    for name in LIGHTING:
        columns = texture_columns(name)
        decoded = bc.decode_texture(bc.encode_texture(merged[:, columns][source]))
        errors.append(texture_errors(decoded[xy[:, 1], xy[:, 0]], texels[:, columns], False)["rmsle"])
    return float(np.mean(errors))
