"""jaxlm.bc.texel_refine: the runtime's reads, per-pixel weights and log-mean targets, the
weighted loss being the per-read error, refinement never making a block worse, determinism."""

import numpy as np
import pytest

from jaxlm.bc import bc6h, decode_texture, encode_texture, image_to_blocks, texel_refine
from jaxlm.bc.synthetic import lighting_image
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import BLOCKS, build_indirection


def test_pixel_weights_count_texels():
    remap = np.array([[0, 0], [0, 0], [3, 1], [0, 0]])
    w = texel_refine.pixel_weights(remap, (4, 2))
    assert w.shape == (2, 4) and w.dtype == np.float32
    assert w[0, 0] == 3 and w[1, 3] == 1 and w.sum() == 4


def test_runtime_reads_follow_the_indirection():
    """Every readable original pixel reads its texel (the nearest for padding) at the packed
    pixel the indirection gives; per-block indirections add the position in the block."""
    texel_xy = np.array([[0, 0], [2, 0], [3, 3]])
    remap_xy = np.array([[1, 1], [0, 1], [1, 0]])
    readable = np.zeros((4, 4), bool)
    readable[0, :3] = True          # (0,0) (1,0) (2,0): texel, padding (nearest: a tie), texel
    readable[3, 3] = True
    ind = build_indirection(remap_xy, texel_xy, (4, 4))
    reads = texel_refine.runtime_reads(texel_xy, readable, (2, 2), ind)
    assert reads.rows[[0, 2, 3]].tolist() == [0, 1, 2]
    assert reads.pixel.tolist() == [2 * y + x for x, y in ind[[0, 0, 0, 3], [0, 1, 2, 3]]]
    assert reads.weight.tolist() == [1, texel_refine.PADDING_WEIGHT, 1, 1]
    assert texel_refine.read_weights(reads).sum() == 3 + texel_refine.PADDING_WEIGHT
    block = np.zeros((1, 1, 2), np.uint16)
    block[0, 0] = (1, 0)   # the one original block lives at packed block (1, 0)
    reads = texel_refine.runtime_reads(texel_xy, readable, (8, 4), block, BLOCKS)
    assert reads.pixel.tolist() == [4, 5, 6, 3 * 8 + 7]
    with pytest.raises(JaxlmError, match="outside"):
        texel_refine.runtime_reads(texel_xy, readable, (4, 4), block, BLOCKS)


def test_identity_reads_are_the_pixels_themselves():
    texel_xy = np.array([[1, 1]])
    readable = np.ones((4, 4), bool)
    reads = texel_refine.runtime_reads(texel_xy, readable, (4, 4))
    assert reads.pixel.tolist() == list(range(16)) and (reads.rows == 0).all()


def random_layout(seed=0, size=32, n=3000):
    """A packed atlas size² with n reads of values that vary around each pixel's mean (merged
    groups of different sizes), some pixels unread."""
    rng = np.random.default_rng(seed)
    base = lighting_image(size, size, seed=seed).reshape(-1, 3)
    pixel = np.minimum(rng.geometric(0.004, n) - 1, size * size - 1)   # a few pixels read often
    values = base[pixel] * rng.uniform(0.98, 1.02, (n, 3)).astype(np.float32)
    reads = texel_refine.Reads(np.arange(n), pixel.astype(np.int64), (size, size))
    return reads, values, base.reshape(size, size, 3)


def per_read_loss(encoded, reads, values):
    """Σ over reads Σ_c (m(decoded at its pixel) − m(value))², float64: the runtime's error."""
    decoded = decode_texture(encoded).reshape(-1, 3)[reads.pixel]
    return float(((texel_refine.log_value(decoded) - texel_refine.log_value(values)) ** 2).sum())


def test_weighted_loss_is_the_per_read_error():
    """Σ_p w_p (m(d_p) − ȳ_p)² + const equals the error summed over every read, for any encoding:
    the difference of two encodings' losses is the same either way."""
    reads, values, image = random_layout()
    weights = texel_refine.read_weights(reads)
    target = texel_refine.pixel_targets(values, reads, image)
    a = encode_texture(target, "lighting", iterations=1, polish_rounds=0, refine_steps=0)
    b = encode_texture(image, "lighting", iterations=1, polish_rounds=0, refine_steps=0)
    by_pixel = texel_refine.weighted_loss(a, target, weights) - texel_refine.weighted_loss(b, target, weights)
    by_read = per_read_loss(a, reads, values) - per_read_loss(b, reads, values)
    assert abs(by_pixel - by_read) <= 1e-4 * abs(by_read)   # float32 targets


def block_losses(encoded, target, weights):
    """The weighted loss of each 4x4 block, float64 (B,), from the decoded texture."""
    diff = texel_refine.log_value(decode_texture(encoded)) - texel_refine.log_value(target)
    per_pixel = np.asarray(weights, np.float64) * (diff * diff).sum(axis=2)
    return image_to_blocks(per_pixel[..., None])[..., 0].sum(axis=1)


