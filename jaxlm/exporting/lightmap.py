"""The lightmap in the GLB: OUT's DDS files as images under MSFT_texture_dds, and the
JAXLM_lightmap root extension that says how they combine (docs/export.md)."""

from __future__ import annotations

import numpy as np

from jaxlm.baker.frames import RNM_TANGENT_SPACE
from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CHANNELS, CONFIGS, MAPS, TEXTURES
from jaxlm.contracts.dds import R16G16_UINT, STORED_AS, dds_bytes, indirection_bytes, payload_bytes
from jaxlm.contracts.optimized import BLOCKS, IDENTITY, Optimized
from jaxlm.exporting.glb import GlbBuilder

EXTENSION = "JAXLM_lightmap"
DDS_EXTENSION = "MSFT_texture_dds"
DDS_MIME = "image/vnd-ms.dds"
NEAREST, LINEAR, CLAMP_TO_EDGE = 9728, 9729, 33071
VERSION = 1


def add_sampler(builder: GlbBuilder, filter: int) -> int:
    """A clamp-to-edge sampler without mips, `filter` (NEAREST or LINEAR) both ways."""
    return builder.add("samplers", {"magFilter": filter, "minFilter": filter,
                                    "wrapS": CLAMP_TO_EDGE, "wrapT": CLAMP_TO_EDGE})


def add_dds_texture(builder: GlbBuilder, blob: bytes, name: str, sampler: int) -> int:
    """A texture whose only source is a DDS image in the BIN chunk (MSFT_texture_dds)."""
    builder.use_extension(DDS_EXTENSION)
    image = builder.add("images", {"name": name, "mimeType": DDS_MIME, "bufferView": builder.add_buffer_view(blob)})
    return builder.add("textures", {"name": name, "sampler": sampler,
                                    "extensions": {DDS_EXTENSION: {"source": image}}})


def direction_decode(optimized: Optimized, config: str) -> list[float]:
    """(dirScale, dirOffset) of lightmap.glsl for the config's direction map: value =
    stored·scale + offset, the inverse of STORED_AS."""
    enc = optimized.textures[f"{config}_dir"]
    scale, offset = STORED_AS["direction", enc.dxgi_format]
    return [1.0 / scale, -offset / scale]


def residency_bytes(optimized: Optimized) -> dict[str, int]:
    """Resident bytes of a layout as report.json counts them: the BC payload plus the
    indirection, for both configs ("both") and for one ("one")."""
    maps = sum(payload_bytes(t.width, t.height, t.dxgi_format) for t in optimized.textures.values())
    ind = 0 if optimized.indirection is None else payload_bytes(
        optimized.indirection.shape[1], optimized.indirection.shape[0], R16G16_UINT)
    return {"both": maps + ind, "one": maps // len(CONFIGS) + ind}


def sampling_function(optimized: Optimized) -> str:
    """The lightmap.glsl function that samples this output's layout."""
    if optimized.indirection is None:
        return "jaxlmSampleIdentity"
    return "jaxlmSampleBlocks" if optimized.layout == BLOCKS else "jaxlmSampleIndirect"


def add_layout(builder: GlbBuilder, optimized: Optimized, role: str, samplers: dict[int, int]) -> dict:
    """The ten maps (and the indirection) of one output as textures: its JAXLM_lightmap
    layout entry. role: "shipped" (the OUT exported) or "identity" (the comparison)."""
    packed = optimized.indirection is not None
    sampler = samplers[NEAREST if packed else LINEAR]   # packed maps are read with texelFetch only
    maps = {c: {} for c in CONFIGS}
    for name in TEXTURES:
        enc = optimized.textures[name]
        config, map_name = name.split("_")
        maps[config][map_name] = add_dds_texture(builder, dds_bytes(enc.data, enc.width, enc.height, enc.dxgi_format),
                                                 f"{role} {name}", sampler)
    entry = {"role": role, "layout": optimized.layout or "unknown", "size": [int(s) for s in optimized.atlas_size],
             "indirection": None, "maps": maps,
             "directionDecode": {c: direction_decode(optimized, c) for c in CONFIGS},
             "sampling": sampling_function(optimized),
             "bytes": residency_bytes(optimized)}
    if packed:
        entry["indirection"] = add_dds_texture(builder, indirection_bytes(optimized.indirection),
                                               f"{role} indirection", samplers[NEAREST])
    return entry


def float_planes(baked: Baked) -> np.ndarray:
    """The baked texels as ten atlas planes, float32 (10, H, W, 3) in TEXTURES order; an
    empty pixel holds its nearest covered texel (fill_index), as `jaxlm render` samples."""
    rows = fill_index(baked.texel_xy, baked.atlas_size)
    atlas = baked.texels[rows]                       # (H, W, 30)
    return np.ascontiguousarray(atlas.reshape(atlas.shape[:2] + (len(TEXTURES), 3)).transpose(2, 0, 1, 3))


def add_lightmap(builder: GlbBuilder, baked: Baked, shipped: Optimized, identity: Optimized | None,
                 groups: list[dict], *, include_float: bool) -> dict:
    """Add the textures and the JAXLM_lightmap root extension; returns the extension."""
    samplers = {NEAREST: add_sampler(builder, NEAREST), LINEAR: add_sampler(builder, LINEAR)}
    layouts = [add_layout(builder, shipped, "shipped", samplers)]
    if identity is not None and shipped.layout != IDENTITY:
        layouts.append(add_layout(builder, identity, "identity", samplers))
    extension = {
        "version": VERSION,
        "texCoord": 1,
        "atlasSize": [int(s) for s in baked.atlas_size],
        "configs": list(CONFIGS),
        "maps": list(MAPS),
        "rnmBasisTangentSpace": np.asarray(RNM_TANGENT_SPACE, np.float64).round(8).tolist(),
        "shading": "rnm: sum_k w_k b_k, w = normalize(saturate(n_ts . B_k)^2); n_ts = (0,0,1) without a normal map",
        "layouts": layouts,
        "primitives": groups,
    }
    if include_float:
        planes = float_planes(baked)
        extension["float"] = {"bufferView": builder.add_buffer_view(planes.tobytes()),
                              "layout": "float32 planes (10, H, W, 3), little-endian, in 'textures' order",
                              "textures": list(TEXTURES), "channels": list(CHANNELS)}
    builder.use_extension(EXTENSION)
    builder.document.setdefault("extensions", {})[EXTENSION] = extension
    return extension
