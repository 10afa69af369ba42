"""Small hand-built scenes and samples for the lighting tests (no dependency on the geometry code).

A ground quad [-1,1]² at z=0 (normal +z), optionally with a box occluder above its centre,
sampled on a regular grid of texels at z=0 with the RNM basis in the (x, y, z) tangent frame.
"""

from __future__ import annotations

import numpy as np

from jaxlm.baker.types import BakeSettings, Light, Samples, Scene

RNM = np.array([[0.81649661, 0.0, 0.57735026],
                [-0.40824822, 0.70710677, 0.57735026],
                [-0.40824822, -0.70710677, 0.57735026]])


def quad(size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The ground quad [-size, size]² at z=0, counter-clockwise from above (normal +z)."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64) * size
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned closed box as 12 outward-facing triangles."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def merge(*meshes) -> tuple[np.ndarray, np.ndarray]:
    vs, fs, base = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + base)
        base += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def make_scene(lights, *, occluder: bool = False, scale: float = 1.0, albedo: float = 0.5,
               bounces: int = 0, samples: int = 16, seed: int = 0, extra=()) -> Scene:
    meshes = [quad()]
    if occluder:
        meshes.append(box((-0.25, -0.25, 0.5), (0.25, 0.25, 0.75)))
    meshes.extend(extra)
    v, f = merge(*meshes)
    return Scene(vertices=v * scale, faces=f, albedo=np.full((len(f), 3), albedo),
                 tex_uv=None, lights=tuple(lights),
                 settings=BakeSettings(bounces=bounces, samples=samples, seed=seed))


def grid_samples(side: int = 16, *, extent: float = 0.95, scale: float = 1.0) -> Samples:
    """side² texels on the ground quad, z=0, normal +z."""
    t = (np.arange(side) + 0.5) / side * 2 * extent - extent
    x, y = np.meshgrid(t, t, indexing="xy")
    n = side * side
    position = np.stack([x.ravel(), y.ravel(), np.zeros(n)], axis=1) * scale
    normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    basis = np.tile(RNM, (n, 1, 1))
    xy = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="xy"), -1).reshape(-1, 2)
    return Samples(position=position, normal=normal, face=np.zeros(n, np.int64), basis=basis,
                   texel_xy=xy.astype(np.int32), atlas_size=(side, side))


def sun(direction=(0.3, 0.2, -1.0), irradiance=(1.0, 2.0, 3.0), configs=("hq", "lq")) -> Light:
    d = np.asarray(direction, float)
    return Light(type="directional", color=np.asarray(irradiance, float), configs=configs,
                 direction=d / np.linalg.norm(d))


def point(position=(0.2, -0.1, 1.5), intensity=(2.0, 1.0, 0.5), configs=("hq", "lq")) -> Light:
    return Light(type="point", color=np.asarray(intensity, float), configs=configs,
                 position=np.asarray(position, float))


def sky(radiance=(0.5, 0.7, 1.0), configs=("hq", "lq")) -> Light:
    return Light(type="sky", color=np.asarray(radiance, float), configs=configs)


def rect(centre=(0.0, 0.0, 1.0), half=0.25, radiance=(4.0, 4.0, 4.0), configs=("hq", "lq"),
         facing_down=True) -> Light:
    """A square light of half-side `half` at `centre`, emitting down (-z) by default."""
    t = np.eye(4)
    t[:3, :3] = np.diag([half, -half if facing_down else half, -1.0 if facing_down else 1.0])
    t[:3, 3] = centre
    return Light(type="rect", color=np.asarray(radiance, float), configs=configs, transform=t)
