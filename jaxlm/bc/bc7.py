"""BC7 (UNORM, never sRGB) for data in [0, 1]: etcpak's bc7enc encoder, bcdec's decoder.

Used for direction maps stored as x·0.5+0.5. Input is quantized to 8 bits (BC7 is an 8-bit
format); alpha is set to 255 so the encoder spends no bits on it.
"""

from __future__ import annotations

import etcpak
import imagecodecs
import numpy as np

from jaxlm.contracts.errors import JaxlmError


def _params() -> "etcpak.BC7CompressBlockParams":
    params = etcpak.BC7CompressBlockParams()
    params.init_linear_weights()  # data, not colour: every channel counts the same
    return params


def encode(image: np.ndarray) -> np.ndarray:
    """float (H,W,3) in [0,1] (clipped), H and W multiples of 4 → uint8 (H/4·W/4·16,)."""
    h, w = image.shape[:2]
    if h % 4 or w % 4 or image.ndim != 3 or image.shape[2] != 3:
        raise JaxlmError(f"BC7 encode: need (H, W, 3) with H, W multiples of 4, got {image.shape}")
    rgba = np.full((h, w, 4), 255, np.uint8)
    rgba[..., :3] = np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.frombuffer(etcpak.compress_bc7(rgba.tobytes(), w, h, _params()), np.uint8).copy()


def decode(data: np.ndarray, height: int, width: int) -> np.ndarray:
    """BC7 blocks → float32 (H,W,3) in [0,1]."""
    rgba = np.asarray(imagecodecs.bcn_decode(np.asarray(data, np.uint8).tobytes(), 7,
                                             shape=(height, width, 4)))
    return rgba[..., :3].astype(np.float32) / 255.0
