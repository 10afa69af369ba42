"""Block-compressed textures, the indirection texture, and their DDS files (DX10 header).

The formats: BC6H_UF16 (95) for lighting, BC6H_SF16 (96) or BC7_UNORM (98) for directions,
R16G16_UINT (35) for the indirection (4 bytes per pixel, row-major, x then y). One 2D
texture, one mip level, no sRGB format ever (the data are not colours to be gamma-decoded).
One writer (`dds_bytes`) and one header parser (`dds_payload`) serve every format. Files are
written atomically; BC textures decode with imagecodecs (bcdec), independent of jaxlm's own
decoder.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field

import numpy as np

from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_path

BC6H_UF16, BC6H_SF16, BC7_UNORM, R16G16_UINT = 95, 96, 98, 35
FORMATS = (BC6H_UF16, BC6H_SF16, BC7_UNORM)   # the block-compressed maps
ALL_FORMATS = FORMATS + (R16G16_UINT,)
INDIRECTION_TEXEL_BYTES = 4                  # one R16G16_UINT pixel
LIGHTING_FORMATS = (BC6H_UF16,)
DIRECTION_FORMATS = (BC6H_SF16, BC7_UNORM)
# How each kind of texture is stored: (kind, format) -> (scale, offset), stored = value·scale + offset.
STORED_AS = {("lighting", BC6H_UF16): (1.0, 0.0), ("direction", BC7_UNORM): (0.5, 0.5),
             ("direction", BC6H_SF16): (1.0, 0.0), ("direction", BC6H_UF16): (0.5, 0.5)}
HEADER_BYTES = 4 + 124 + 20  # magic, DDS_HEADER, DDS_HEADER_DXT10
_DDSD = 0x1 | 0x2 | 0x4 | 0x1000              # CAPS, HEIGHT, WIDTH, PIXELFORMAT
_DDSD_PITCH, _DDSD_LINEARSIZE = 0x8, 0x80000
_DDPF_FOURCC = 0x4
_DDSCAPS_TEXTURE = 0x1000
_DIMENSION_TEXTURE2D = 3


@dataclass
class EncodedTexture:
    """A block-compressed texture.

    data: uint8 (H/4·W/4·16,); dxgi_format: one of FORMATS; width, height: texels (multiples
    of 4); kind: "lighting" or "direction"; scale, offset: stored = value·scale + offset
    (decoding undoes it); stats: counts of values replaced before encoding (jaxlm.bc).
    """

    data: np.ndarray
    dxgi_format: int
    width: int
    height: int
    kind: str
    scale: float = 1.0
    offset: float = 0.0
    stats: dict = field(default_factory=dict)


def payload_bytes(width: int, height: int, dxgi_format: int) -> int:
    """Bytes of a width×height image in `dxgi_format` (ALL_FORMATS); JaxlmError for another
    format or a size a BC format cannot hold (not a positive multiple of 4)."""
    if dxgi_format not in ALL_FORMATS:
        raise JaxlmError(f"DDS: unsupported DXGI format {dxgi_format} (allowed {ALL_FORMATS})")
    if width <= 0 or height <= 0:
        raise JaxlmError(f"DDS: size {width}×{height} is not positive")
    if dxgi_format == R16G16_UINT:
        return width * height * INDIRECTION_TEXEL_BYTES
    if width % 4 or height % 4:
        raise JaxlmError(f"DDS: size {width}×{height} is not a positive multiple of 4")
    return (width // 4) * (height // 4) * 16


def dds_bytes(data: np.ndarray, width: int, height: int, dxgi_format: int) -> bytes:
    """The whole DDS file for payload `data` (uint8, reshaped to 1-D): BC blocks
    (W/4·H/4·16 bytes) or R16G16_UINT pixels (W·H·4 bytes, little-endian)."""
    expected = payload_bytes(width, height, dxgi_format)
    data = np.ascontiguousarray(data, np.uint8).reshape(-1)
    if data.size != expected:
        raise JaxlmError(f"DDS: {data.size} payload bytes, expected {expected} for "
                         f"{width}×{height} in DXGI format {dxgi_format}")
    if dxgi_format == R16G16_UINT:
        flags, pitch = _DDSD | _DDSD_PITCH, width * INDIRECTION_TEXEL_BYTES
    else:
        flags, pitch = _DDSD | _DDSD_LINEARSIZE, expected
    pixel_format = struct.pack("<II4s5I", 32, _DDPF_FOURCC, b"DX10", 0, 0, 0, 0, 0)
    header = struct.pack("<7I44x", 124, flags, height, width, pitch, 0, 1)
    header += pixel_format + struct.pack("<5I", _DDSCAPS_TEXTURE, 0, 0, 0, 0)
    dx10 = struct.pack("<5I", dxgi_format, _DIMENSION_TEXTURE2D, 0, 1, 0)
    return b"DDS " + header + dx10 + data.tobytes()


def write_dds(path: str | os.PathLike, encoded: EncodedTexture) -> None:
    """Write an EncodedTexture as a DDS file, atomically."""
    blob = dds_bytes(encoded.data, encoded.width, encoded.height, encoded.dxgi_format)
    with atomic_path(path) as tmp:
        tmp.write_bytes(blob)


def dds_format(data: bytes) -> int | None:
    """DXGI format of a DX10 DDS file's bytes, None when the header is not DX10."""
    if len(data) < HEADER_BYTES or data[:4] != b"DDS " or data[84:88] != b"DX10":
        return None
    return struct.unpack_from("<I", data, 128)[0]


