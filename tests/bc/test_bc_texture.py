"""Texture API (blocks ↔ image, encode/decode_texture) and DDS files read back by imagecodecs."""

import imagecodecs
import numpy as np
import pytest

from jaxlm import bc
from jaxlm.contracts import dds
from jaxlm.bc.synthetic import direction_image, lighting_image
from jaxlm.contracts.errors import JaxlmError


def test_image_blocks_round_trip_and_order():
    image = np.arange(8 * 12 * 2, dtype=np.float32).reshape(8, 12, 2)
    blocks = bc.image_to_blocks(image)
    assert blocks.shape == (6, 16, 2)
    np.testing.assert_array_equal(blocks[1, 4], image[1, 4])      # block (0,1), texel row 1 col 0
    np.testing.assert_array_equal(blocks[3, 5], image[5, 1])      # block (1,0), texel (1,1)
    np.testing.assert_array_equal(bc.blocks_to_image(blocks, 8, 12), image)
    with pytest.raises(JaxlmError, match="multiples of 4"):
        bc.image_to_blocks(np.zeros((6, 8, 3)))


def test_rmsle():
    a = np.array([0.0, 1.0, 3.0])
    assert bc.rmsle(a, a) == 0.0
    assert bc.rmsle(np.array([1.0]), np.array([0.0])) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def images():
    return lighting_image(32, 48, seed=3), direction_image(32, 48, seed=4)


def test_lighting_texture(images, tmp_path):
    light, _ = images
    enc = bc.encode_texture(light, "lighting")
    assert enc.dxgi_format == bc.BC6H_UF16 and enc.data.shape == (8 * 12 * 16,)
    dec = bc.decode_texture(enc)
    assert dec.shape == light.shape and bc.rmsle(dec, light) < 0.03
    path = tmp_path / "hq_b0.dds"
    dds.write_dds(path, enc)
    back = np.asarray(imagecodecs.dds_decode(path.read_bytes()))
    np.testing.assert_array_equal(back.astype(np.float32), dec)


@pytest.mark.parametrize("fmt", list(bc.DIRECTION_FORMATS))
def test_direction_texture_each_format(images, fmt, tmp_path):
    _, direction = images
    enc = bc.encode_texture(direction, "direction", direction_format=fmt)
    assert enc.dxgi_format == bc.DIRECTION_FORMATS[fmt]
    dec = bc.decode_texture(enc)
    assert np.sqrt(np.mean((dec - direction) ** 2)) < 0.05  # decoding undid the remap
    path = tmp_path / "hq_dir.dds"
    dds.write_dds(path, enc)
    blob = path.read_bytes()
    assert blob[:4] == b"DDS " and blob[84:88] == b"DX10"
    assert int.from_bytes(blob[128:132], "little") == enc.dxgi_format
    back = np.asarray(imagecodecs.dds_decode(blob))
    stored = back[..., :3].astype(np.float32) / (255.0 if back.dtype == np.uint8 else 1.0)
    np.testing.assert_allclose((stored - enc.offset) / enc.scale, dec, rtol=0, atol=1e-6)


def test_texture_stats_count_bad_values():
    image = np.ones((4, 4, 3), np.float32)
    image[0, 0] = [np.nan, -1.0, np.inf]
    with pytest.warns(RuntimeWarning, match="encode_texture"):
        enc = bc.encode_texture(image)
    assert enc.stats == {"nan": 1, "inf": 1, "over_max": 0, "negative": 1}
    assert np.isfinite(bc.decode_texture(enc)).all()


def test_bad_arguments():
    with pytest.raises(JaxlmError, match="kind"):
        bc.encode_texture(np.zeros((4, 4, 3)), "normals")
    with pytest.raises(JaxlmError, match="direction_format"):
        bc.encode_texture(np.zeros((4, 4, 3)), "direction", direction_format="bc5")
    with pytest.raises(JaxlmError, match=r"\(H, W, 3\)"):
        bc.encode_texture(np.zeros((4, 4)))


def test_dds_rejects_bad_input_and_writes_nothing(tmp_path):
    enc = bc.EncodedTexture(np.zeros(32, np.uint8), bc.BC6H_UF16, 8, 8, "lighting")
    path = tmp_path / "x.dds"
    with pytest.raises(JaxlmError, match="expected 64"):
        dds.write_dds(path, enc)
    enc.data, enc.dxgi_format = np.zeros(64, np.uint8), 91   # BC7_UNORM_SRGB: never for data
    with pytest.raises(JaxlmError, match="unsupported DXGI format 91"):
        dds.write_dds(path, enc)
    assert list(tmp_path.iterdir()) == []
