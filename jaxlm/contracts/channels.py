"""The 30-channel texel layout and the ten textures it splits into.

A texel row holds, for each config in CONFIGS, the five maps of MAPS, three floats each:
hq.dir.xyz, hq.dom.rgb, hq.b0.rgb, hq.b1.rgb, hq.b2.rgb, then the same for lq. Texture k of
TEXTURES (`{config}_{map}`) is columns 3k..3k+3.
"""

from __future__ import annotations

from jaxlm.contracts.errors import JaxlmError

CONFIGS = ("hq", "lq")
MAPS = ("dir", "dom", "b0", "b1", "b2")
CHANNELS = tuple(f"{c}.{m}.{x}" for c in CONFIGS for m in MAPS
                 for x in (("x", "y", "z") if m == "dir" else ("r", "g", "b")))
N_CHANNELS = len(CHANNELS)  # 30
TEXTURES = tuple(f"{c}_{m}" for c in CONFIGS for m in MAPS)
LIGHTING = tuple(t for t in TEXTURES if not t.endswith("_dir"))


def map_columns(config: str, first: str, last: str | None = None) -> slice:
    """The texel columns of map `first` of `config` (3 columns), or of its maps first..last
    in MAPS order: map_columns("hq", "b0", "b2") is hq's 9 basis columns. Raises JaxlmError
    for a config or map name that does not exist."""
    if config not in CONFIGS:
        raise JaxlmError(f"config {config!r} is not one of {', '.join(CONFIGS)}")
    for name in (first, last or first):
        if name not in MAPS:
            raise JaxlmError(f"map {name!r} is not one of {', '.join(MAPS)}")
    base = CONFIGS.index(config) * len(MAPS) * 3
    return slice(base + 3 * MAPS.index(first), base + 3 * MAPS.index(last or first) + 3)


def config_columns(config: str) -> slice:
    """The 15 texel columns of `config`: its maps dir, dom, b0, b1, b2."""
    return map_columns(config, MAPS[0], MAPS[-1])


def texture_columns(texture: str) -> slice:
    """The three texel columns of TEXTURES entry `texture` ("hq_b0", ...)."""
    if texture not in TEXTURES:
        raise JaxlmError(f"texture {texture!r} is not one of {', '.join(TEXTURES)}")
    config, name = texture.split("_")
    return map_columns(config, name)


def is_direction(texture: str) -> bool:
    """Whether TEXTURES entry `texture` is a direction map."""
    return texture.endswith("_dir")
