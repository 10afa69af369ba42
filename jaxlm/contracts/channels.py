"""The 30-channel texel layout and the ten textures it splits into.

A texel row holds, for each config in CONFIGS, the five maps of MAPS, three floats each:
hq.dir.xyz, hq.dom.rgb, hq.b0.rgb, hq.b1.rgb, hq.b2.rgb, then the same for lq. Texture k of
TEXTURES (`{config}_{map}`) is columns 3k..3k+3.
"""

from __future__ import annotations

CONFIGS = ("hq", "lq")
MAPS = ("dir", "dom", "b0", "b1", "b2")
CHANNELS = tuple(f"{c}.{m}.{x}" for c in CONFIGS for m in MAPS
                 for x in (("x", "y", "z") if m == "dir" else ("r", "g", "b")))
N_CHANNELS = len(CHANNELS)  # 30
TEXTURES = tuple(f"{c}_{m}" for c in CONFIGS for m in MAPS)
LIGHTING = tuple(t for t in TEXTURES if not t.endswith("_dir"))


def map_columns(config: str, name: str) -> slice:
    """The three texel columns of map `name` (MAPS) in `config` (CONFIGS)."""
    return texture_columns(f"{config}_{name}")


def texture_columns(texture: str) -> slice:
    """The three texel columns of TEXTURES entry `texture`."""
    k = TEXTURES.index(texture)
    return slice(3 * k, 3 * k + 3)


def is_direction(texture: str) -> bool:
    """Whether TEXTURES entry `texture` is a direction map."""
    return texture.endswith("_dir")
