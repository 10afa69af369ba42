"""jaxlm.blocks.shared: the blocks layout's geometry, and the layout end to end on small atlases."""

from __future__ import annotations

import numpy as np
import pytest

from jaxlm.blocks import shared
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.optimized import BLOCKS, indirection_shape, packed_pixels
from jaxlm.merging import criterion


def test_atlas_blocks_and_texel_blocks_number_pixels_alike():
    image = np.arange(8 * 12).reshape(8, 12, 1)          # value = y * 12 + x
    blocks = shared.atlas_blocks(image)
    assert blocks.shape == (6, 16, 1)
    y, x = np.divmod(np.arange(8 * 12), 12)
    block, position = shared.texel_blocks(np.stack([x, y], axis=1), 3)
    np.testing.assert_array_equal(blocks[block, position, 0], y * 12 + x)


def test_collapse_replaces_only_uniform_blocks_by_their_mean():
    rng = np.random.default_rng(0)
    blocks = rng.random((3, 16, 2)).astype(np.float32)
    means = blocks.mean(axis=1, dtype=np.float64)
    keys = shared.collapse_uniform(blocks, means, np.array([False, True, False])).reshape(3, 16, 2)
    np.testing.assert_array_equal(keys[[0, 2]], blocks[[0, 2]])
    np.testing.assert_array_equal(keys[1], np.tile(means[1].astype(np.float32), (16, 1)))


def test_packed_layout_sends_every_original_pixel_to_its_unique_blocks_copy():
    """Blocks 0 and 3 share, the others are their own: each original pixel's packed pixel
    through the per-block indirection holds the value of its (shared) block there."""
    unique = np.array([0, 1, 2, 0, 3, 4])
    cells, grid, indirection = shared.packed_layout(unique, (3, 2))
    assert indirection.shape == (2, 3, 2) and indirection.dtype == np.uint16
    assert len(cells) == 5 and grid[0] * grid[1] >= 5
    slots = np.arange(16 * 5)
    source = shared.packed_source(slots, cells, grid)            # a value per slot: its own id
    y, x = np.divmod(np.arange(8 * 12), 12)
    block, position = shared.texel_blocks(np.stack([x, y], axis=1), 3)
    px, py = packed_pixels(indirection, BLOCKS, x, y)
    np.testing.assert_array_equal(source[py, px], shared.slot_ids(unique, block, position))
    np.testing.assert_array_equal(shared.slot_pixels_of(shared.slot_ids(unique, block, position), cells),
                                  np.stack([px, py], axis=1))
    assert indirection_shape(BLOCKS, (10, 7)) == (2, 3) and indirection_shape("sorted", (10, 7)) == (7, 10)


def flat_and_noisy(seed: int = 0) -> Baked:
    """A full 32x16 atlas: the left half flat up to ±0.2 % noise (uniform blocks), the right
    half noise (no two blocks alike)."""
    rng = np.random.default_rng(seed)
    y, x = np.divmod(np.arange(32 * 16), 32)
    texels = np.where((x < 16)[:, None], 1 + 0.002 * rng.uniform(-1, 1, (512, 30)), rng.uniform(0.5, 2, (512, 30)))
    return Baked.from_arrays({"texels": texels.astype(np.float32),
                              "texel_xy": np.stack([x, y], axis=1).astype(np.int32),
                              "atlas_size": np.array([32, 16], np.int32)})


def test_blocks_layout_shares_uniform_blocks_keeps_the_rule_and_costs_two_bits_a_texel():
    from jaxlm.pipeline import block_packing, share_blocks

    baked = flat_and_noisy()
    merged, sharing = share_blocks(baked, eps=0.01, abs_tol=1e-3, seed=0, progress=False)
    assert sharing.stats["blocks"] == 32 and sharing.stats["uniform_blocks"] == 16
    assert sharing.stats["unique_blocks"] == sharing.stats["packed_blocks"] == 17   # the flat half shares one
    assert not criterion.validate(baked.texels, merged.group, 0.01, 1e-3, merged=merged.merged)
    packing = block_packing(merged, baked, sharing)
    assert packing.indirection.shape == (4, 8, 2)          # 4 bytes per 16 texels
    px, py = packed_pixels(packing.indirection, BLOCKS, baked.texel_xy[:, 0], baked.texel_xy[:, 1])
    np.testing.assert_array_equal(np.stack([px, py], axis=1), packing.remap_xy)
    # texels keep their neighbours: within a block, packed offsets equal original offsets
    np.testing.assert_array_equal(packing.remap_xy % 4, baked.texel_xy % 4)
    np.testing.assert_array_equal(packing.values[packing.source[py, px]], merged.merged[merged.group])


