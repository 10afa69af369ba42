"""Block-compressed textures and their DDS files (DX10 header).

The formats: BC6H_UF16 (95) for lighting, BC6H_SF16 (96) or BC7_UNORM (98) for directions.
One 2D texture, one mip level, no sRGB format ever (the data are not colours to be
gamma-decoded). Files are written atomically; reading decodes with imagecodecs (bcdec),
independent of jaxlm's own decoder.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field

import numpy as np

from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_path

BC6H_UF16, BC6H_SF16, BC7_UNORM = 95, 96, 98
FORMATS = (BC6H_UF16, BC6H_SF16, BC7_UNORM)
LIGHTING_FORMATS = (BC6H_UF16,)
DIRECTION_FORMATS = (BC6H_SF16, BC7_UNORM)
# How each kind of texture is stored: (kind, format) -> (scale, offset), stored = value·scale + offset.
STORED_AS = {("lighting", BC6H_UF16): (1.0, 0.0), ("direction", BC7_UNORM): (0.5, 0.5),
             ("direction", BC6H_SF16): (1.0, 0.0), ("direction", BC6H_UF16): (0.5, 0.5)}
HEADER_BYTES = 4 + 124 + 20  # magic, DDS_HEADER, DDS_HEADER_DXT10
_DDSD = 0x1 | 0x2 | 0x4 | 0x1000 | 0x80000     # CAPS, HEIGHT, WIDTH, PIXELFORMAT, LINEARSIZE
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


def dds_bytes(data: np.ndarray, width: int, height: int, dxgi_format: int) -> bytes:
    """The whole DDS file for block data uint8 (W/4·H/4·16,)."""
    if dxgi_format not in FORMATS:
        raise JaxlmError(f"DDS: unsupported DXGI format {dxgi_format} (allowed {FORMATS})")
    if width % 4 or height % 4 or width <= 0 or height <= 0:
        raise JaxlmError(f"DDS: size {width}×{height} is not a positive multiple of 4")
    data = np.ascontiguousarray(data, np.uint8).reshape(-1)
    expected = (width // 4) * (height // 4) * 16
    if data.size != expected:
        raise JaxlmError(f"DDS: {data.size} bytes of blocks, expected {expected} for "
                         f"{width}×{height}")
    pixel_format = struct.pack("<II4s5I", 32, _DDPF_FOURCC, b"DX10", 0, 0, 0, 0, 0)
    header = struct.pack("<7I44x", 124, _DDSD, height, width, expected, 0, 1)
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


def read_dds(data: bytes, kind: str, what: str = "DDS") -> EncodedTexture:
    """An EncodedTexture of `kind` from a DX10 DDS file's bytes, as write_dds wrote it.
    Raises JaxlmError naming `what` when the header, format or size does not fit."""
    fmt = dds_format(data)
    if (kind, fmt) not in STORED_AS:
        raise JaxlmError(f"{what}: DXGI format {fmt} is not one jaxlm stores {kind} maps in (DX10 header)")
    height, width = struct.unpack_from("<2I", data, 12)
    if width % 4 or height % 4 or len(data) != HEADER_BYTES + (width // 4) * (height // 4) * 16:
        raise JaxlmError(f"{what}: {len(data)} bytes do not hold a {width}x{height} BC texture")
    scale, offset = STORED_AS[kind, fmt]
    blocks = np.frombuffer(data, np.uint8, offset=HEADER_BYTES).copy()
    return EncodedTexture(blocks, fmt, width, height, kind, scale, offset)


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
