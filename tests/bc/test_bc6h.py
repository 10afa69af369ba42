"""BC6H: bit-exact decoding against bcdec (imagecodecs), packing, encoder round-trip bounds."""

import imagecodecs
import numpy as np
import pytest

from jaxlm.bc import bc6h, layout
from jaxlm.bc.synthetic import lighting_image
from jaxlm.bc import image_to_blocks, log_error, rmsle
from jaxlm.contracts.errors import JaxlmError

RESERVED = (0b10011, 0b10111, 0b11011, 0b11111)


def bcdec(data: np.ndarray, signed: bool) -> np.ndarray:
    """imagecodecs' (bcdec) decoding of B blocks laid side by side: uint16 (B,16,3) bits."""
    b = len(data)
    img = imagecodecs.bcn_decode(data.tobytes(), -6 if signed else 6, shape=(4, 4 * b, 3))
    img = np.asarray(img)
    assert img.dtype == np.float16
    return img.reshape(4, b, 4, 3).swapaxes(0, 1).reshape(b, 16, 3).view(np.uint16)


def with_mode_bits(data: np.ndarray, value: int, nbits: int) -> np.ndarray:
    bits = layout.block_bits(data)
    bits[:, :nbits] = (value >> np.arange(nbits)) & 1
    return np.packbits(bits, axis=1, bitorder="little")


def every_mode(rng, per_mode: int) -> np.ndarray:
    """Random blocks with each of the 14 modes and the 4 reserved mode values."""
    out = []
    for mode in layout.MODES.values():
        out.append(with_mode_bits(rng.integers(0, 256, (per_mode, 16), np.uint8),
                                  mode.mode_value, mode.mode_bits))
    for value in RESERVED:
        out.append(with_mode_bits(rng.integers(0, 256, (per_mode, 16), np.uint8), value, 5))
    return np.concatenate(out)


def adversarial(rng) -> np.ndarray:
    """Per mode: header fields all ones / all zeros / alternating, extreme indices."""
    out = []
    for mode in layout.MODES.values():
        n = 64
        fields = np.zeros((n, 13), np.int64)
        pattern = rng.integers(0, 4, (n, 13))
        fields[pattern == 1] = -1                    # every bit set
        fields[pattern == 2] = 0x5555
        fields[pattern == 3] = 0xAAAA
        fields[:, 12] = rng.integers(0, 32, n)
        width = layout.index_layout(mode, fields[:, 12] if mode.regions == 2
                                    else np.zeros(n, np.int64))[1]
        choice = rng.integers(0, 3, (n, 16))
        indices = np.where(choice == 0, 0, np.where(choice == 1, (1 << width) - 1,
                                                    rng.integers(0, 16, (n, 16)) % (1 << width)))
        out.append(layout.pack(mode, fields, indices))
    return np.concatenate(out)


@pytest.mark.parametrize("signed", [False, True])
def test_decode_matches_bcdec_random_bytes(signed):
    data = np.random.default_rng(1).integers(0, 256, (30000, 16), np.uint8)
    np.testing.assert_array_equal(layout.decode_bits(data, signed), bcdec(data, signed))


@pytest.mark.parametrize("signed", [False, True])
def test_decode_matches_bcdec_every_mode_and_reserved(signed):
    data = every_mode(np.random.default_rng(2), 2000)
    modes = layout.block_modes(layout.block_bits(data))
    assert set(np.unique(modes)) == set(range(15))
    np.testing.assert_array_equal(layout.decode_bits(data, signed), bcdec(data, signed))
    assert not layout.decode_bits(data[modes == 0], signed).any()


@pytest.mark.parametrize("signed", [False, True])
def test_decode_matches_bcdec_adversarial(signed):
    data = adversarial(np.random.default_rng(3))
    np.testing.assert_array_equal(layout.decode_bits(data, signed), bcdec(data, signed))


def test_pack_then_read_fields_round_trip():
    rng = np.random.default_rng(4)
    for mode in layout.MODES.values():
        fields = np.zeros((50, 13), np.int64)
        for f, bit in zip(mode.header_fields, mode.header_bits):
            fields[:, f] |= rng.integers(0, 2, 50) << bit
        indices = rng.integers(0, 1 << mode.index_bits, (50, 16))
        partition = fields[:, 12] if mode.regions == 2 else np.zeros(50, np.int64)
        offset, width = layout.index_layout(mode, partition)
        indices %= 1 << width
        data = layout.pack(mode, fields, indices)
        bits = layout.block_bits(data)
        assert (layout.block_modes(bits) == mode.number).all()
        np.testing.assert_array_equal(layout.read_fields(mode, bits), fields)


