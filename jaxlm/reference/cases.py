"""The scenes on which the baker is compared with Mitsuba 3, and the comparison itself.

Shared by tests/bake/test_bake_mitsuba.py and benchmarks/bake_vs_mitsuba.py. Every case but the
curved ones bakes with the denoiser off: it checks the estimator; the curved cases
(tests/bake/test_denoise_mitsuba.py) bake on the default, denoised path (issue 15).
The scenes are the repository's (jaxlm.reference.scenes) and the shared level beside it; a case
that needs a file outside the repository names it (`Case.requires`).
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS
from jaxlm.reference import mitsuba
from jaxlm.reference.scenes import MONASTERY_SCENE, SHARED_LEVEL, YARD_SCENE

DELTA_TOL, SAMPLED_TOL = 0.01, 0.05       # issue 2, section E
SKY = {"type": "sky", "radiance": [0.3, 0.4, 0.6]}
SAMPLED = {"samples": 1024, "denoise": False}


def cornell(**bake) -> tuple[dict, Path]:
    """The built-in `cornell` scene dict (lamp hq+lq, point light lq only)."""
    from jaxlm.baker.builtin import cornell_dict

    d = cornell_dict()
    d["bake"].update(bake)
    return d, Path(".")


def cornell_delta(**bake) -> tuple[dict, Path]:
    """The Cornell box lit by its lq point light only: the lamp is off (radiance 0) but still a
    surface, so hq is black."""
    d, base = cornell(**bake)
    d["lights"][0]["radiance"] = [0.0, 0.0, 0.0]
    return d, base


def yard(extra_lights=(), **bake) -> tuple[dict, Path]:
    """tests/data/mitsuba_yard.json: ground, two boxes, an OBJ wedge; a sun, a point light in
    both configs and one in lq only."""
    d = json.loads(YARD_SCENE.read_text())
    d["lights"] += list(extra_lights)
    d["bake"].update(bake)
    return d, YARD_SCENE.parent


CURVED_OBJECTS = ("sphere", "capsule", "torus", "cylinder")


def _projected_uv(vertices: np.ndarray) -> np.ndarray:
    """(V, 2) float64 texture UVs by spherical projection about the origin: u around y, v from
    the pole. Like a user's asset, their tangent frames turn with the texture, and flip on the
    faces that straddle the u seam (the RNM basis turns with them)."""
    x, y, z = vertices.T
    u = 0.5 + np.arctan2(z, x) / (2 * np.pi)
    v = np.arccos(np.clip(y / np.maximum(np.linalg.norm(vertices, axis=1), 1e-12), -1, 1)) / np.pi
    return np.stack([u, v], axis=1)


def _curved_meshes(folder: Path) -> None:
    """Write CURVED_OBJECTS as OBJ files (trimesh primitives, smooth normals, texture UVs by
    `_projected_uv`) into folder."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    shapes = {"sphere": lambda: trimesh.creation.icosphere(subdivisions=3, radius=0.35),
              "capsule": lambda: trimesh.creation.capsule(height=0.5, radius=0.18, count=[24, 12]),
              "torus": lambda: trimesh.creation.torus(major_radius=0.3, minor_radius=0.1,
                                                      major_sections=32, minor_sections=16),
              "cylinder": lambda: trimesh.creation.cylinder(radius=0.2, height=0.6, sections=32)}
    for name, make in shapes.items():
        path = folder / f"{name}.obj"
        if not path.is_file():
            mesh = make()
            mesh.visual = trimesh.visual.TextureVisuals(uv=_projected_uv(mesh.vertices))
            tmp = path.with_suffix(".tmp.obj")
            mesh.export(tmp, include_normals=True, include_texture=True)
            tmp.replace(path)


def _placed(tx: float, ty: float, tz: float, sx: float = 1.0, *, upright: bool = False) -> list:
    """A 4x4 transform: uniform scale sx, the +z axis turned to +y when upright, then a move."""
    y_up = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float) if upright else np.eye(3)
    m = np.eye(4)
    m[:3, :3] = sx * y_up
    m[:3, 3] = (tx, ty, tz)
    return m.tolist()


def curved(**bake) -> tuple[dict, Path]:
    """Small curved objects (trimesh sphere, capsule, torus, cylinder) on a 3 x 3 floor between
    two walls (y is up), lit by a sun and a sky; the issue-15 kind of scene. The OBJ files are
    written once into a temporary folder, the scene's base."""
    import tempfile

    folder = Path(tempfile.gettempdir()) / "jaxlm-curved-objects"
    _curved_meshes(folder)
    rect = lambda t: {"shape": "rectangle", "transform": t, "albedo": [0.7, 0.68, 0.65]}
    meshes = [
        rect([[1.5, 0, 0, 0], [0, 0, 1, 0], [0, -1.5, 0, 0], [0, 0, 0, 1]]),        # floor, +y
        rect([[1.5, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, -1.5], [0, 0, 0, 1]]),        # back wall, +z
        rect([[0, 0, 1, -1.5], [0, 1, 0, 1], [-1.5, 0, 0, 0], [0, 0, 0, 1]]),       # left wall, +x
        {"path": "sphere.obj", "transform": _placed(-0.6, 0.35, -0.7), "albedo": [0.8, 0.3, 0.2]},
        {"path": "capsule.obj", "transform": _placed(0.5, 0.43, -0.9, upright=True),
         "albedo": [0.3, 0.6, 0.8]},
        {"path": "torus.obj", "transform": _placed(0.4, 0.1, 0.4, upright=True), "albedo": [0.9, 0.8, 0.3]},
        {"path": "cylinder.obj", "transform": _placed(-1.2, 0.3, 0.2, upright=True),
         "albedo": [0.5, 0.8, 0.4]},
    ]
    lights = [{"type": "directional", "direction": [0.5, -1.0, 0.35], "irradiance": [2.5, 2.4, 2.2]},
              {"type": "point", "position": [0.2, 1.1, -0.2], "intensity": [0.8, 0.75, 0.7]},
              dict(SKY)]
    d = {"meshes": meshes, "lights": lights, "bake": {"bounces": 1, **bake}}
    return d, folder


