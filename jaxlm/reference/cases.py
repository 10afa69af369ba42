"""The scenes on which the baker is compared with Mitsuba 3, and the comparison itself.

Shared by tests/bake/test_bake_mitsuba.py and benchmarks/bake_vs_mitsuba.py. Every case but the
curved and cluttered ones bakes with the denoiser off: it checks the estimator; those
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


def _write_meshes(folder: Path, shapes: dict[str, Callable]) -> None:
    """Write each shapes[name]() (a trimesh.Trimesh) as folder/name.obj, with smooth normals and
    texture UVs by `_projected_uv`, unless it is there already (written whole, then renamed)."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    for name, make in shapes.items():
        path = folder / f"{name}.obj"
        if not path.is_file():
            mesh = make()
            mesh.visual = trimesh.visual.TextureVisuals(uv=_projected_uv(mesh.vertices))
            tmp = path.with_suffix(".tmp.obj")
            mesh.export(tmp, include_normals=True, include_texture=True)
            tmp.replace(path)


def _curved_meshes(folder: Path) -> None:
    """Write CURVED_OBJECTS (trimesh primitives) into folder (`_write_meshes`)."""
    import trimesh

    _write_meshes(folder, {
        "sphere": lambda: trimesh.creation.icosphere(subdivisions=3, radius=0.35),
        "capsule": lambda: trimesh.creation.capsule(height=0.5, radius=0.18, count=[24, 12]),
        "torus": lambda: trimesh.creation.torus(major_radius=0.3, minor_radius=0.1,
                                                major_sections=32, minor_sections=16),
        "cylinder": lambda: trimesh.creation.cylinder(radius=0.2, height=0.6, sections=32)})


def _lumpy(radius, scale, bumps: float, seed: int, subdivisions: int = 3):
    """An irregular closed mesh: an icosphere of `radius` scaled per axis by scale (3,), its
    vertices pushed in or out along their direction by a smooth seeded field of relative
    amplitude `bumps` (a sum of three random low-frequency cosines)."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    rng = np.random.default_rng(seed)
    unit = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    field = sum(np.cos(unit @ rng.normal(size=3) * 2.5 + rng.uniform(0, 2 * np.pi)) for _ in range(3)) / 3
    mesh.vertices = mesh.vertices * (1 + bumps * field)[:, None] * np.asarray(scale, float)
    return mesh


def _duck():
    """A duck-like lumpy body with a lumpy head above its front (one mesh, seeded)."""
    import trimesh

    body = _lumpy(0.22, (1.3, 0.8, 1.0), 0.12, seed=15)
    head = _lumpy(0.11, (1.0, 1.0, 1.0), 0.1, seed=16, subdivisions=2)
    head.apply_translation((0.2, 0.2, 0.0))
    return trimesh.util.concatenate([body, head])


def _toy_brick():
    """A 2 x 4 toy brick: a 0.32 x 0.1 x 0.16 box with eight studs on top."""
    import trimesh

    parts = [trimesh.creation.box(extents=(0.32, 0.1, 0.16))]
    for i in range(4):
        for j in range(2):
            stud = trimesh.creation.cylinder(radius=0.025, height=0.03, sections=12)
            stud.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))
            stud.apply_translation((-0.12 + 0.08 * i, 0.065, -0.04 + 0.08 * j))
            parts.append(stud)
    return trimesh.util.concatenate(parts)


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


CLUTTERED_OBJECTS = {"duck": _duck, "brick": _toy_brick, "ball": lambda: _lumpy(0.16, (1, 1, 1), 0.0, seed=0),
                     "pebble": lambda: _lumpy(0.12, (1.4, 0.6, 1.0), 0.2, seed=17)}
WALL = 1.5            # the floor spans x, z in [-WALL, WALL]; the walls stand at x = -WALL, z = -WALL


def _resting(name: str, x: float | None = None, z: float | None = None, *, left_gap: float | None = None,
             back_gap: float | None = None, lift: float = 0.003) -> list:
    """The transform that stands CLUTTERED_OBJECTS[name] on the floor (its lowest point `lift`
    above it) with its centre at x (or its side `left_gap` from the left wall) and z (or its
    back `back_gap` from the back wall)."""
    lo, hi = CLUTTERED_OBJECTS[name]().bounds
    tx = -WALL + left_gap - lo[0] if x is None else x - (lo[0] + hi[0]) / 2
    tz = -WALL + back_gap - lo[2] if z is None else z - (lo[2] + hi[2]) / 2
    return _placed(tx, lift - lo[1], tz)


def cluttered(**bake) -> tuple[dict, Path]:
    """The harder issue-15 scene: small irregular objects close to the walls and to each other
    (a lumpy duck 3 cm from the back wall, a toy brick 1 cm from the left wall, a ball in the
    corner between them, a flat lumpy pebble beside the duck) standing on the floor of `curved`
    between its two walls (y up; the first 6 faces), under a low sun, a point light just above
    them and a sky: contact shadows, sky occlusion gradients in the corner and under the
    objects, light bounced between them and the walls. The OBJ files are written once into a
    temporary folder, the scene's base."""
    import tempfile

    folder = Path(tempfile.gettempdir()) / "jaxlm-cluttered-objects"
    _write_meshes(folder, CLUTTERED_OBJECTS)
    d, _ = curved()
    d["meshes"] = d["meshes"][:3] + [
        {"path": "duck.obj", "transform": _resting("duck", x=-0.2, back_gap=0.03), "albedo": [0.85, 0.7, 0.2]},
        {"path": "brick.obj", "transform": _resting("brick", left_gap=0.01, z=-0.4), "albedo": [0.8, 0.15, 0.1]},
        {"path": "ball.obj", "transform": _resting("ball", left_gap=0.04, back_gap=0.04), "albedo": [0.2, 0.4, 0.8]},
        {"path": "pebble.obj", "transform": _resting("pebble", x=-0.72, z=-1.0), "albedo": [0.5, 0.5, 0.45]},
    ]
    d["lights"] = [{"type": "directional", "direction": [-0.8, -0.45, -0.4], "irradiance": [2.5, 2.4, 2.2]},
                   {"type": "point", "position": [-0.7, 0.7, -0.6], "intensity": [0.5, 0.47, 0.44]},
                   dict(SKY)]
    d["bake"] = {"bounces": 1, **bake}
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
    # Mitsuba's path tracer picks one emitter per next-event sample, with no weighting by the
    # light's irradiance at the vertex (the baker's bounce vertices weigh by it): its indirect
    # light gets 4x the baker's samples, so its noise stays below the baker's.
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
    "cluttered-64": Case(lambda: cluttered(resolution=96, samples=64), SAMPLED_TOL, slow=True,
                         ref_spp=4096, max_texels=400),
    "cluttered-1024": Case(lambda: cluttered(resolution=96, samples=1024), SAMPLED_TOL, slow=True,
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
