"""DDS files of a BC6H image with its mip chain and any size (DX10 header).

jaxlm.contracts.dds writes the single-level textures of `jaxlm optimize` (sides multiples
of 4). An image from `jaxlm encode` may have any size and a full mip chain: the header holds
the true width and height and the level count, and each level's payload is its
⌈W/4⌉·⌈H/4⌉ blocks (the last blocks padded), level 0 first, as Direct3D and imagecodecs
read them.
"""

from __future__ import annotations

import struct

import numpy as np

from jaxlm.bc.mips import level_sizes
from jaxlm.contracts.dds import FORMATS, HEADER_BYTES, dds_format
from jaxlm.contracts.errors import JaxlmError

_DDSD = 0x1 | 0x2 | 0x4 | 0x1000 | 0x80000     # CAPS, HEIGHT, WIDTH, PIXELFORMAT, LINEARSIZE
_DDSD_MIPMAPCOUNT = 0x20000
_DDPF_FOURCC = 0x4
_DDSCAPS_TEXTURE, _DDSCAPS_COMPLEX, _DDSCAPS_MIPMAP = 0x1000, 0x8, 0x400000
_DIMENSION_TEXTURE2D = 3


def level_bytes(height: int, width: int) -> int:
    """Payload bytes of one BC level of height×width texels (16 per started 4×4 block)."""
    return ((height + 3) // 4) * ((width + 3) // 4) * 16


def chain_bytes(levels: list[np.ndarray], width: int, height: int, dxgi_format: int) -> bytes:
    """The DDS file of BC payloads uint8 `levels` (level 0 first, each reshaped to 1-D) of
    a width×height image: either level 0 only or the full chain (level_sizes)."""
    if dxgi_format not in FORMATS:
        raise JaxlmError(f"DDS: unsupported DXGI format {dxgi_format} (allowed {FORMATS})")
    sizes = level_sizes(height, width)
    if len(levels) not in (1, len(sizes)):
        raise JaxlmError(f"DDS: {len(levels)} levels for a {width}x{height} image "
                         f"(1 or {len(sizes)})")
    payload = []
    for data, (h, w) in zip(levels, sizes):
        data = np.ascontiguousarray(data, np.uint8).reshape(-1)
        if data.size != level_bytes(h, w):
            raise JaxlmError(f"DDS: level {w}x{h} has {data.size} bytes, expected {level_bytes(h, w)}")
        payload.append(data.tobytes())
    count = len(levels)
    flags = _DDSD | (_DDSD_MIPMAPCOUNT if count > 1 else 0)
    caps = _DDSCAPS_TEXTURE | (_DDSCAPS_COMPLEX | _DDSCAPS_MIPMAP if count > 1 else 0)
    header = struct.pack("<7I44x", 124, flags, height, width, level_bytes(height, width), 0, count)
    header += struct.pack("<II4s5I", 32, _DDPF_FOURCC, b"DX10", 0, 0, 0, 0, 0)
    header += struct.pack("<5I", caps, 0, 0, 0, 0)
    dx10 = struct.pack("<5I", dxgi_format, _DIMENSION_TEXTURE2D, 0, 1, 0)
    return b"DDS " + header + dx10 + b"".join(payload)


def read_chain(data: bytes, what: str = "DDS") -> tuple[int, int, int, list[np.ndarray]]:
    """(DXGI format, width, height, level payloads uint8) of a file chain_bytes wrote."""
    fmt = dds_format(data)
    if fmt not in FORMATS:
        raise JaxlmError(f"{what}: DXGI format {fmt}, expected one of {FORMATS} (DX10 header)")
    height, width = struct.unpack_from("<2I", data, 12)
    count = max(1, struct.unpack_from("<I", data, 28)[0])
    sizes = level_sizes(height, width)[:count]
    ends = HEADER_BYTES + np.cumsum([0] + [level_bytes(h, w) for h, w in sizes])
    if len(sizes) != count or len(data) != ends[-1]:
        raise JaxlmError(f"{what}: {len(data)} bytes do not hold a {width}x{height} texture "
                         f"with {count} level(s)")
    levels = [np.frombuffer(data, np.uint8, e - s, s).copy() for s, e in zip(ends[:-1], ends[1:])]
    return fmt, width, height, levels
