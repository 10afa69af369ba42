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


# ----------------------------------------------------------------------------- as the runtime samples
OFF_2PCT = np.log2(1.02)   # "more than 2 % off" in log2 luminance


def runtime_lighting(baked, camera, size: tuple[int, int], optimized=None, config: str = "hq"
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(hit bool (H, W), lighting float32 (H, W, 3), 0 off the hits) of `baked` seen from
    `camera`, or of its `jaxlm optimize` output `optimized`, the lightmap sampled bilinearly
    as the runtime shader does (jaxlm.rendering.sampling)."""
    from jaxlm.rendering import BASIS_MAPS, hit_lighting, sample_baked, sample_optimized, trace_view

    view = trace_view(baked, camera, size)
    uv = view.uv[view.hit]
    b = (sample_baked(baked, uv, config, BASIS_MAPS) if optimized is None
         else sample_optimized(optimized, baked, uv, config, BASIS_MAPS))
    lit = np.zeros(view.hit.shape + (3,), np.float32)
    lit[view.hit] = hit_lighting(view, baked, b, config)
    return view.hit, lit


def render_error(reference: list, candidate: list) -> tuple[float, float]:
    """(mean |Δ log2 luminance|, share of pixels > 2 % off) over all cameras' common hits;
    reference, candidate: runtime_lighting results per camera (the same cameras). Luminance
    floors at 1e-3 of the reference's mean, so black stays comparable."""
    from jaxlm.rendering.shading import luminance

    diffs = []
    for (hit_r, lit_r), (hit_c, lit_c) in zip(reference, candidate):
        both = hit_r & hit_c
        lum_r, lum_c = luminance(lit_r[both].astype(np.float64)), luminance(lit_c[both].astype(np.float64))
        floor = 1e-3 * max(lum_r.mean(), 1e-12)
        diffs.append(np.abs(np.log2(np.maximum(lum_c, 0) + floor) - np.log2(lum_r + floor)))
    d = np.concatenate(diffs)
    return float(d.mean()), float((d > OFF_2PCT).mean())
