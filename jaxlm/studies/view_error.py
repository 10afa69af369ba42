"""Per-pixel differences between two renders of a bake's lighting: in log2 space, in 8-bit
levels after tone mapping, and relative; and an image of where they lie.

Lighting arrays are float (P, 3) linear RGB, one row per hit pixel of a jaxlm.rendering View.
"""

from __future__ import annotations

import numpy as np

from jaxlm.rendering import View, tonemap

REL_FLOOR = 1e-6     # relative differences count denominators below this as this: no 0/0 when unlit
VISIBLE_LEVELS = 2   # a pixel differing by more than this many 8-bit levels counts as visible


def log_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """float64 (P,): max over RGB of |log2(a+1) − log2(b+1)| for float (P, 3) lighting."""
    return np.abs(np.log2(np.maximum(a, 0).astype(np.float64) + 1)
                  - np.log2(np.maximum(b, 0).astype(np.float64) + 1)).max(axis=1)


def level_difference(a: np.ndarray, b: np.ndarray, exposure: float) -> np.ndarray:
    """int (P,): the largest 8-bit difference over RGB between lighting a and b (float (P, 3))
    tone-mapped with the same exposure: what a viewer of the renders sees."""
    return np.abs(tonemap(a, exposure).astype(np.int16) - tonemap(b, exposure)).max(axis=1)


def relative_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """float64 (P,): max over RGB of |a − b| / max(|b|, REL_FLOOR): the error a viewer sees
    once exposure (or adaptation) brings the region up, dark or bright alike."""
    a, b = a.astype(np.float64), b.astype(np.float64)
    return (np.abs(a - b) / np.maximum(np.abs(b), REL_FLOOR)).max(axis=1)


def error_image(view: View, error: np.ndarray, vmax: float) -> np.ndarray:
    """float (H, W) image of per-pixel `error` (P,) over the hit pixels, NaN on misses,
    clipped to vmax (for imshow with a colormap)."""
    image = np.full(view.texel.shape, np.nan)
    image[view.hit] = np.minimum(error, vmax)
    return image
