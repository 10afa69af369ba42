"""Small hand-built inputs for the render/report tests: a baked open box with an analytic
point light, and an optimized OUT folder written with constant BC6H blocks.

Independent of the baker and the codec so those tests pin down render/report alone.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.channels import CHANNELS, CONFIGS, MAPS
from jaxlm.contracts.files import save_npz, write_json

RNM_TANGENT = np.array([[0.81649661, 0.0, 0.57735026],
                        [-0.40824822, 0.70710677, 0.57735026],
                        [-0.40824822, -0.70710677, 0.57735026]])

# An open box like the Cornell box: (corner, edge_u, edge_v) with inward normal edge_u × edge_v.
WALLS = {
    "floor": ((-1, -1, 1), (2, 0, 0), (0, 0, -2)),
    "ceiling": ((-1, 1, -1), (2, 0, 0), (0, 0, 2)),
    "back": ((-1, -1, -1), (2, 0, 0), (0, 2, 0)),
    "left": ((-1, -1, 1), (0, 0, -2), (0, 2, 0)),
    "right": ((1, -1, -1), (0, 0, 2), (0, 2, 0)),
}
TINT = {"left": (1.0, 0.15, 0.1), "right": (0.15, 1.0, 0.1)}
LIGHTS = {"hq": ((0.0, 0.8, 0.3), (4.0, 4.0, 4.0)), "lq": ((0.5, 0.0, 0.5), (2.0, 2.0, 3.0))}


def synthetic_baked(chart: int = 24, pad: int = 2, name: str = "box") -> dict:
    """A baked dict for the 5-wall box, every wall one square chart of chart×chart texels.

    Lighting: one unshadowed point light per config (hq and lq differ), with b_k the exact
    point-light irradiance at basis normal b_k, tinted per wall so the view is recognisable.
    """
    cell = chart + 2 * pad
    atlas_w, atlas_h = 3 * cell, 2 * cell
    vertices, faces, uvs, rows = [], [], [], []
    for w, (wall, (corner, eu, ev)) in enumerate(WALLS.items()):
        corner, eu, ev = (np.asarray(a, np.float64) for a in (corner, eu, ev))
        x0, y0 = (w % 3) * cell + pad, (w // 3) * cell + pad
        base = len(vertices)
        for s, t in ((0, 0), (1, 0), (1, 1), (0, 1)):
            vertices.append(corner + s * eu + t * ev)
            uvs.append(((x0 + s * chart) / atlas_w, (y0 + t * chart) / atlas_h))
        faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
        normal = np.cross(eu, ev)
        normal /= np.linalg.norm(normal)
        tangent, bitangent = eu / np.linalg.norm(eu), np.cross(normal, eu / np.linalg.norm(eu))
        basis = RNM_TANGENT @ np.stack([tangent, bitangent, normal])
        for j in range(chart):
            for i in range(chart):
                position = corner + (i + 0.5) / chart * eu + (j + 0.5) / chart * ev
                rows.append((x0 + i, y0 + j, position, normal, basis, TINT.get(wall, (1, 1, 1))))
    texel_xy = np.array([r[:2] for r in rows], np.int32)
    position = np.array([r[2] for r in rows])
    normal = np.array([r[3] for r in rows])
    basis = np.array([r[4] for r in rows])
    tint = np.array([r[5] for r in rows])
    texels = np.zeros((len(rows), len(CHANNELS)), np.float64)
    for c, config in enumerate(CONFIGS):
        light_pos, intensity = (np.asarray(a) for a in LIGHTS[config])
        to_light = light_pos - position
        dist2 = (to_light ** 2).sum(axis=1)
        l = to_light / np.sqrt(dist2)[:, None]
        values = {"dir": l, "dom": np.maximum((normal * l).sum(1), 0)[:, None] * intensity / dist2[:, None] * tint}
        for k in range(3):
            cos = np.maximum((basis[:, k] * l).sum(1), 0)
            values[f"b{k}"] = cos[:, None] * intensity / dist2[:, None] * tint
        for m, key in enumerate(MAPS):
            start = (c * len(MAPS) + m) * 3
            texels[:, start:start + 3] = values[key]
    return {
        "texels": texels.astype(np.float32), "channels": np.array(CHANNELS),
        "position": position.astype(np.float32), "normal": normal.astype(np.float32),
        "basis": basis.astype(np.float32), "texel_xy": texel_xy,
        "atlas_size": np.array([atlas_w, atlas_h], np.int32),
        "scene_json": np.array(json.dumps({"name": name})),
        "mesh_vertices": np.array(vertices, np.float32), "mesh_faces": np.array(faces, np.int32),
        "mesh_uv": np.array(uvs, np.float32),
        "mesh_albedo": np.full((len(faces), 3), 0.8, np.float32),
    }


# ----------------------------------------------------------------------------- BC6H by hand
def _mode11_half(q: int) -> int:
    """Half-float bits that a BC6H UF16 decoder outputs for a 10-bit mode-11 endpoint q."""
    if q == 0:
        unq = 0
    elif q == 1023:
        unq = 0xFFFF
    else:
        unq = ((q << 16) + 0x8000) >> 10
    return (unq * 31) >> 6


_HALVES = np.array([_mode11_half(q) for q in range(1024)], np.uint16).view(np.float16).astype(np.float32)


def constant_block(rgb) -> tuple[bytes, np.ndarray]:
    """A BC6H UF16 mode-11 block whose 16 texels all decode to the endpoint nearest `rgb`.

    Returns the 16 bytes and the exact decoded float32 (3,). All indices are 0.
    """
    q = [int(np.argmin(np.abs(_HALVES - v))) for v in rgb]
    bits = 0b00011 | (q[0] << 5) | (q[1] << 15) | (q[2] << 25)  # mode 11; then endpoint 1 = 0
    return bits.to_bytes(16, "little"), _HALVES[q]


def dds_bytes(width: int, height: int, blocks: bytes, dxgi_format: int = 95) -> bytes:
    """A DDS file with the DX10 header around BC blocks or R16G16_UINT pixels (35) (one mip,
    2D; the linear-size field holds the payload's size)."""
    header = struct.pack("<7I44x", 124, 0x1 | 0x2 | 0x4 | 0x1000 | 0x80000, height, width,
                         len(blocks), 0, 1)
    pixel_format = struct.pack("<2I4s20x", 32, 0x4, b"DX10")
    caps = struct.pack("<4I4x", 0x1000, 0, 0, 0)
    dx10 = struct.pack("<5I", dxgi_format, 3, 0, 1, 0)
    return b"DDS " + header + pixel_format + caps + dx10 + blocks


def write_optimized(out: Path, baked: dict, group: np.ndarray) -> dict[str, np.ndarray]:
    """Write a whole OUT folder for `group` (int (N,)): optimized.npz, the ten DDS files, the
    indirection (each baked pixel -> its texel's block, padding -> the nearest texel's) and
    an empty report.json.

    Each group's mean goes to its own 4×4 block of constant BC6H blocks (a row of blocks);
    direction maps store x·0.5 + 0.5, as a BC6H UF16 direction map does. Returns the exact
    decoded per-texel values of the lighting maps {"{config}_{map}": float32 (N, 3)}.
    """
    out.mkdir(parents=True, exist_ok=True)
    texels = baked["texels"].astype(np.float64)
    n_groups = int(group.max()) + 1
    merged = np.stack([texels[group == g].mean(axis=0) for g in range(n_groups)]).astype(np.float32)
    width, height = 4 * n_groups, 4
    remap_xy = np.stack([4 * group + 1, np.full_like(group, 2)], axis=1).astype(np.int32)
    decoded = {}
    for c, config in enumerate(CONFIGS):
        for m, key in enumerate(MAPS):
            start = (c * len(MAPS) + m) * 3
            stored = merged[:, start:start + 3] * 0.5 + 0.5 if key == "dir" else merged[:, start:start + 3]
            blocks, values = zip(*(constant_block(np.maximum(v, 0)) for v in stored))
            (out / f"{config}_{key}.dds").write_bytes(dds_bytes(width, height, b"".join(blocks)))
            if key != "dir":
                decoded[f"{config}_{key}"] = np.array(values)[group]
    indirection = remap_xy[fill_index(baked["texel_xy"], baked["atlas_size"])].astype("<u2")
    (out / "indirection.dds").write_bytes(dds_bytes(int(baked["atlas_size"][0]), int(baked["atlas_size"][1]),
                                                    indirection.tobytes(), dxgi_format=35))
    save_npz(out / "optimized.npz", {"group": group.astype(np.int32), "merged": merged,
                                     "remap_xy": remap_xy, "atlas_size": np.array([width, height], np.int32),
                                     "eps": np.float32(0.01), "abs_tol": np.float32(0.0)})
    write_json(out / "report.json", {})
    return decoded


def quantized_groups(texels: np.ndarray, step: float) -> np.ndarray:
    """int32 (N,) groups of texels equal after rounding hq b0 to `step` (a stand-in merge)."""
    keys = np.round(texels[:, 6:9] / step).astype(np.int64)
    return np.unique(keys, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int32)
