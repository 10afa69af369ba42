""""Only lighting" views of a baked scene, as a game shows its lightmap.

Embree primary rays hit the baked mesh; the hit triangle's barycentrics interpolate the
lightmap UV; the lightmap is filtered there (bilinear by default, or nearest) exactly as the
runtime shader jaxlm/runtime/lightmap.glsl does (jaxlm.rendering.sampling: the baked texels,
an output through its indirection, or the identity output as hardware bilinear), giving three
RNM basis irradiances b0, b1, b2 that are combined the way Half-Life 2's shaders do. The
result is tone-mapped to 8-bit sRGB.

The pieces compose: `trace_view` (rays → texel per pixel, jaxlm.rendering.view) runs once, then
`shade` (jaxlm.rendering.shading) turns any per-texel lighting into an image, so
before/after/diff views share one trace and one exposure. Cameras live in
jaxlm.rendering.camera, the optimized side of a comparison in jaxlm.rendering.compare, PNG output
in jaxlm.rendering.images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import Optimized
from jaxlm.rendering.camera import BUILTIN_CAMERAS, Camera, auto_camera, default_camera, parse_camera
from jaxlm.rendering.compare import changed_mask, merged_mask, optimized_texels
from jaxlm.rendering.images import png_bytes, write_png
from jaxlm.rendering.sampling import sample_baked, sample_optimized
from jaxlm.rendering.shading import (BACKGROUND, auto_exposure, basis_irradiance, check_config,
                                  BASIS_MAPS, hit_lighting, rnm_lighting, rnm_weights, shade,
                                  shader_weights, tonemap, view_lighting)
from jaxlm.rendering.taps import FILTERS, check_filter, filter_taps
from jaxlm.rendering.view import View, check_renderable, primary_rays, trace_primary, trace_view

__all__ = ["BACKGROUND", "BUILTIN_CAMERAS", "Camera", "DIFF_MODES", "FILTERS", "Renders", "View",
           "auto_camera", "auto_exposure", "basis_irradiance", "changed_mask", "default_camera",
           "filter_taps", "merged_mask", "optimized_texels", "parse_camera", "png_bytes",
           "primary_rays", "render", "render_all", "rnm_lighting", "rnm_weights", "sample_baked",
           "sample_optimized", "shade", "shader_weights", "tonemap", "trace_primary",
           "trace_view", "view_lighting", "write_png"]

DIFF_MODES = ("merged", "error")


@dataclass(frozen=True)
class Renders:
    """The views of one camera: original, and when an optimized output is given, its decoded
    version and the diff (original with changed texels in red). uint8 (H, W, 3) each.
    Also the traced view and the lighting of its hit pixels (float32 (P, 3)), to shade more."""

    original: np.ndarray
    optimized: np.ndarray | None
    diff: np.ndarray | None
    exposure: float
    changed_fraction: float | None  # of the hit pixels marked in the diff view
    view: View
    lit_original: np.ndarray
    lit_decoded: np.ndarray | None


def render_all(baked: Baked, *, optimized: Optimized | None = None, camera: Camera | None = None,
               size: tuple[int, int] = (512, 512), config: str = "hq",
               diff_mode: str = "merged", diff_tol: float = 0.01,
               threads: int | None = None, filter: str = "bilinear") -> Renders:
    """Trace once and shade every source with the original's exposure, so views compare.

    filter: "bilinear" (as a GPU samples, jaxlm.rendering.sampling) or "nearest".
    optimized: the `jaxlm optimize` output made from `baked` (Optimized.load), or None for
    the original alone. diff_mode "merged" marks texels whose group has > 1 member (the
    study's Fig. 9: the texels the merge changed); "error" marks texels whose decoded shaded
    lighting moved by more than diff_tol relative to the original (see `changed_mask`).
    """
    if diff_mode not in DIFF_MODES:
        raise JaxlmError(f"diff mode {diff_mode!r} is not one of {DIFF_MODES}")
    if not diff_tol >= 0:
        raise JaxlmError(f"diff tolerance {diff_tol} must be >= 0")
    check_config(config)
    check_filter(filter)
    check_renderable(baked)   # before default_camera reads the mesh
    if optimized is not None:
        optimized.check_baked(baked)
    view = trace_view(baked, camera or default_camera(baked, size), size, threads=threads)
    uv = view.uv[view.hit]
    lit_original = hit_lighting(view, baked, sample_baked(baked, uv, config, BASIS_MAPS, filter), config)
    exposure = auto_exposure(lit_original)
    original = shade(view, lit_original, exposure)
    if optimized is None:
        return Renders(original, None, None, exposure, None, view, lit_original, None)
    rows = view.texel[view.hit]
    lit_decoded = hit_lighting(view, baked, sample_optimized(optimized, baked, uv, config, BASIS_MAPS, filter),
                               config)
    if diff_mode == "merged":
        marked = merged_mask(optimized.group)[rows]
    else:
        marked = changed_mask(lit_original, lit_decoded, diff_tol)
    return Renders(original, shade(view, lit_decoded, exposure),
                   shade(view, lit_original, exposure, marked), exposure,
                   float(marked.mean()) if len(marked) else 0.0, view, lit_original, lit_decoded)


def render(baked: Baked, *, optimized: Optimized | None = None, camera: Camera | None = None,
           diff: bool = False, size: tuple[int, int] = (512, 512), config: str = "hq",
           diff_mode: str = "merged", diff_tol: float = 0.01,
           threads: int | None = None, filter: str = "bilinear") -> np.ndarray:
    """One view, uint8 (H, W, 3): the original lighting, the decoded optimized lighting when
    `optimized` is given, or with diff=True the original with changed texels in red."""
    if diff and optimized is None:
        raise JaxlmError("a diff view needs an optimized output to compare against")
    renders = render_all(baked, optimized=optimized, camera=camera, size=size, config=config,
                         diff_mode=diff_mode, diff_tol=diff_tol, threads=threads, filter=filter)
    if diff:
        return renders.diff
    return renders.original if optimized is None else renders.optimized
