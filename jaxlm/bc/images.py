"""HDR image files read for `jaxlm encode`: OpenEXR, Radiance .hdr (RGBE), PFM and .npy.

Every reader returns float32 (H, W, 3), row 0 at the top: an alpha channel is dropped, a
single channel is repeated into R, G and B. Malformed files are one JaxlmError naming the
file. Values are returned as stored (NaN, Inf and negatives included): encoding sanitizes.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from jaxlm.contracts.errors import JaxlmError

SUFFIXES = (".exr", ".hdr", ".pic", ".pfm", ".npy")


def _as_rgb(array: np.ndarray, what: str) -> np.ndarray:
    """(H, W), (H, W, 1|3|4) numeric → float32 (H, W, 3) (alpha dropped, gray repeated)."""
    a = np.asarray(array)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or a.shape[2] not in (1, 3, 4) or 0 in a.shape[:2]:
        raise JaxlmError(f"{what}: image must be (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), "
                         f"got {a.shape}")
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise JaxlmError(f"{what}: image dtype {a.dtype} is not numeric")
    a = a[..., :3] if a.shape[2] >= 3 else np.repeat(a, 3, axis=2)
    return np.ascontiguousarray(a, np.float32)


# ---------------------------------------------------------------- OpenEXR

def read_exr(path: Path) -> np.ndarray:
    """The RGB(A) or Y channels of an OpenEXR file's first part."""
    import OpenEXR

    try:
        with OpenEXR.File(str(path)) as f:
            channels = {name: np.asarray(c.pixels) for name, c in f.channels().items()}
    except Exception as e:   # OpenEXR raises RuntimeError / ValueError subclasses of its own
        raise JaxlmError(f"{path}: cannot read OpenEXR ({e})") from None
    for name in ("RGB", "RGBA"):
        if name in channels:
            return _as_rgb(channels[name], str(path))
    if all(c in channels for c in "RGB"):
        return _as_rgb(np.stack([channels[c] for c in "RGB"], -1), str(path))
    if "Y" in channels:
        return _as_rgb(channels["Y"], str(path))
    raise JaxlmError(f"{path}: OpenEXR file has no RGB or Y channels (has {sorted(channels)})")


# ---------------------------------------------------------------- Radiance RGBE

_RESOLUTION = re.compile(rb"^-Y (\d+) \+X (\d+)$")


def _hdr_header(data: bytes, path: Path) -> tuple[int, int, int]:
    """(height, width, offset of the pixel data) of a Radiance file; only -Y H +X W images."""
    if not (data.startswith(b"#?RADIANCE") or data.startswith(b"#?RGBE")):
        raise JaxlmError(f"{path}: not a Radiance .hdr file (no #?RADIANCE line)")
    end = data.find(b"\n\n")
    if end < 0:
        raise JaxlmError(f"{path}: Radiance header does not end")
    header = data[:end].split(b"\n")
    formats = [line for line in header if line.startswith(b"FORMAT=")]
    if formats and formats[-1].strip() != b"FORMAT=32-bit_rle_rgbe":
        raise JaxlmError(f"{path}: unsupported Radiance {formats[-1].decode(errors='replace')}")
    line_end = data.find(b"\n", end + 2)
    match = _RESOLUTION.match(data[end + 2:line_end if line_end >= 0 else None].strip())
    if not match:
        raise JaxlmError(f"{path}: Radiance resolution line must be '-Y H +X W'")
    height, width = int(match[1]), int(match[2])
    if height == 0 or width == 0:
        raise JaxlmError(f"{path}: Radiance image is {width}x{height}")
    return height, width, line_end + 1


def _rle_scanline(data: memoryview, pos: int, width: int, out: np.ndarray) -> int:
    """Decode one new-style RLE scanline (four channel planes) into out uint8 (width, 4)."""
    for channel in range(4):
        x = 0
        while x < width:
            count = data[pos]
            run = count > 128          # a run of one byte, else `count` literal bytes
            count -= 128 if run else 0
            if count == 0 or x + count > width:
                raise ValueError("bad run length")
            if run:
                out[x:x + count, channel] = data[pos + 1]
                pos += 2
            else:
                out[x:x + count, channel] = np.frombuffer(data[pos + 1:pos + 1 + count], np.uint8)
                pos += 1 + count
            x += count
    return pos


