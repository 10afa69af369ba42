"""Rendered images as PNG: a file written atomically, or bytes to embed."""

from __future__ import annotations

import io
import os

import numpy as np

from jaxlm.contracts.files import atomic_path


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write uint8 (H, W, 3) as PNG, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(png_bytes(image))


def png_bytes(image: np.ndarray) -> bytes:
    """uint8 (H, W, 3) encoded as PNG bytes (for embedding)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    return buffer.getvalue()
