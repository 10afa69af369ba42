"""Block compression of lightmap textures: BC6H (own JAX encoder, own decoder) and BC7.

- lighting maps: BC6H UF16 (DXGI 95), scored in log2(1+x) (RMSLE);
- direction maps (components in [-1, 1]): `DIRECTION_FORMATS` lists the options measured by
  benchmarks/bc6h.py; `DEFAULT_DIRECTION_FORMAT` is the one that measured best.

Blocks are 4×4 texels in row-major block order, texels row-major inside a block, as DDS and
the GPU lay them out.
"""

from __future__ import annotations

import numpy as np

from jaxlm.bc import bc6h, bc7
from jaxlm.contracts.dds import BC6H_SF16, BC6H_UF16, BC7_UNORM, STORED_AS, EncodedTexture
from jaxlm.contracts.errors import JaxlmError

KINDS = ("lighting", "direction")
# name → DXGI format of the direction-map options; STORED_AS gives each one's remap.
DIRECTION_FORMATS = {"bc7": BC7_UNORM, "sf16": BC6H_SF16, "uf16": BC6H_UF16}
DEFAULT_DIRECTION_FORMAT = "bc7"


def image_to_blocks(image: np.ndarray) -> np.ndarray:
    """(H,W,C) with H, W multiples of 4 → (H/4·W/4, 16, C), blocks row-major (a view if possible)."""
    h, w = image.shape[:2]
    if h % 4 or w % 4:
        raise JaxlmError(f"image sides must be multiples of 4, got {h}×{w}")
    c = image.shape[2]
    return image.reshape(h // 4, 4, w // 4, 4, c).swapaxes(1, 2).reshape(-1, 16, c)


def blocks_to_image(blocks: np.ndarray, height: int, width: int) -> np.ndarray:
    """Inverse of image_to_blocks: (H/4·W/4, 16, C) → (H, W, C)."""
    c = blocks.shape[-1]
    return blocks.reshape(height // 4, width // 4, 4, 4, c).swapaxes(1, 2).reshape(height, width, c)


def log_error(decoded: np.ndarray, original: np.ndarray) -> np.ndarray:
    """Per-element log2(1+|x|) difference (signed values keep their sign), float64."""
    f = lambda x: np.sign(x) * np.log2(1.0 + np.abs(np.asarray(x, np.float64)))  # noqa: E731
    return f(decoded) - f(original)


def rmsle(decoded: np.ndarray, original: np.ndarray) -> float:
    """Root mean squared error in log2(1+x) space, accumulated in float64."""
    return float(np.sqrt(np.mean(log_error(decoded, original) ** 2)))


def encode_texture(image: np.ndarray, kind: str = "lighting", *,
                   direction_format: str = DEFAULT_DIRECTION_FORMAT,
                   **bc6h_options) -> EncodedTexture:
    """Block-compress one (H,W,3) float32 texture; H, W multiples of 4.

    kind "lighting" → BC6H UF16; "direction" → `direction_format` (see DIRECTION_FORMATS).
    bc6h_options go to bc6h.encode (refine_steps, iterations, ...). Replaced values (NaN,
    Inf, out of range) are counted in .stats and warned about.
    """
    image = np.asarray(image, np.float32)
    if image.ndim != 3 or image.shape[2] != 3:
        raise JaxlmError(f"encode_texture: image must be (H, W, 3), got {image.shape}")
    if kind not in KINDS:
        raise JaxlmError(f"encode_texture: kind must be one of {KINDS}, got {kind!r}")
    h, w = image.shape[:2]
    if kind == "lighting":
        fmt, metric = BC6H_UF16, "log"
    else:
        if direction_format not in DIRECTION_FORMATS:
            raise JaxlmError(f"encode_texture: direction_format must be one of "
                             f"{tuple(DIRECTION_FORMATS)}, got {direction_format!r}")
        fmt, metric = DIRECTION_FORMATS[direction_format], "linear"
    scale, offset = STORED_AS[kind, fmt]
    signed = fmt == BC6H_SF16
    # Directions are signed before any remap; lighting is unsigned.
    clean, stats = bc6h.sanitize(image, signed=kind == "direction")
    bc6h.warn_counts(stats, f"encode_texture({kind})")
    stored = clean * scale + offset
    if fmt == BC7_UNORM:
        data = bc7.encode(stored)
    else:
        data = bc6h.encode(image_to_blocks(stored), signed=signed, metric=metric,
                           **bc6h_options).reshape(-1)
    return EncodedTexture(data, fmt, w, h, kind, scale, offset, stats)


def decode_texture(encoded: EncodedTexture) -> np.ndarray:
    """EncodedTexture → float32 (H,W,3) in the original value space (undoes any remap)."""
    h, w = encoded.height, encoded.width
    if encoded.dxgi_format == BC7_UNORM:
        stored = bc7.decode(encoded.data, h, w)
    elif encoded.dxgi_format in (BC6H_UF16, BC6H_SF16):
        blocks = bc6h.decode(encoded.data, signed=encoded.dxgi_format == BC6H_SF16)
        stored = blocks_to_image(blocks.astype(np.float32), h, w)
    else:
        raise JaxlmError(f"decode_texture: unsupported DXGI format {encoded.dxgi_format}")
    return (stored - np.float32(encoded.offset)) / np.float32(encoded.scale)
