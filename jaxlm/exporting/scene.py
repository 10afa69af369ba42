"""The baked mesh as glTF primitives: one primitive per (albedo, lamp) face group, all
sharing one vertex set with the lightmap UVs as TEXCOORD_1 (and TEXCOORD_0)."""

from __future__ import annotations

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.exporting.glb import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, GlbBuilder

DEFAULT_ALBEDO = (0.8, 0.8, 0.8)


def check_exportable(baked: Baked) -> None:
    """Raise JaxlmError unless `baked` carries the mesh with its lightmap UVs and faces."""
    for key in ("mesh_vertices", "mesh_faces", "mesh_uv"):
        if getattr(baked, key) is None:
            raise JaxlmError(f"{baked.source}: lacks '{key}', needed to export the mesh")
    if len(baked.mesh_faces) == 0:
        raise JaxlmError(f"{baked.source}: the baked mesh has no faces")


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, float32 (V, 3); +z where a vertex has no area
    (glTF requires unit normals)."""
    tri = vertices[faces].astype(np.float64)
    face_normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])   # length = 2 * area
    normals = np.zeros((len(vertices), 3))
    for corner in range(3):
        np.add.at(normals, faces[:, corner], face_normal)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 1e-20, normals / np.maximum(length, 1e-300), [0.0, 0.0, 1.0])
    return normals.astype(np.float32)


def lamp_lighting(baked: Baked) -> dict[int, dict[str, list[float] | None]]:
    """Baked.lamp_emission as JSON lists: what `jaxlm render` shows on each rect light's faces
    per config (None where the lightmap shows)."""
    return {index: {c: None if rgb is None else rgb.tolist() for c, rgb in per_config.items()}
            for index, per_config in baked.lamp_emission().items()}


def face_groups(baked: Baked) -> list[tuple[tuple[float, float, float], int, np.ndarray]]:
    """(albedo, lamp index or -1, face indices int64) per group of faces sharing both."""
    n = len(baked.mesh_faces)
    albedo = baked.mesh_albedo if baked.mesh_albedo is not None else np.tile(DEFAULT_ALBEDO, (n, 1))
    lamp = baked.mesh_light if baked.mesh_light is not None else np.full(n, -1)
    keys = np.concatenate([np.asarray(albedo, np.float32).view(np.int32), np.asarray(lamp, np.int32)[:, None]], axis=1)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return [(tuple(unique[g, :3].view(np.float32).tolist()), int(unique[g, 3]), np.flatnonzero(inverse == g))
            for g in range(len(unique))]


def add_mesh(builder: GlbBuilder, baked: Baked) -> list[dict]:
    """Add the baked mesh (one node, one mesh, a material per face group) to `builder`.
    Returns per primitive {"material": index, "lamp": light index or -1}."""
    vertices = np.asarray(baked.mesh_vertices, np.float32)
    faces = np.asarray(baked.mesh_faces, np.int64)
    position = builder.add_accessor(vertices, ARRAY_BUFFER, bounds=True)
    normal = builder.add_accessor(vertex_normals(vertices, faces), ARRAY_BUFFER)
    uv = builder.add_accessor(np.asarray(baked.mesh_uv, np.float32), ARRAY_BUFFER)
    lamps = lamp_lighting(baked)
    primitives, groups = [], []
    for albedo, lamp, members in face_groups(baked):
        material = {"name": f"albedo {albedo[0]:.3g} {albedo[1]:.3g} {albedo[2]:.3g}"
                            + (f" lamp {lamp}" if lamp >= 0 else ""),
                    "pbrMetallicRoughness": {"baseColorFactor": [*albedo, 1.0], "metallicFactor": 0.0,
                                             "roughnessFactor": 1.0},
                    "doubleSided": True}   # the bake lights both sides a ray can see
        index = builder.add("materials", material)
        indices = builder.add_accessor(faces[members].reshape(-1).astype(np.uint32), ELEMENT_ARRAY_BUFFER)
        primitives.append({"attributes": {"POSITION": position, "NORMAL": normal, "TEXCOORD_0": uv,
                                          "TEXCOORD_1": uv},
                           "indices": indices, "material": index, "mode": 4})
        groups.append({"material": index, "lamp": lamp, "lampLighting": lamps.get(lamp)})
    mesh = builder.add("meshes", {"name": baked.scene_name or "baked level", "primitives": primitives})
    node = builder.add("nodes", {"mesh": mesh})
    builder.document["scenes"] = [{"nodes": [node]}]
    builder.document["scene"] = 0
    return groups
