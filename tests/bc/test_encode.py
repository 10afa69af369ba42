"""`jaxlm encode`: image readers, mip chains, the DDS with mips read back by imagecodecs, the CLI."""

import struct

import imagecodecs
import numpy as np
import pytest

from jaxlm.bc import bc6h, blocks_to_image, images, mips
from jaxlm.bc.encoding import encode, encode_image
from jaxlm.bc.mipped_dds import level_bytes, read_chain
from jaxlm.bc.synthetic import lighting_image
from jaxlm.contracts.dds import BC6H_SF16, BC6H_UF16
from jaxlm.contracts.errors import JaxlmError


# ---------------------------------------------------------------- writers for the test files

def write_pfm(path, image, little_endian=True):
    h, w = image.shape[:2]
    tag = b"PF" if image.ndim == 3 else b"Pf"
    raster = np.ascontiguousarray(image[::-1], "<f4" if little_endian else ">f4")
    path.write_bytes(tag + f"\n{w} {h}\n{-1.0 if little_endian else 1.0}\n".encode() + raster.tobytes())


def to_rgbe(image):
    """float (H, W, 3) → uint8 (H, W, 4) as Radiance stores it (mantissas c/256·2^(e−128))."""
    peak = image.max(axis=-1)
    mantissa, exponent = np.frexp(peak)
    scale = np.where(peak > 1e-32, mantissa * 256.0 / np.where(peak > 0, peak, 1), 0)
    rgb = np.floor(image * scale[..., None]).clip(0, 255)
    return np.concatenate([rgb, np.where(peak > 1e-32, exponent + 128, 0)[..., None]],
                          -1).astype(np.uint8)


def rle_plane(plane):
    """One channel of a scanline as Radiance RLE: runs of ≥ 3 equal bytes, else literals."""
    out, x = bytearray(), 0
    while x < len(plane):
        run = 1
        while x + run < len(plane) and run < 127 and plane[x + run] == plane[x]:
            run += 1
        if run >= 3:
            out += bytes([128 + run, plane[x]])
            x += run
        else:
            n = min(128, len(plane) - x)
            out += bytes([n]) + bytes(plane[x:x + n])
            x += n
    return bytes(out)


def write_hdr(path, image, rle):
    rgbe = to_rgbe(image)
    h, w = image.shape[:2]
    body = bytearray()
    for row in rgbe:
        if rle:
            body += bytes([2, 2, w >> 8, w & 255]) + b"".join(rle_plane(row[:, c]) for c in range(4))
        else:
            body += row.tobytes()
    path.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n" + f"-Y {h} +X {w}\n".encode() + body)
    return rgbe


# ---------------------------------------------------------------- readers

@pytest.fixture(scope="module")
def picture():
    rng = np.random.default_rng(5)
    image = rng.uniform(0, 50, (9, 13, 3)).astype(np.float32)
    image[2:5, 3:9] = [1.5, 0.25, 8.0]       # flat patches: RLE runs
    return image


def test_read_exr_pfm_npy(picture, tmp_path):
    import OpenEXR

    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"RGB": picture}) as f:
        f.write(str(tmp_path / "a.exr"))
    np.testing.assert_array_equal(images.read_image(tmp_path / "a.exr"), picture)
    for little in (True, False):
        write_pfm(tmp_path / "a.pfm", picture, little)
        np.testing.assert_array_equal(images.read_image(tmp_path / "a.pfm"), picture)
    write_pfm(tmp_path / "g.pfm", picture[..., 1])
    np.testing.assert_array_equal(images.read_image(tmp_path / "g.pfm"),
                                  np.repeat(picture[..., 1:2], 3, -1))
    rgba = np.concatenate([picture, np.ones_like(picture[..., :1])], -1)
    np.save(tmp_path / "a.npy", rgba.astype(np.float16))
    np.testing.assert_array_equal(images.read_image(tmp_path / "a.npy"),
                                  picture.astype(np.float16).astype(np.float32))


@pytest.mark.parametrize("rle", [False, True])
def test_read_hdr(picture, tmp_path, rle):
    rgbe = write_hdr(tmp_path / "a.hdr", picture, rle)
    got = images.read_image(tmp_path / "a.hdr")
    expected = rgbe[..., :3] * np.ldexp(1.0, rgbe[..., 3:].astype(int) - 136) * (rgbe[..., 3:] > 0)
    np.testing.assert_array_equal(got, expected.astype(np.float32))
    # 8-bit mantissas on the texel's shared exponent (its brightest channel's)
    assert np.all(np.abs(got - picture) <= picture.max(-1, keepdims=True) * 2 ** -7)


def test_read_errors(picture, tmp_path):
    write_hdr(tmp_path / "t.hdr", picture, rle=True)
    (tmp_path / "t.hdr").write_bytes((tmp_path / "t.hdr").read_bytes()[:-20])
    (tmp_path / "bad.pfm").write_bytes(b"PF\n4 4\n-1\n" + b"\0" * 10)
    (tmp_path / "bad.exr").write_bytes(b"not an exr")
    np.save(tmp_path / "bad.npy", np.zeros((4, 4, 2)))
    (tmp_path / "a.png").write_bytes(b"")
    for name, message in (("t.hdr", "truncated"), ("bad.pfm", "truncated"), ("bad.exr", "OpenEXR"),
                          ("bad.npy", r"\(H, W"), ("a.png", "unsupported"), ("none.exr", "no such")):
        with pytest.raises(JaxlmError, match=message):
            images.read_image(tmp_path / name)


# ---------------------------------------------------------------- mips

