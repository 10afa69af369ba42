"""The arrays passed between bake stages. Plain dataclasses of numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Light:
    """One light of the scene, in Mitsuba 3 units.

    type: "directional" | "point" | "rect" | "sky".
    color: (3,) float64: irradiance (directional, on a surface facing the light), intensity
        (point, W/sr), or radiance (rect, sky).
    direction: (3,) unit vector the light travels (directional only).
    position: (3,) (point only).
    transform: (4, 4) row-major, column vectors (rect only): maps [-1,1]^2 of the local
        z=0 plane to the world; emits toward local +z.
    configs: the light configurations it belongs to, a subset of ("hq", "lq").
    """

    type: str
    color: np.ndarray
    configs: tuple[str, ...] = ("hq", "lq")
    direction: np.ndarray | None = None
    position: np.ndarray | None = None
    transform: np.ndarray | None = None

    @property
    def is_delta(self) -> bool:
        """Delta lights are traced exactly with one shadow ray; the others are sampled."""
        return self.type in ("directional", "point")


@dataclass(frozen=True)
class BakeSettings:
    resolution: int | None = 1024        # atlas side in texels, or None when texels_per_unit is set
    texels_per_unit: float | None = None
    bounces: int = 0                      # 0 = direct light only
    samples: int = 64                     # per texel, for the stochastic effects
    seed: int = 0
    denoise: bool = True                  # only acts on stochastic effects
    noise_target: float | None = None     # relative std. error per texel (bake/adaptive.py); None = fixed samples


@dataclass(frozen=True)
class Scene:
    """All meshes concatenated into one triangle soup, world space.

    vertices: (V, 3) float64. faces: (F, 3) int64. albedo: (F, 3) float64 diffuse reflectance.
    tex_uv: (V, 2) float64 or None: the meshes' own texture UVs (for the RNM tangent frame),
        NaN rows where a mesh has none.
    corner_normals: (F, 3, 3) float64 or None: unit shading normal at each face corner
        (file normals, else smoothed across edges under 30 degrees); None = flat face normals.
    face_light: (F,) int64 or None: index into `lights` of the rect light whose emitting quad
        a face is, -1 for ordinary faces. Rect lights are surfaces too (as in Mitsuba): they
        occlude and reflect with their albedo; emission is accounted by light sampling.
    name: the built-in scene's name (e.g. "cornell"), "" for a scene or mesh file.
    sources: the files the scene was read from (its JSON, its mesh files), which a bake must
        never overwrite.
    """

    vertices: np.ndarray
    faces: np.ndarray
    albedo: np.ndarray
    tex_uv: np.ndarray | None
    lights: tuple[Light, ...]
    settings: BakeSettings
    source_json: str = ""
    corner_normals: np.ndarray | None = None
    face_light: np.ndarray | None = None
    name: str = ""
    sources: tuple[str, ...] = ()


@dataclass(frozen=True)
class Samples:
    """One sample per covered atlas texel, N of them.

    position: (N, 3) float64 world position, already pushed out of geometry (anti-leak).
    normal: (N, 3) float64 unit interpolated shading normal.
    face: (N,) int64 the triangle each sample lies on (for albedo lookup).
    basis: (N, 3, 3) float64, basis[i, k] is the world-space RNM normal b_k of sample i.
    texel_xy: (N, 2) int32 pixel (x, y) in the atlas.
    atlas_size: (W, H).
    """

    position: np.ndarray
    normal: np.ndarray
    face: np.ndarray
    basis: np.ndarray
    texel_xy: np.ndarray
    atlas_size: tuple[int, int]
    extra: dict = field(default_factory=dict)

    def take(self, idx: np.ndarray) -> Samples:
        """The samples idx (m,) int, in that order (extra is not carried: it is per atlas)."""
        return Samples(position=self.position[idx], normal=self.normal[idx], face=self.face[idx],
                       basis=self.basis[idx], texel_xy=self.texel_xy[idx],
                       atlas_size=self.atlas_size)