@pytest.mark.parametrize("signed", [False, True])
def test_pack_mode11_agrees_with_generic_pack(signed):
    rng = np.random.default_rng(5)
    lo, hi = (-512, 512) if signed else (0, 1024)
    q0, q1 = rng.integers(lo, hi, (2, 500, 3))
    index = rng.integers(0, 16, (500, 16))
    index[:, 0] %= 8
    fields = np.zeros((500, 13), np.int64)
    fields[:, :3], fields[:, 3:6] = q0, q1
    np.testing.assert_array_equal(bc6h.pack_mode11(q0, q1, index),
                                  layout.pack(bc6h.MODE11, fields, index))


# ---------------------------------------------------------------- encoder

@pytest.fixture(scope="module")
def lighting_blocks():
    return image_to_blocks(lighting_image(64, 64, seed=7))


def encode_decode(blocks, **kw):
    data = bc6h.encode(blocks, chunk=256, **kw)
    return data, bc6h.decode(data, signed=kw.get("signed", False)).astype(np.float32)


@pytest.mark.parametrize("signed", [False, True])
def test_encoder_output_decodes_identically_in_bcdec(lighting_blocks, signed):
    blocks = lighting_blocks * (np.where(np.arange(3) == 1, -1, 1) if signed else 1)
    data, _ = encode_decode(blocks, signed=signed, metric="log")
    assert (layout.block_modes(layout.block_bits(data)) == 11).all()
    np.testing.assert_array_equal(layout.decode_bits(data, signed), bcdec(data, signed))


@pytest.mark.parametrize("value", [0.0, 6e-5, 1e-3, 0.3, 1.0, 7.7, 100.0, 1000.0, 65504.0])
def test_constant_blocks(value):
    block = np.full((1, 16, 3), value, np.float32) * np.array([1.0, 0.5, 0.25], np.float32)
    _, dec = encode_decode(block)
    log_err = np.abs(np.log2(1 + dec) - np.log2(1 + block))
    assert log_err.max() < 0.01
    big = block >= 0.01
    assert (np.abs(dec - block)[big] <= 0.02 * block[big]).all()
    if value in (0.0, 65504.0):
        assert dec[0, :, 0].tolist() == [value] * 16  # both ends exactly representable


def test_two_colour_block():
    a, b = np.array([0.02, 0.5, 3.0], np.float32), np.array([40.0, 10.0, 0.7], np.float32)
    pick = np.random.default_rng(0).integers(0, 2, 16).astype(bool)
    block = np.where(pick[:, None], a, b)[None]
    _, dec = encode_decode(block)
    assert (np.abs(dec - block) <= 0.03 * block).all()


def test_gradient_block():
    t = np.linspace(0, 1, 16, dtype=np.float32)[:, None]
    block = (np.array([1.0, 2.0, 0.5]) * (1 + 0.5 * t)).astype(np.float32)[None]
    _, dec = encode_decode(block)
    assert rmsle(dec, block) < 0.01


def test_extreme_values_are_replaced_and_counted():
    """One constant block per bad value (one region cannot hold three unrelated colours)."""
    values = [np.nan, np.inf, -np.inf, 1e6, -2.0, 65504.0, 6e-5]
    blocks = np.repeat(np.array(values, np.float32)[:, None, None], 16, 1).repeat(3, 2)
    with pytest.warns(RuntimeWarning, match=r"replaced 48 nan, 96 inf, 48 over_max, 96 negative value"):
        _, dec = encode_decode(blocks)
    np.testing.assert_array_equal(dec[:, 0, 0], [0, 65504, 0, 65504, 0, 65504, dec[6, 0, 0]])
    assert abs(dec[6, 0, 0] - 6e-5) < 1e-6


def test_signed_keeps_negatives_and_counts_no_negative():
    block = np.full((1, 16, 3), -0.5, np.float32)
    block[0, 0, 0] = -np.inf
    with pytest.warns(RuntimeWarning, match=r"replaced 1 inf value"):
        _, dec = encode_decode(block, signed=True)
    assert dec[0, 0, 0] == -65504
    np.testing.assert_allclose(dec[0, 1:], -0.5, rtol=0.02)


def test_sanitize_counts():
    x = np.array([np.nan, np.inf, -np.inf, 7e4, -1.0, 3.0], np.float32)
    clean, counts = bc6h.sanitize(x)
    assert counts == {"nan": 1, "inf": 2, "over_max": 1, "negative": 2}
    np.testing.assert_array_equal(clean, [0, 65504, 0, 65504, 0, 3.0])


def test_deterministic(lighting_blocks):
    a, _ = encode_decode(lighting_blocks)
    b, _ = encode_decode(lighting_blocks.copy())
    np.testing.assert_array_equal(a, b)