def dds_payload(data: bytes, formats: tuple[int, ...], what: str = "DDS") -> tuple[int, int, int, np.ndarray]:
    """(format, width, height, payload uint8 copy) of a DX10 DDS file's bytes whose format is
    one of `formats`. Raises JaxlmError naming `what` when the header, format or size does not fit."""
    fmt = dds_format(data)
    if fmt not in formats:
        raise JaxlmError(f"{what}: DXGI format {fmt}, expected one of {formats} (DX10 header)")
    height, width = struct.unpack_from("<2I", data, 12)
    try:
        expected = payload_bytes(width, height, fmt)
    except JaxlmError as e:
        raise JaxlmError(f"{what}: {e}") from None
    if len(data) != HEADER_BYTES + expected:
        raise JaxlmError(f"{what}: {len(data)} bytes do not hold a {width}x{height} texture of DXGI format {fmt}")
    return fmt, width, height, np.frombuffer(data, np.uint8, offset=HEADER_BYTES).copy()


def read_dds(data: bytes, kind: str, what: str = "DDS") -> EncodedTexture:
    """An EncodedTexture of `kind` from a DX10 DDS file's bytes, as write_dds wrote it.
    Raises JaxlmError naming `what` when the header, format or size does not fit."""
    formats = tuple(f for (k, f) in STORED_AS if k == kind)
    fmt, width, height, blocks = dds_payload(data, formats, what)
    scale, offset = STORED_AS[kind, fmt]
    return EncodedTexture(blocks, fmt, width, height, kind, scale, offset)


def indirection_bytes(indirection: np.ndarray) -> bytes:
    """The DDS file (R16G16_UINT) of an indirection uint16 (H, W, 2): per pixel (x, y)."""
    height, width = indirection.shape[:2]
    return dds_bytes(np.ascontiguousarray(indirection, "<u2").view(np.uint8), width, height, R16G16_UINT)


def write_indirection(path: str | os.PathLike, indirection: np.ndarray) -> None:
    """Write an indirection uint16 (H, W, 2) as an R16G16_UINT DDS file, atomically."""
    blob = indirection_bytes(indirection)
    with atomic_path(path) as tmp:
        tmp.write_bytes(blob)


def read_indirection(data: bytes, what: str = "indirection.dds") -> np.ndarray:
    """An R16G16_UINT DX10 DDS file's bytes as uint16 (H, W, 2); JaxlmError naming `what`."""
    _, width, height, payload = dds_payload(data, (R16G16_UINT,), what)
    return payload.view("<u2").astype(np.uint16).reshape(height, width, 2)


def decode_dds(data: bytes, what: str = "DDS") -> np.ndarray:
    """A DX10 DDS file's bytes, decoded by imagecodecs: float32 (H, W, 3) in value space
    (BC7 unorm x·0.5+0.5 mapped back to x). Raises JaxlmError naming `what` when the bytes
    are not a DX10 DDS of one of FORMATS or do not decode."""
    import imagecodecs

    fmt = dds_format(data)
    if fmt not in FORMATS:
        raise JaxlmError(f"{what}: DXGI format {fmt}, expected one of {FORMATS} (DX10 header)")
    try:
        image = imagecodecs.dds_decode(data)
    except Exception as e:  # imagecodecs raises its own DdsError and ValueError types
        raise JaxlmError(f"{what}: cannot decode DDS ({e})") from None
    if image.ndim == 2:
        image = image[..., None]
    rgb = image[..., :3]
    if fmt == BC7_UNORM:
        return rgb.astype(np.float32) / np.float32(255) * 2 - 1
    return rgb.astype(np.float32)
