"""The reference implementation of jaxlm/runtime/lightmap.{glsl,hlsl} (docs/runtime.md).

A pixel's lightmap UV addresses the original atlas (W×H). Bilinear filtering takes the four
taps around uv·(W, H) − 0.5 with weights from its fraction, clamped to the atlas edge; each
tap finds its value through a lookup:
- the baked data: the texel at the pixel, or at the nearest covered pixel (fill_index);
- an output with an indirection: indirection[y, x] is the packed-atlas pixel, read with
  texelFetch from the decoded maps, blended by hand; the blocks layout's indirection has
  one entry per 4x4 block, the packed pixel 4·indirection[y/4, x/4] + (x mod 4, y mod 4)
  (jaxlmSampleBlocks; jaxlm.contracts.optimized.packed_pixels);
- the identity output (no indirection): the decoded maps themselves, as hardware bilinear
  with clamp-to-edge filters them (taps clamped to the W′×H′ texture instead).
Nearest filtering takes the one tap floor(uv·(W, H)). Arithmetic in float32, as a GPU does.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import map_columns
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import Optimized, packed_pixels
from jaxlm.rendering.compare import lighting_map
from jaxlm.rendering.taps import blend, filter_taps

Lookup = Callable[[np.ndarray, np.ndarray], np.ndarray]   # (x, y) int64 (P, K) -> float32 (P, K, maps, 3)


def baked_lookup(baked: Baked, config: str, maps: tuple[str, ...]) -> Lookup:
    """Lookup of the float baked texels: map values at original-atlas pixels (fill_index)."""
    rows = fill_index(baked.texel_xy, baked.atlas_size)
    columns = [map_columns(config, m) for m in maps]
    return lambda x, y: np.stack([baked.texels[rows[y, x]][..., c] for c in columns], axis=-2)


def optimized_lookup(optimized: Optimized, config: str, maps: tuple[str, ...]) -> Lookup:
    """Lookup of the decoded maps (BC6H lighting maps) of an output: through its indirection
    (texelFetch of the packed pixel, per texel or per block), or at the pixel itself for the
    identity layout."""
    decoded = [lighting_map(optimized, f"{config}_{m}") for m in maps]
    ind, layout = optimized.indirection, optimized.layout
    if ind is None:
        return lambda x, y: np.stack([d[y, x] for d in decoded], axis=-2)

    def through_indirection(x, y):
        px, py = packed_pixels(ind, layout, x, y)
        return np.stack([d[py, px] for d in decoded], axis=-2)
    return through_indirection


def sample(lookup: Lookup, uv: np.ndarray, size, clamp, filter: str = "bilinear") -> np.ndarray:
    """The filtered values at lightmap UVs uv (P, 2): float32 (P, maps, 3) (see filter_taps)."""
    x, y, weights = filter_taps(uv, size, clamp, filter)
    return blend(lookup(x, y), weights)


def sample_baked(baked: Baked, uv: np.ndarray, config: str, maps: tuple[str, ...],
                 filter: str = "bilinear") -> np.ndarray:
    """Maps `maps` of `config` of the baked texels filtered at uv (P, 2): float32 (P, maps, 3)."""
    return sample(baked_lookup(baked, config, maps), uv, baked.atlas_size, baked.atlas_size, filter)


def sample_optimized(optimized: Optimized, baked: Baked, uv: np.ndarray, config: str,
                     maps: tuple[str, ...], filter: str = "bilinear") -> np.ndarray:
    """Maps `maps` of `config` of an output made from `baked`, filtered at uv (P, 2) as the
    runtime samples it: float32 (P, maps, 3). Identity: hardware-style filtering of the
    W′×H′ maps; otherwise the indirection's taps in the baked atlas (Optimized.check_baked)."""
    optimized.check_baked(baked)
    clamp = optimized.atlas_size if optimized.indirection is None else baked.atlas_size
    return sample(optimized_lookup(optimized, config, maps), uv, baked.atlas_size, clamp, filter)


def runtime_shader(language: str) -> str:
    """The shipped runtime sampling code whose reference this module is, as text:
    jaxlm/runtime/lightmap.glsl ("glsl") or lightmap.hlsl ("hlsl")."""
    from importlib.resources import files

    if language not in ("glsl", "hlsl"):
        raise JaxlmError(f"shader language {language!r} is not glsl or hlsl")
    return files("jaxlm").joinpath("runtime", f"lightmap.{language}").read_text(encoding="utf-8")
