"""Mesh normals: unit face normals with areas, and per-corner shading normals (the file's
vertex normals, else angle-weighted smoothing across edges under 30 degrees)."""

from __future__ import annotations

import math

import numpy as np

from jaxlm.contracts.arrays import unit_and_length, unit_or_zero

SMOOTH_ANGLE_DEG = 30.0


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (F, 3) float64 (zero for degenerate faces) and areas (F,) float64."""
    tri = vertices[faces]
    normals, length = unit_and_length(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    return normals, 0.5 * length


def corner_normals(vertices: np.ndarray, faces: np.ndarray, file_normals: np.ndarray | None,
                   angle_deg: float = SMOOTH_ANGLE_DEG) -> np.ndarray:
    """(F, 3, 3) unit shading normal per face corner.

    file_normals (V, 3) are used where finite and non-zero. Otherwise: the angle-weighted mean
    normal of all faces sharing the corner's position (positions welded exactly, so UV seams
    don't break smoothing), used only where within `angle_deg` of the face normal; else the
    face normal. Weighting by corner angle makes a quad's diagonal irrelevant. Degenerate
    faces get the mean normal (or +z if that is zero too), never NaN.
    """
    fn, area = face_normals(vertices, faces)
    tri = vertices[faces]
    angle = np.stack([_corner_angle(tri[:, c], tri[:, (c + 1) % 3], tri[:, (c + 2) % 3])
                      for c in range(3)], axis=1)                 # (F, 3)
    _, weld = np.unique(vertices, axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    corner_vertex = weld[faces]                                   # (F, 3)
    mean = np.zeros((weld.max() + 1 if len(weld) else 0, 3))
    np.add.at(mean, corner_vertex.reshape(-1), (fn[:, None, :] * angle[..., None]).reshape(-1, 3))
    smooth = unit_or_zero(mean)[corner_vertex]                    # (F, 3, 3)
    face = np.repeat(fn[:, None, :], 3, axis=1)
    use_smooth = (np.einsum("fcx,fcx->fc", smooth, face) >= math.cos(math.radians(angle_deg)))
    use_smooth |= area[:, None] == 0
    normals = np.where(use_smooth[..., None], smooth, face)
    if file_normals is not None:
        given = unit_or_zero(file_normals)[faces]
        ok = np.linalg.norm(given, axis=2) > 0.5
        normals = np.where(ok[..., None], given, normals)
    bad = np.linalg.norm(normals, axis=2) < 0.5
    normals[bad] = (0.0, 0.0, 1.0)
    return normals


def _corner_angle(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(F,) angle at corners p (F, 3) between edges to a and b; 0 where an edge is zero."""
    e1, e2 = unit_or_zero(a - p), unit_or_zero(b - p)
    return np.arctan2(np.linalg.norm(np.cross(e1, e2), axis=1), np.einsum("fx,fx->f", e1, e2))