def test_stages_improve_quality(lighting_blocks):
    """LS + polish beats axis endpoints alone; the default optax refinement does no harm."""
    _, plain = encode_decode(lighting_blocks, iterations=0, polish_rounds=0, refine_steps=0)
    _, no_optax = encode_decode(lighting_blocks, refine_steps=0)
    _, default = encode_decode(lighting_blocks)
    e_plain, e_no_optax = rmsle(plain, lighting_blocks), rmsle(no_optax, lighting_blocks)
    assert e_no_optax < 0.97 * e_plain
    assert rmsle(default, lighting_blocks) <= 1.01 * e_no_optax
    assert rmsle(default, lighting_blocks) < 0.03


def test_bad_shapes():
    with pytest.raises(JaxlmError, match="shape"):
        bc6h.encode(np.zeros((4, 16, 4), np.float32))
    with pytest.raises(JaxlmError, match="metric"):
        bc6h.encode(np.zeros((4, 16, 3), np.float32), metric="l1")
    with pytest.raises(JaxlmError, match="blocks"):
        bc6h.decode(np.zeros(17, np.uint8))


BAKE_SIZE = 1024   # the monastery bake of the benchmark data (jaxlm.studies.data)


@pytest.mark.slow
@pytest.mark.parametrize("signed", [False, True])
def test_real_bake_blocks_decode_identically(signed):
    """Blocks of a real bake's maps (texels scattered by texel_xy), encoded and decoded."""
    from jaxlm.studies.data import missing_bake, monastery_bake

    if not monastery_bake(BAKE_SIZE).is_file():
        pytest.skip(missing_bake(BAKE_SIZE))
    with np.load(monastery_bake(BAKE_SIZE)) as z:
        texels, xy, (w, h) = z["texels"], z["texel_xy"], z["atlas_size"]
    first = 0 if signed else 6                     # hq.dir (signed) or hq.b0
    image = np.zeros((h, w, 3), np.float32)
    image[xy[:, 1], xy[:, 0]] = texels[:, first:first + 3]
    blocks = image_to_blocks(image[:h // 4 * 4, :w // 4 * 4])
    blocks = blocks[np.abs(blocks).max(axis=(1, 2)) > 0]
    data = bc6h.encode(blocks, signed=signed, metric="linear" if signed else "log")
    np.testing.assert_array_equal(layout.decode_bits(data, signed), bcdec(data, signed))
    if not signed:
        assert rmsle(bc6h.decode(data).astype(np.float32), blocks) < 0.05


@pytest.mark.parametrize("signed", [False, True])
def test_unpack_mode11_inverts_pack(signed):
    rng = np.random.default_rng(3)
    lo = -512 if signed else 0
    q0, q1 = rng.integers(lo, lo + 1024, (2, 50, 3)).astype(np.int32)
    index = rng.integers(0, 16, (50, 16)).astype(np.int32)
    index[:, 0] %= 8
    u0, u1, uindex = bc6h.unpack_mode11(bc6h.pack_mode11(q0, q1, index), signed=signed)
    np.testing.assert_array_equal(u0, q0)
    np.testing.assert_array_equal(u1, q1)
    np.testing.assert_array_equal(uindex, index)


def test_unpack_mode11_refuses_other_modes():
    data = layout.pack(layout.MODES[1], np.zeros((1, 13), np.int64), np.zeros((1, 16), np.int64))
    with pytest.raises(JaxlmError, match="not a mode-11"):
        bc6h.unpack_mode11(data)


def test_unit_weights_give_the_same_bytes(lighting_blocks):
    """weights all 1 is every texel counting the same: the unweighted encoder's bytes."""
    plain, _ = encode_decode(lighting_blocks[:64])
    ones, _ = encode_decode(lighting_blocks[:64], weights=np.ones((64, 16)))
    np.testing.assert_array_equal(plain, ones)


def test_weights_lower_the_weighted_error(lighting_blocks):
    """A heavily weighted texel per block is fitted better than without weights, and the
    weighted error falls."""
    blocks = lighting_blocks[:64]
    weights = np.ones((64, 16))
    weights[:, 5] = 1000.0
    _, plain = encode_decode(blocks)
    _, weighted = encode_decode(blocks, weights=weights)
    err = lambda d: (log_error(d, blocks) ** 2).sum(axis=2)  # noqa: E731  (B, 16)
    assert (err(weighted) * weights).sum() < 0.8 * (err(plain) * weights).sum()
    assert err(weighted)[:, 5].sum() < err(plain)[:, 5].sum()


@pytest.mark.parametrize("weights", [np.ones((4, 16)), -np.ones((64, 16)), np.full((64, 16), np.nan)])
def test_bad_weights(lighting_blocks, weights):
    with pytest.raises(JaxlmError, match="weights"):
        bc6h.encode(lighting_blocks[:64], weights=weights)
