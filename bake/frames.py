"""Tangent frames and the Half-Life 2 radiosity-normal-mapping (RNM) basis.

The tangent frame follows the mesh's own texture UVs where it has them, as Source's vrad does
(tangent = dP/du made orthogonal to the normal; bitangent = n x t, flipped to follow dP/dv
when the texture is mirrored), so a normal map authored on those UVs lines up with the basis.
Without texture UVs a fixed world rule applies: t = normalize(up x n) with up = +y, or +z when
n is within ~2.5 degrees of +-y. The lightmap (xatlas) UVs are never used: they change with
every unwrap.
"""

from __future__ import annotations

import numpy as np

from jaxlm.contracts.arrays import unit_and_length, unit_or_zero

# Valve's RNM basis in tangent space (x = tangent, y = bitangent, z = normal).
RNM_TANGENT_SPACE = np.array([
    [0.81649661, 0.0, 0.57735026],
    [-0.40824822, 0.70710677, 0.57735026],
    [-0.40824822, -0.70710677, 0.57735026],
])
_PARALLEL = 0.999


def texture_tangents(vertices: np.ndarray, faces: np.ndarray, tex_uv: np.ndarray | None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Per-face texture tangent and handedness.

    vertices (V, 3) float64, faces (F, 3) int, tex_uv (V, 2) float64 with NaN rows, or None.
    Returns tangent (F, 3) float64 = dP/du (zero where the face has no usable UVs) and
    sign (F,) float64 in {-1, +1}: whether dP/dv lies along n x dP/du (+1) or against it.
    """
    f = len(faces)
    if tex_uv is None:
        return np.zeros((f, 3)), np.ones(f)
    p = vertices[faces]
    uv = tex_uv[faces]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    ok = np.isfinite(det) & (np.abs(det) > 1e-20)
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv[:, None]
    dpdv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv[:, None]
    normal = np.cross(e1, e2)
    sign = np.where(np.einsum("fx,fx->f", np.cross(normal, dpdu), dpdv) < 0, -1.0, 1.0)
    return np.where(ok[:, None], dpdu, 0.0), sign


def tangent_frames(normal: np.ndarray, tangent_hint: np.ndarray, sign: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangent and bitangent for unit normals.

    normal (N, 3) float64 unit; tangent_hint (N, 3) float64 (dP/du, zero = none); sign (N,).
    Returns tangent (N, 3), bitangent (N, 3) float64 with (t, b, n) orthonormal.
    """
    projected = tangent_hint - normal * np.einsum("nx,nx->n", tangent_hint, normal)[:, None]
    tangent, length = unit_and_length(projected)
    hint_length = np.linalg.norm(tangent_hint, axis=1)
    use_world = ~(length > 1e-6 * np.maximum(hint_length, 1e-300))
    if use_world.any():
        n = normal[use_world]
        up = np.where((np.abs(n[:, 1]) > _PARALLEL)[:, None], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
        tangent[use_world] = unit_or_zero(np.cross(up, n))
    bitangent = np.cross(normal, tangent) * np.where(use_world, 1.0, sign)[:, None]
    return tangent, bitangent


def rnm_basis(normal: np.ndarray, tangent: np.ndarray, bitangent: np.ndarray) -> np.ndarray:
    """(N, 3, 3) float64 world-space RNM normals: basis[i, k] = b_k of sample i."""
    frame = np.stack([tangent, bitangent, normal], axis=1)      # (N, 3 [t b n], 3 [xyz])
    return np.einsum("kj,njx->nkx", RNM_TANGENT_SPACE, frame)
