"""Pinhole cameras: the built-in scenes' own, one parsed from the command line, or one that
frames any mesh."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. eye, target, up: (3,) float64 world space; fov_deg spans the
    image's smaller axis (Mitsuba's fov_axis="smaller")."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov_deg: float = 45.0


# Mitsuba 3's cornell_box() sensor: to_world [[-1,0,0,0],[0,1,0,0],[0,0,-1,3.9]], i.e.
# look_at(origin=(0,0,3.9), target=(0,0,0), up=(0,1,0)), fov 39.3077 on the smaller axis.
BUILTIN_CAMERAS = {"cornell": Camera(eye=(0.0, 0.0, 3.9), target=(0.0, 0.0, 0.0), fov_deg=39.3077)}


def parse_camera(text: str) -> Camera:
    """Parse "eye_x,eye_y,eye_z,target_x,target_y,target_z[,fov]" (fov in degrees)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise JaxlmError(f"--camera {text!r}: expected 6 or 7 comma-separated numbers") from None
    if len(values) not in (6, 7) or not np.all(np.isfinite(values)):
        raise JaxlmError(f"--camera {text!r}: expected 6 or 7 finite comma-separated numbers "
                         "(eye x,y,z, target x,y,z, optional fov in degrees)")
    camera = Camera(eye=tuple(values[:3]), target=tuple(values[3:6]),
                    fov_deg=values[6] if len(values) == 7 else Camera.fov_deg)
    if not 0.0 < camera.fov_deg < 180.0:
        raise JaxlmError(f"--camera {text!r}: fov must lie in (0, 180) degrees")
    if np.allclose(camera.eye, camera.target):
        raise JaxlmError(f"--camera {text!r}: eye and target coincide")
    return camera


def auto_camera(vertices: np.ndarray, aspect: float = 1.0, fov_deg: float = 50.0) -> Camera:
    """A 3/4 view from above (y up, Mitsuba's convention) that frames the scene.

    vertices: (V, 3) float. The box spanned by the 0.5th–99.5th percentiles of the vertices
    per axis (so a few stray far vertices do not shrink the view) is centred, and the camera
    backs off along the view direction until its 8 corners fit in a `aspect` (W/H) image.
    """
    points = np.asarray(vertices, np.float64)
    lo, hi = np.percentile(points, 0.5, axis=0), np.percentile(points, 99.5, axis=0)
    centre = (lo + hi) / 2
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                         for z in (lo[2], hi[2])]) - centre
    back = np.array([0.6, 0.7, 0.8]) / np.linalg.norm([0.6, 0.7, 0.8])  # from centre to eye
    right = np.cross(-back, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)
    half = np.tan(np.radians(fov_deg) / 2)
    half_x, half_y = half * max(aspect, 1.0), half / min(aspect, 1.0)
    # A corner at depth (d − c·back) must satisfy |c·right| <= half_x·depth (and likewise up).
    along = corners @ back
    need = np.maximum(np.abs(corners @ right) / half_x, np.abs(corners @ up) / half_y) + along
    distance = max(float(need.max()) * 1.05, float(np.linalg.norm(hi - lo)) * 1e-3, 1e-6)
    return Camera(eye=tuple(centre + distance * back), target=tuple(centre), fov_deg=fov_deg)


def default_camera(baked: Baked, size: tuple[int, int] = (1, 1)) -> Camera:
    """The camera of the built-in scene that `baked` records in scene_name (cornell:
    Mitsuba's), else `auto_camera` of its mesh for an image of `size` (W, H). A bake without
    scene_name (older files) counts as a scene file."""
    return (BUILTIN_CAMERAS.get(baked.scene_name or "")
            or auto_camera(baked.mesh_vertices, aspect=size[0] / size[1]))