def monastery(**bake) -> tuple[dict, Path]:
    """benchmarks/scenes/monastery.json: the shared 125k-triangle level, a sun and three
    point lights (one lq only)."""
    d = json.loads(MONASTERY_SCENE.read_text())
    d["bake"].update(bake)
    return d, MONASTERY_SCENE.parent


@dataclass(frozen=True)
class Case:
    scene: Callable[[], tuple[dict, Path]]
    tol: float
    slow: bool = False
    requires: Path | None = None      # a file outside the repository the case needs
    ref_spp: int = 1024               # reference samples per texel and effect
    max_texels: int = 1500            # texels compared (a seeded subset)


CASES = {
    "cornell-delta": Case(lambda: cornell_delta(resolution=64, bounces=0, denoise=False), DELTA_TOL),
    "yard-delta": Case(lambda: yard(resolution=64, bounces=0, denoise=False), DELTA_TOL),
    # Mitsuba's path tracer picks one emitter per next-event sample: its indirect light needs
    # 4x the samples of the baker's (NEE to every emitter) to be as quiet.
    "cornell-area-bounce": Case(lambda: cornell(resolution=48, bounces=1, **SAMPLED), SAMPLED_TOL,
                                ref_spp=4096, max_texels=300),
    "yard-sky": Case(lambda: yard([SKY], resolution=48, bounces=0, **SAMPLED), SAMPLED_TOL),
    "cornell-area": Case(lambda: cornell(resolution=48, bounces=0, **SAMPLED), SAMPLED_TOL, slow=True),
    "yard-sky-bounce": Case(lambda: yard([SKY], resolution=48, bounces=1, **SAMPLED), SAMPLED_TOL,
                            slow=True, ref_spp=4096),
    # the default (denoised) path on small curved objects, issue 15
    "curved-64": Case(lambda: curved(resolution=80, samples=64), SAMPLED_TOL, ref_spp=4096,
                      max_texels=400),
    "curved-1024": Case(lambda: curved(resolution=80, samples=1024), SAMPLED_TOL, slow=True,
                        ref_spp=4096, max_texels=400),
    "monastery-delta": Case(lambda: monastery(resolution=512, bounces=0, denoise=False), DELTA_TOL,
                            slow=True, requires=SHARED_LEVEL),
}


def bake_case(name: str, **bake) -> Baked:
    """Bake case `name` (bake settings overridden by `bake`)."""
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import scene_from_dict

    d, base = CASES[name].scene()
    d = copy.deepcopy(d)
    d["bake"].update(bake)
    return bake_scene(scene_from_dict(d, base), progress=False, log=None).baked()


def subset(n: int, size: int, seed: int = 0) -> np.ndarray:
    """A seeded, sorted subset of range(n) of at most `size` texels."""
    if n <= size:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size, replace=False))


def error_stats(baker: np.ndarray, ref: np.ndarray, dark: float = 1e-3) -> tuple[float, float, float]:
    """(median, 90th percentile) of |baker - ref| / ref over every lit entry (ref above
    `dark` x its channel's mean) of b_k arrays (n, 3, 3), and the bias Σ baker / Σ ref - 1."""
    baker, ref = np.asarray(baker, np.float64), np.asarray(ref, np.float64)
    lit = ref > dark * np.maximum(ref.mean(axis=0), 1e-30)
    rel = np.abs(baker - ref)[lit] / ref[lit]
    return float(np.median(rel)), float(np.percentile(rel, 90)), float(baker.sum() / ref.sum() - 1)


@dataclass
class ConfigResult:
    comparison: mitsuba.Comparison
    baker: np.ndarray          # (n, 3, 3) float64
    reference: np.ndarray      # (n, 3, 3) float64
    seconds: float             # reference time


def evaluate(baked: Baked, idx: np.ndarray, spp: int, seed: int = 1) -> dict[str, ConfigResult]:
    """Per config: the baker's b_k at texels `idx` against Mitsuba's."""
    out = {}
    for config in CONFIGS:
        start = time.perf_counter()
        ref = mitsuba.reference_irradiance(baked, config, idx, spp=spp, seed=seed)
        seconds = time.perf_counter() - start
        got = mitsuba.baked_basis(baked.texels[idx], config)
        out[config] = ConfigResult(mitsuba.compare(got, ref), got, ref, seconds)
    return out
