"""From per-texel RNM irradiances to an 8-bit image: Half-Life 2's blend of b0, b1, b2 by
the surface normal, lamps shown as emitters, one exposure, Reinhard and sRGB."""

from __future__ import annotations


import numpy as np

from jaxlm.baker.frames import RNM_TANGENT_SPACE
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS, map_columns
from jaxlm.contracts.errors import JaxlmError
from jaxlm.rendering.view import View

BACKGROUND = np.array([24, 24, 32], np.uint8)   # misses: dark blue-grey, unlike any unlit wall
DIFF_RED = np.array([1.0, 0.0, 0.0], np.float32)
BASIS_MAPS = ("b0", "b1", "b2")
FLAT_NORMAL = np.array([0.0, 0.0, 1.0])   # the tangent-space normal without a normal map


def check_config(config: str) -> None:
    """Raise JaxlmError unless `config` is one of CONFIGS."""
    if config not in CONFIGS:
        raise JaxlmError(f"config {config!r} is not one of {CONFIGS}")


def rnm_weights(normal: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Half-Life 2 RNM blend weights, float32 (P, 3).

    normal: (P, 3) unit shading normal; basis: (P, 3, 3) world-space b_k per row. Following
    Mitchell, McTaggart & Green, "Shading in Valve's Source Engine" (SIGGRAPH 2006 course,
    ch. 8, doi:10.1145/1185657.1185832) as the Source SDK's lightmappedgeneric pixel shader
    implements it: dp_k = saturate(n·B_k)², weights dp_k / Σ dp. Without a normal map n is
    the surface normal, n_t = (0,0,1) in tangent space, so every weight is 1/3.
    """
    dp = np.clip(np.einsum("pj,pkj->pk", normal.astype(np.float32), basis.astype(np.float32)),
                 0.0, 1.0) ** 2
    total = dp.sum(axis=1, keepdims=True)
    # A normal facing away from all three (never for the true normal) falls back to 1/3 each.
    return np.where(total > 0, dp / np.maximum(total, 1e-30), np.float32(1 / 3)).astype(np.float32)


def rnm_lighting(b: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_k w_k · b_k: b float32 (P, 3 basis, 3 rgb), weights (P, 3) → float32 (P, 3)."""
    return np.einsum("pk,pkc->pc", weights, b).astype(np.float32)


def basis_irradiance(texels: np.ndarray, config: str) -> np.ndarray:
    """b0, b1, b2 of `config` from 30-channel rows: float32 (P, 30) → (P, 3, 3)."""
    return np.stack([texels[:, map_columns(config, m)] for m in BASIS_MAPS], axis=1)


def shader_weights(count: int, normal: np.ndarray = FLAT_NORMAL) -> np.ndarray:
    """The RNM weights the runtime shader computes in tangent space (lightmap.glsl's
    rnmWeights) for a tangent-space normal (3,) (default: no normal map): float32 (count, 3)."""
    weights = rnm_weights(np.asarray(normal)[None], RNM_TANGENT_SPACE[None])
    return np.repeat(weights, count, axis=0)


def hit_lighting(view: View, baked: Baked, b: np.ndarray, config: str) -> np.ndarray:
    """RNM lighting float32 (P, 3) of the hit pixels of `view` from their basis irradiances
    b float32 (P, 3, 3) (row-major hit order), weighted as the shader does (shader_weights);
    lamps shown as emitters."""
    return with_emitters(view, baked, rnm_lighting(b, shader_weights(len(b))), config)


def view_lighting(view: View, baked: Baked, texels: np.ndarray, config: str = "hq") -> np.ndarray:
    """RNM lighting float32 (P, 3) of the hit pixels of `view`, read from `texels`
    (float32 (N, 30), e.g. the baked texels or a modified copy); lamps shown as emitters."""
    rows = view.texel[view.hit]
    return hit_lighting(view, baked, basis_irradiance(np.asarray(texels)[rows], config), config)


def with_emitters(view: View, baked: Baked, lighting: np.ndarray, config: str) -> np.ndarray:
    """`lighting` (float32 (P, 3) of the hit pixels) with the pixels on a rect light's own
    faces set to what they emit in `config` (Baked.lamp_emission). Unchanged without lamps."""
    emission = baked.lamp_emission()
    if not emission:
        return lighting
    lamp = baked.mesh_light[view.face[view.hit]]
    out = lighting.copy()
    for index, per_config in emission.items():
        if per_config[config] is not None:
            out[lamp == index] = per_config[config]
    return out


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of float (..., 3)."""
    return rgb @ np.array([0.2126, 0.7152, 0.0722], rgb.dtype)


def auto_exposure(lighting: np.ndarray, percentile: float = 90.0) -> float:
    """A scale that puts the `percentile`-th luminance of the lit pixels at 1.

    lighting: float32 (P, 3) of the hit pixels. Unlit views get exposure 1.
    """
    lum = luminance(lighting.astype(np.float64))
    lum = lum[lum > 0]
    return 1.0 / float(np.percentile(lum, percentile)) if len(lum) else 1.0


def tonemap(rgb: np.ndarray, exposure: float) -> np.ndarray:
    """Reinhard x/(1+x) after exposure, then the sRGB transfer curve; float (..., 3) → uint8."""
    x = np.maximum(rgb.astype(np.float64) * exposure, 0.0)
    x = x / (1.0 + x)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.clip(np.round(srgb * 255), 0, 255).astype(np.uint8)


def shade(view: View, lighting: np.ndarray, exposure: float,
          marked: np.ndarray | None = None) -> np.ndarray:
    """Image of one lighting source: uint8 (H, W, 3).

    lighting: float32 (P, 3) for the hit pixels view.hit (row-major order).
    marked: optional bool (P,), those pixels are painted half red (the diff view).
    """
    image = np.empty(view.texel.shape + (3,), np.uint8)
    image[:] = BACKGROUND
    lit = tonemap(lighting, exposure)
    if marked is not None:
        lit[marked] = (0.5 * lit[marked] + 0.5 * 255 * DIFF_RED).astype(np.uint8)
    image[view.hit] = lit
    return image