def test_mip_chain_box_filter():
    assert mips.level_sizes(5, 12) == [(5, 12), (2, 6), (1, 3), (1, 1)]
    image = np.random.default_rng(0).uniform(0, 10, (8, 6, 3)).astype(np.float32)
    chain = mips.mip_chain(image)
    assert [c.shape[:2] for c in chain] == [(8, 6), (4, 3), (2, 1), (1, 1)]
    np.testing.assert_allclose(chain[1], image.reshape(4, 2, 3, 2, 3).mean((1, 3)), rtol=1e-6)
    # Odd side (3 → 1): an area average; every level keeps the mean (linear light).
    np.testing.assert_allclose(chain[2][0, 0], chain[1][:2].mean((0, 1)), rtol=1e-6)
    for level in chain:
        np.testing.assert_allclose(level.mean((0, 1)), image.mean((0, 1)), rtol=1e-5)
    padded = mips.pad_to_blocks(image[:5, :6])
    assert padded.shape == (8, 8, 3)
    np.testing.assert_array_equal(padded[7, 7], image[4, 5])


# ---------------------------------------------------------------- encode + imagecodecs

def bcdec_level(payload, height, width, signed):
    """imagecodecs (bcdec) decoding of one level, cropped to its true size: float32 (h, w, 3)."""
    shape = ((height + 3) // 4 * 4, (width + 3) // 4 * 4, 3)
    image = imagecodecs.bcn_decode(payload.tobytes(), -6 if signed else 6, shape=shape)
    return np.asarray(image, np.float32)[:height, :width]


def test_encode_image_mips_decode_with_imagecodecs():
    image = lighting_image(19, 26, seed=1)
    encoded = encode_image(image, quality="fast")
    data = encoded.dds_bytes()
    fmt, width, height, levels = read_chain(data)
    assert (fmt, width, height) == (BC6H_UF16, 26, 19)
    assert struct.unpack_from("<I", data, 28)[0] == len(levels) == 5
    assert [lv.size for lv in levels] == [level_bytes(h, w) for h, w in mips.level_sizes(19, 26)]
    # imagecodecs' dds_decode overruns its buffer on sides that are not multiples of 4 (heap
    # corruption seen with 2026.3.6): every level goes through bcn_decode (bcdec) instead.
    top = bcdec_level(levels[0], 19, 26, False)
    rmsle = np.sqrt(np.mean((np.log2(1 + top) - np.log2(1 + image.astype(np.float64))) ** 2))
    assert encoded.rmsle == pytest.approx(rmsle, rel=1e-6) and rmsle < 0.05
    chain = mips.mip_chain(image)
    for level, payload, (h, w) in zip(chain, levels, mips.level_sizes(19, 26)):
        decoded = bcdec_level(payload, h, w, False)
        ours = blocks_to_image(bc6h.decode(payload).astype(np.float32), (h + 3) // 4 * 4,
                               (w + 3) // 4 * 4)[:h, :w]
        np.testing.assert_array_equal(decoded, ours)      # every mode written decodes alike
        err = np.sqrt(np.mean((np.log2(1 + decoded) - np.log2(1 + level.astype(np.float64))) ** 2))
        assert err < 0.1, (h, w, err)   # small levels of this high-contrast image, fast preset
    assert len(encode_image(image, quality="fast", mips=False).levels) == 1


def test_dds_with_mips_reads_in_imagecodecs():
    encoded = encode_image(lighting_image(20, 24, seed=6), quality="fast")
    data = encoded.dds_bytes()
    assert len(encoded.levels) == 5
    np.testing.assert_array_equal(imagecodecs.dds_decode(data).astype(np.float32),
                                  bcdec_level(encoded.levels[0], 20, 24, False))


def test_encode_bad_values_warned():
    image = lighting_image(8, 8, seed=2)
    image[0, 0] = np.nan
    image[1, 1, 0] = np.inf
    image[2, 2, 1] = -3.0
    with pytest.warns(RuntimeWarning, match="3 nan, 1 inf, 1 negative"):
        encoded = encode_image(image, quality="fast", mips=False)
    assert encoded.stats == {"nan": 3, "inf": 1, "over_max": 0, "negative": 1}
    with pytest.raises(JaxlmError, match="quality"):
        encode_image(image, quality="slowest")


@pytest.mark.slow
def test_encode_signed():
    signed = lighting_image(8, 8, seed=3) - 0.5
    enc = encode_image(signed, quality="fast", mips=False, format="sf16")
    assert enc.dxgi_format == BC6H_SF16 and enc.stats["negative"] == 0
    decoded = bcdec_level(enc.levels[0], 8, 8, True)
    assert (decoded < 0).any() and enc.rmsle < 0.05


def test_encode_file_and_cli(tmp_path, capsys):
    image = lighting_image(13, 20, seed=4)
    write_pfm(tmp_path / "in.pfm", image)
    result = encode(tmp_path / "in.pfm", tmp_path / "out.dds", quality="fast")
    fmt, width, height, levels = read_chain((tmp_path / "out.dds").read_bytes())
    assert (width, height, len(levels)) == (20, 13, 5)
    with pytest.raises(JaxlmError, match="overwrite the input"):
        encode(tmp_path / "in.pfm", tmp_path / "in.pfm")
    from jaxlm.cli import main

    assert main(["encode", str(tmp_path / "in.pfm"), "-o", str(tmp_path / "cli.dds"),
                 "--quality", "fast"]) == 0
    assert f"RMSLE {result.rmsle:.5f}" in capsys.readouterr().out
    assert (tmp_path / "cli.dds").read_bytes() == (tmp_path / "out.dds").read_bytes()
    (tmp_path / "bad.pfm").write_bytes(b"PF\n")
    assert main(["encode", str(tmp_path / "bad.pfm"), "-o", str(tmp_path / "b.dds")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "PFM" in err
    assert not (tmp_path / "b.dds").exists()
