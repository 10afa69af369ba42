"""Primary rays against the baked mesh: which atlas texel each pixel of a view sees."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.rendering.camera import Camera
from jaxlm.rendering.taps import filter_taps


@dataclass(frozen=True)
class View:
    """One traced view: texel (H, W) int64 row of baked texels seen by each pixel (the nearest
    texel), -1 on a miss; face (H, W) int64 the mesh triangle hit, -1 on a miss; uv float32
    (H, W, 2) the lightmap UV of each hit, 0 on a miss."""

    texel: np.ndarray
    face: np.ndarray
    uv: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.texel >= 0


def primary_rays(camera: Camera, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Rays through pixel centres, row-major from the top-left pixel.

    size: (W, H). Returns origins and unit directions, float32 (H*W, 3) each.
    """
    width, height = size
    eye, target, up = (np.asarray(v, np.float64) for v in (camera.eye, camera.target, camera.up))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight along `up`: pick any other up
        right = np.cross(forward, [0.0, 0.0, 1.0] if abs(forward[2]) < 0.9 else [1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    half = np.tan(np.radians(camera.fov_deg) / 2)
    half_x, half_y = (half * width / min(width, height), half * height / min(width, height))
    x = (2 * (np.arange(width) + 0.5) / width - 1) * half_x
    y = (1 - 2 * (np.arange(height) + 0.5) / height) * half_y
    dirs = forward + x[None, :, None] * right + y[:, None, None] * true_up
    dirs = (dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)).reshape(-1, 3)
    origins = np.broadcast_to(eye, dirs.shape)
    return origins.astype(np.float32), dirs.astype(np.float32)


def trace_primary(vertices: np.ndarray, faces: np.ndarray, origins: np.ndarray,
                  dirs: np.ndarray, *, threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Closest hits with the baker's Embree tracer: prim int32 (P,) (-1 on a miss) and
    barycentrics float32 (P, 2) = (u, v) with hit = (1-u-v)·v0 + u·v1 + v·v2.

    Chunks run on the tracer's thread pool (embreex releases the GIL while tracing).
    """
    from jaxlm.baker.trace import CHUNK_RAYS, Tracer

    tracer = Tracer(vertices, faces, threads=threads)
    starts = range(0, len(origins), CHUNK_RAYS)
    hits = list(tracer.map(lambda a: tracer.intersect(origins[a:a + CHUNK_RAYS],
                                                      dirs[a:a + CHUNK_RAYS], None, "primary"),
                           starts, total=len(starts), desc="render rays"))
    if not hits:
        return np.zeros(0, np.int32), np.zeros((0, 2), np.float32)
    prim = np.concatenate([h.face for h in hits])
    bary = np.stack([np.concatenate([h.u for h in hits]), np.concatenate([h.v for h in hits])], axis=1)
    return prim, bary


def check_renderable(baked: Baked) -> None:
    """Raise JaxlmError unless `baked` holds what a view needs beyond the contract's own
    checks (Baked.validate): the mesh with its lightmap UVs, at least one face, and each
    texel's normal and RNM basis."""
    for key in ("mesh_vertices", "mesh_faces", "mesh_uv", "normal", "basis"):
        if getattr(baked, key) is None:
            raise JaxlmError(f"{baked.source}: lacks '{key}', needed to render")
    if len(baked.mesh_faces) == 0:
        raise JaxlmError(f"{baked.source}: the baked mesh has no faces")


def trace_view(baked: Baked, camera: Camera, size: tuple[int, int], *,
               threads: int | None = None) -> View:
    """Trace primary rays against the baked mesh and find the atlas texel each pixel sees.

    The hit's lightmap UV (interpolated with the barycentrics, kept in float32 as a GPU
    interpolates it) picks the nearest texel: pixel (x, y) = floor(u·W), floor(v·H), clamped
    to the atlas (jaxlm.rendering.sampling's nearest tap); a pixel no texel covers (a chart's
    gutter) reads the nearest covered one, so the hit reads its own chart's edge.
    """

    check_renderable(baked)
    width, height = size
    if width < 1 or height < 1:
        raise JaxlmError(f"image size {width}x{height} must be at least 1x1")
    origins, dirs = primary_rays(camera, size)
    prim, bary = trace_primary(baked.mesh_vertices, baked.mesh_faces, origins, dirs, threads=threads)
    hit = prim >= 0
    corners = np.asarray(baked.mesh_uv, np.float64)[baked.mesh_faces[prim[hit]]]
    u, v = bary[hit, :1].astype(np.float64), bary[hit, 1:].astype(np.float64)
    uv = np.zeros((len(prim), 2), np.float32)
    uv[hit] = (1 - u - v) * corners[:, 0] + u * corners[:, 1] + v * corners[:, 2]
    x, y, _ = filter_taps(uv[hit], baked.atlas_size, baked.atlas_size, "nearest")
    texel = np.full(len(prim), -1, np.int64)
    texel[hit] = fill_index(baked.texel_xy, baked.atlas_size)[y[:, 0], x[:, 0]]
    return View(texel=texel.reshape(height, width), face=prim.astype(np.int64).reshape(height, width),
                uv=uv.reshape(height, width, 2))