def test_a_block_whose_texels_break_the_rule_against_the_shared_mean_is_split_off():
    """Three flat blocks at 1.0, 1.0 and 1.019: the key merge may group all three (each within
    1 % of the mean 1.0063); texel by texel the 1.019 block must stand alone."""
    from jaxlm.pipeline import _split_violating

    texels = np.concatenate([np.full((16, 30), v, np.float32) for v in (1.0, 1.0, 1.019)])
    block = np.repeat(np.arange(3), 16)
    position = np.tile(np.arange(16), 3)
    unique, split = _split_violating(texels, np.zeros(3, np.int64), block, position, 0.01, 0.0)
    assert split == 1 and unique[0] == unique[1] != unique[2]
    group = criterion.compact(shared.slot_ids(unique, block, position))
    assert not criterion.validate(texels, group, 0.01, 0.0)


@pytest.mark.parametrize("size", [(30, 14), (32, 16)])
def test_blocks_output_verifies_and_a_tampered_block_indirection_is_found(size, tmp_path):
    from jaxlm.pipeline import optimize
    from jaxlm.verification import verify

    full = flat_and_noisy()
    keep = (full.texel_xy[:, 0] < size[0]) & (full.texel_xy[:, 1] < size[1])
    baked = Baked.from_arrays({"texels": full.texels[keep], "texel_xy": full.texel_xy[keep],
                               "atlas_size": np.array(size, np.int32)})
    out = optimize(baked, layout="blocks", progress=False)
    assert out.report["layout"] == BLOCKS and out.report["bytes"]["indirection"] == 4 * 8 * 4
    out.save(tmp_path / "out")
    assert verify(baked, tmp_path / "out") == []
    from jaxlm.contracts.dds import write_indirection

    tampered = out.indirection.copy()
    tampered[0, 0] = tampered[3, 7]
    write_indirection(tmp_path / "out" / "indirection.dds", tampered)
    assert any("sends" in p and "elsewhere than remap_xy" in p for p in verify(baked, tmp_path / "out"))


def test_reachable_pixels_are_texels_with_their_neighbours_and_tapped_pixels():
    tapped = np.zeros((10, 10), bool)
    tapped[7, 2] = True
    reach = shared.reachable_pixels(np.array([[5, 1], [9, 9]]), tapped, (10, 10), (12, 12))
    assert reach.shape == (12, 12) and reach.sum() == 9 + 4 + 1
    assert reach[0:3, 4:7].all() and reach[8:10, 8:10].all() and reach[7, 2] and not reach[10:].any()
    assert shared.reachable_pixels(np.array([[0, 0]]), None, (10, 10), (12, 12)).all()


def test_blocks_reading_disjoint_positions_share_a_packed_block():
    """Masks: a full block, two halves (rows 0-1 and 2-3) and a quarter inside the first half:
    the halves share one bin, the quarter needs another (first fit, largest first)."""
    full, top, bottom, corner = 0xFFFF, 0x00FF, 0xFF00, 0x0033
    bins = shared.overlay_bins(np.array([corner, top, full, bottom]))
    assert len(set(bins)) == 3 and bins[1] == bins[3] != bins[2] and bins[0] not in (bins[1], bins[2])


def test_tapped_pixels_are_the_runtime_taps_of_points_inside_the_uv_triangles():
    """A triangle's lightmap UVs: every pixel the bilinear taps of points sampled inside it
    read is tapped, and every tapped pixel lies within one pixel of the triangle."""
    from jaxlm.pipeline import tapped_pixels
    from jaxlm.rendering.taps import filter_taps

    uv = np.array([[0.21, 0.13], [0.64, 0.30], [0.33, 0.71]], np.float32)
    baked = Baked.from_arrays({"texels": np.ones((1, 30), np.float32), "texel_xy": np.array([[4, 4]], np.int32),
                               "atlas_size": np.array([16, 12], np.int32), "mesh_uv": uv,
                               "mesh_faces": np.array([[0, 1, 2]], np.int32),
                               "mesh_vertices": np.zeros((3, 3), np.float32),
                               "mesh_albedo": np.ones((1, 3), np.float32)})
    tapped = tapped_pixels(baked)
    rng = np.random.default_rng(6)
    a, b = rng.random((2, 20000, 1))
    a, b = np.where(a + b > 1, 1 - a, a), np.where(a + b > 1, 1 - b, b)
    points = (uv[0] + a * (uv[1] - uv[0]) + b * (uv[2] - uv[0])).astype(np.float32)
    x, y, _ = filter_taps(points, (16, 12), (16, 12))
    assert tapped[y, x].all()
    ty, tx = np.nonzero(tapped)
    corners = uv * [16, 12]
    assert (tx >= np.floor(corners[:, 0].min()) - 1).all() and (tx <= np.ceil(corners[:, 0].max()) + 1).all()
    assert tapped.sum() < tapped.size
