"""The optimized side of a before/after view: the decoded values each input texel reads, and
which texels the diff view marks."""

from __future__ import annotations

import numpy as np

from jaxlm.contracts.dds import LIGHTING_FORMATS
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import Optimized
from jaxlm.rendering.shading import BASIS_MAPS


def optimized_texels(optimized: Optimized, config: str, rows: np.ndarray,
                     maps: tuple[str, ...] = BASIS_MAPS) -> np.ndarray:
    """Decoded values of input texels `rows` (int (P,)): float32 (P, len(maps), 3).

    Each input texel reads its value at remap_xy in the texture `{config}_{map}` decoded by
    imagecodecs. Raises JaxlmError when one of them is not a BC6H float texture.
    """
    xy = optimized.remap_xy[rows]
    return np.stack([lighting_map(optimized, f"{config}_{m}")[xy[:, 1], xy[:, 0]] for m in maps], axis=1)


def lighting_map(optimized: Optimized, texture: str) -> np.ndarray:
    """Lighting texture `texture` decoded: float32 (H', W', 3). JaxlmError unless it is
    stored in one of the lighting (BC6H) formats, whose decoded texels are the values."""
    encoded = optimized.textures[texture]
    if encoded.dxgi_format not in LIGHTING_FORMATS:
        raise JaxlmError(f"{optimized.source}: {texture} is DXGI format {encoded.dxgi_format}, "
                         f"expected a BC6H float texture {LIGHTING_FORMATS}")
    return optimized.decode(texture)


def merged_mask(group: np.ndarray) -> np.ndarray:
    """bool (N,): texels whose group has more than one member (their value became a mean)."""
    counts = np.bincount(group, minlength=int(group.max()) + 1 if len(group) else 0)
    return counts[group] > 1


def changed_mask(original: np.ndarray, decoded: np.ndarray, tol: float) -> np.ndarray:
    """bool (P,): the shaded lighting moved visibly, max_c |d − o| > tol · max_c |o| + 1e-6.

    original, decoded: float32 (P, 3) RNM lighting. Relative to the texel's brightest channel,
    so a dark channel beside bright ones does not count; the 1e-6 floor keeps black black.
    """
    diff = np.abs(decoded.astype(np.float64) - original).max(axis=1)
    return diff > tol * np.abs(original.astype(np.float64)).max(axis=1) + 1e-6