def _rgbe_pixels(data: bytes, offset: int, height: int, width: int) -> np.ndarray:
    """uint8 (H, W, 4) RGBE pixels, flat or new-style RLE per scanline."""
    view = memoryview(data)
    rgbe = np.empty((height, width, 4), np.uint8)
    pos = offset
    for y in range(height):
        head = bytes(view[pos:pos + 4])
        if 8 <= width < 32768 and head[:2] == b"\x02\x02" and (head[2] << 8 | head[3]) == width:
            pos = _rle_scanline(view, pos + 4, width, rgbe[y])
        else:   # flat: the rest of the file, uncompressed
            flat = np.frombuffer(view[pos:pos + 4 * width * (height - y)], np.uint8)
            rgbe[y:] = flat.reshape(height - y, width, 4)
            break
    return rgbe


def read_hdr(path: Path) -> np.ndarray:
    """A Radiance RGBE file (flat or RLE), decoded as stb_image does: c·2^(e−136), e=0 → 0."""
    data = path.read_bytes()
    height, width, offset = _hdr_header(data, path)
    try:
        rgbe = _rgbe_pixels(data, offset, height, width)
    except (ValueError, IndexError):
        raise JaxlmError(f"{path}: Radiance pixel data is truncated or malformed") from None
    exponent = rgbe[..., 3].astype(np.int32)
    scale = np.where(exponent > 0, np.ldexp(np.float32(1), exponent - 136), 0).astype(np.float32)
    return rgbe[..., :3].astype(np.float32) * scale[..., None]


# ---------------------------------------------------------------- PFM

def read_pfm(path: Path) -> np.ndarray:
    """A PFM file ('PF' colour or 'Pf' gray; the scale's sign gives the byte order)."""
    data = path.read_bytes()
    parts = data.split(maxsplit=4)
    if len(parts) < 4 or parts[0] not in (b"PF", b"Pf"):
        raise JaxlmError(f"{path}: not a PFM file (no PF/Pf header)")
    try:
        width, height, scale = int(parts[1]), int(parts[2]), float(parts[3])
    except ValueError:
        raise JaxlmError(f"{path}: malformed PFM header") from None
    channels = 3 if parts[0] == b"PF" else 1
    # The raster starts after the single whitespace byte that ends the scale field.
    start = data.index(parts[3], data.index(parts[2]) + len(parts[2])) + len(parts[3]) + 1
    count = width * height * channels
    if width <= 0 or height <= 0 or len(data) - start < 4 * count:
        raise JaxlmError(f"{path}: PFM raster is truncated ({width}x{height}x{channels})")
    dtype = "<f4" if scale < 0 else ">f4"
    raster = np.frombuffer(data, dtype, count, start).reshape(height, width, channels)
    return _as_rgb(raster[::-1], str(path))   # PFM rows run bottom to top


# ---------------------------------------------------------------- .npy

def read_npy(path: Path) -> np.ndarray:
    """A .npy array (H, W[, C]) of numbers (no pickles)."""
    try:
        array = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as e:
        raise JaxlmError(f"{path}: cannot read .npy ({e})") from None
    return _as_rgb(array, str(path))


_READERS = {".exr": read_exr, ".hdr": read_hdr, ".pic": read_hdr, ".pfm": read_pfm,
            ".npy": read_npy}


def read_image(path: str | os.PathLike) -> np.ndarray:
    """An HDR image file (by suffix, see SUFFIXES) as float32 (H, W, 3), row 0 at the top."""
    path = Path(path)
    reader = _READERS.get(path.suffix.lower())
    if reader is None:
        raise JaxlmError(f"{path}: unsupported image type {path.suffix!r} (use one of {SUFFIXES})")
    if not path.is_file():
        raise JaxlmError(f"{path}: no such file")
    return reader(path)