def test_block_losses_sum_to_the_weighted_loss():
    reads, values, image = random_layout(seed=3)
    weights = texel_refine.read_weights(reads)
    target = texel_refine.pixel_targets(values, reads, image)
    encoded = encode_texture(target, "lighting", iterations=1, polish_rounds=0, refine_steps=0)
    per_block = texel_refine.block_losses(encoded.data, target, weights)
    np.testing.assert_allclose(per_block, block_losses(encoded, target, weights), rtol=1e-12)
    assert texel_refine.weighted_loss(encoded, target, weights) == pytest.approx(per_block.sum(), rel=1e-12)


def test_all_modes_beat_mode_11_alone():
    """With shadow edges inside blocks (two-region modes hold them; mode 11 cannot), the
    weighted all-mode encoder's loss is well below the weighted JAX mode-11 encoder's, and it
    is no worse in most blocks (its own mode-11 search differs: a few blocks lose a little)."""
    reads, values, image = random_layout(seed=4)
    edge = np.zeros((32, 32, 1), np.float32) + 1.0
    edge[:, 1::4] = edge[:, 2::4] = 0.05                  # a dark band through every block
    image = image * edge
    values = values * edge.reshape(-1, 1)[reads.pixel]
    weights = texel_refine.read_weights(reads)
    target = texel_refine.pixel_targets(values, reads, image)
    alone = texel_refine.encode_read(image, values, reads, all_modes=False)
    both = texel_refine.encode_read(image, values, reads)
    before, after = block_losses(alone, target, weights), block_losses(both, target, weights)
    assert np.mean(after <= before) >= 0.7   # 47 of 64 blocks measured
    assert after.sum() < 0.8 * before.sum()   # 0.71 measured
    modes = bc6h.layout.block_modes(bc6h.layout.block_bits(both.data.reshape(-1, 16)))
    assert np.any(modes != 11) and np.any(after < before)


def test_refine_never_makes_a_block_worse_and_helps():
    reads, values, image = random_layout(seed=1)
    weights = texel_refine.read_weights(reads)
    target = texel_refine.pixel_targets(values, reads, image)
    start = encode_texture(image, "lighting", iterations=1, polish_rounds=0, refine_steps=0)
    refined = texel_refine.refine(start, target, weights, steps=8, polish_rounds=1, chunk=64)
    before, after = block_losses(start, target, weights), block_losses(refined, target, weights)
    assert np.all(after <= before * (1 + 1e-6) + 1e-12)
    assert after.sum() < 0.9 * before.sum()
    assert np.all(bc6h.layout.block_modes(bc6h.layout.block_bits(refined.data.reshape(-1, 16))) == 11)


def test_encode_read_is_deterministic_and_beats_the_unweighted_encode():
    reads, values, image = random_layout(seed=2)
    a = texel_refine.encode_read(image, values, reads, steps=8, polish_rounds=1)   # compiled above
    b = texel_refine.encode_read(image.copy(), values.copy(), reads, steps=8, polish_rounds=1)
    np.testing.assert_array_equal(a.data, b.data)
    unrefined = texel_refine.encode_read(image, values, reads, steps=0, polish_rounds=0)
    assert per_read_loss(a, reads, values) <= per_read_loss(unrefined, reads, values)
    plain = encode_texture(image, "lighting", iterations=1, polish_rounds=0, refine_steps=0)
    assert per_read_loss(a, reads, values) < 0.9 * per_read_loss(plain, reads, values)


def test_pixel_targets_are_the_log_mean():
    reads = texel_refine.Reads(np.arange(3), np.array([0, 0, 2]), (2, 2))
    values = np.array([[0.0, 1.0, 3.0], [3.0, 1.0, 15.0], [2.0, 2.0, 2.0]], np.float32)
    unread = np.full((2, 2, 3), 7.0, np.float32)
    target = texel_refine.pixel_targets(values, reads, unread).reshape(-1, 3)
    np.testing.assert_allclose(target[0], [1.0, 1.0, 7.0], rtol=1e-6)   # 2^((0+2)/2)-1, ..., 2^((2+4)/2)-1
    np.testing.assert_allclose(target[2], [2.0, 2.0, 2.0])
    assert (target[[1, 3]] == 7.0).all()


def test_refine_refuses_what_it_cannot_refine():
    image = lighting_image(8, 8, seed=0)
    weights = np.ones((8, 8), np.float32)
    direction = encode_texture(image * 0 + 0.5, "direction")
    with pytest.raises(JaxlmError, match="UF16 lighting"):
        texel_refine.refine(direction, image, weights)
    lighting = encode_texture(image, "lighting", iterations=1, polish_rounds=0, refine_steps=0)
    with pytest.raises(JaxlmError, match="do not match"):
        texel_refine.refine(lighting, image[:4], weights)
    with pytest.raises(JaxlmError, match="≥ 0"):
        texel_refine.refine(lighting, image, weights, steps=-1)
    with pytest.raises(JaxlmError, match="weights"):
        texel_refine.refine(lighting, image, -weights)
