"""Scene files: parse and validate the scene JSON and load its meshes; built-in scenes by name.

The format (units and meanings are Mitsuba 3's)::

    {"meshes": [{"path": "level.obj",          # OBJ / PLY / GLB / STL, relative to the scene file
                 "transform": [[...4x4...]],   # optional, row-major, column vectors: p' = T p
                 "albedo": [r, g, b]},         # optional; default: the file's material colour, else 0.8
                {"shape": "rectangle" | "cube", "transform": ..., "albedo": ...}],
                                               # Mitsuba's primitives: [-1,1]^2 at z=0 (normal +z), [-1,1]^3
     "lights": [{"type": "directional", "direction": [x, y, z], "irradiance": [r, g, b]},
                {"type": "point", "position": [x, y, z], "intensity": [r, g, b]},
                {"type": "rect", "transform": [[...4x4...]], "radiance": [r, g, b], "albedo": [r, g, b]},
                {"type": "sky", "radiance": [r, g, b]}],
                # every light may carry "configs": a subset of ["hq", "lq"] (default both)
     "bake": {"resolution": 1024 | "texels_per_unit": 8.0, "bounces": 0, "samples": 64,
              "seed": 0, "denoise": true, "noise_target": 0.01}}   # noise_target: optional

`direction` is the way a directional light travels. A rect light maps [-1,1]^2 of the local
z=0 plane to the world and emits toward n = normalize(T[:3,0] x T[:3,1]) (local +z for a
rotation) only. As in Mitsuba, where an area emitter is always attached to a shape, a rect
light is also a surface of the scene: two triangles facing n, with the light's `albedo`
(default 0.5, Mitsuba's default diffuse), that occlude every light and reflect indirect light.
Its faces are marked in `Scene.face_light` (and in baked.npz as `mesh_light`), so a reference
renderer can replace exactly those faces by its own emitter shape. A light in only one config
is still a surface in both: the lamp is there, switched off.

Meshes are concatenated into one world-space triangle soup (`jaxlm.baker.types.Scene`). A transform
with a negative determinant reverses the winding so that face normals still point outward.
Per-corner shading normals come from the file's vertex normals when it has them, else from
angle-weighted vertex normals that are used only where they lie within 30 degrees of the face
normal (hard edges stay flat; boxes stay flat): jaxlm.baker.normals.

The built-in scenes (jaxlm.baker.builtin) are scene dicts in this format; `load_scene` takes
their names too.

`load_scene` also accepts a bare mesh file (.obj, .ply, .glb, .gltf, .stl): it is baked under
one sun (directional, irradiance 3 W/m^2, travelling along normalize(-0.3, -1, -0.2), y up)
with the default settings.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from jaxlm.baker.builtin import BUILTIN_SCENES
from jaxlm.baker.normals import corner_normals
from jaxlm.baker.transforms import rotate
from jaxlm.baker.types import BakeSettings, Light, Scene
from jaxlm.contracts.errors import JaxlmError

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl")
LIGHT_COLOR_KEY = {"directional": "irradiance", "point": "intensity", "rect": "radiance", "sky": "radiance"}
LIGHT_KEYS = {
    "directional": {"type", "direction", "irradiance", "configs"},
    "point": {"type", "position", "intensity", "configs"},
    "rect": {"type", "transform", "radiance", "albedo", "configs"},
    "sky": {"type", "radiance", "configs"},
}
MESH_KEYS = {"path", "shape", "transform", "albedo"}
MIN_RESOLUTION = 8   # two BC blocks a side: below it no chart gets a useful texel
MAX_RESOLUTION = 16384
MAX_SAMPLES = 1 << 20   # per texel: far beyond any useful bake, and it bounds a work item's memory
MAX_BOUNCES = 32
BAKE_KEYS = {"resolution", "texels_per_unit", "bounces", "samples", "seed", "denoise",
             "noise_target"}
TOP_KEYS = {"meshes", "lights", "bake"}
DEFAULT_ALBEDO = 0.8
DEFAULT_LIGHT_ALBEDO = 0.5


def builtin_scene(name: str) -> Scene:
    """A built-in scene by name (`cornell`); Scene.name records it."""
    if name not in BUILTIN_SCENES:
        raise JaxlmError(f"unknown built-in scene '{name}' (known: {', '.join(BUILTIN_SCENES)})")
    return dataclasses.replace(scene_from_dict(BUILTIN_SCENES[name](), base_dir=Path(".")), name=name)


def load_scene(path_or_name: str | Path) -> Scene:
    """A built-in scene name, a scene .json file, or a bare mesh file -> Scene."""
    text = str(path_or_name)
    if text in BUILTIN_SCENES:
        return builtin_scene(text)
    path = Path(text)
    if path.suffix.lower() in MESH_SUFFIXES:
        sun = {"type": "directional", "direction": [-0.3, -1.0, -0.2], "irradiance": [3.0, 3.0, 3.0]}
        return scene_from_dict({"meshes": [{"path": path.name}], "lights": [sun]}, base_dir=path.parent)
    if not path.is_file():
        hint = f" (built-in scenes: {', '.join(BUILTIN_SCENES)})" if path.suffix == "" else ""
        raise JaxlmError(f"{path}: no such scene file{hint}")
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise JaxlmError(f"{path}: malformed JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except RecursionError:
        raise JaxlmError(f"{path}: JSON nested too deeply to be a scene") from None
    except (OSError, UnicodeDecodeError) as e:
        raise JaxlmError(f"{path}: cannot read ({e})") from None
    try:
        scene = scene_from_dict(d, base_dir=path.parent)
    except JaxlmError as e:
        raise JaxlmError(f"{path}: {e}") from None
    return dataclasses.replace(scene, sources=(str(path), *scene.sources))


def with_settings(scene: Scene, **overrides: Any) -> Scene:
    """The scene with some bake settings replaced (None values are ignored), re-validated.

    Setting `resolution` clears `texels_per_unit` and vice versa. `source_json` follows.
    """
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if "resolution" in overrides:
        overrides["texels_per_unit"] = None
    if "texels_per_unit" in overrides:
        overrides.setdefault("resolution", None)
    raw = {k: v for k, v in dataclasses.asdict(dataclasses.replace(scene.settings, **overrides)).items()
           if v is not None}
    settings = _parse_settings(raw)
    d = json.loads(scene.source_json) if scene.source_json else {}
    d["bake"] = _settings_dict(settings)
    return dataclasses.replace(scene, settings=settings, source_json=json.dumps(d))


# --- validation helpers -------------------------------------------------------------------

def _check_keys(d: Any, allowed: set[str], where: str) -> None:
    if not isinstance(d, dict):
        raise JaxlmError(f"{where}: expected an object, got {type(d).__name__}")
    for key in d:
        if key not in allowed:
            raise JaxlmError(f"{where}.{key}: unknown key (allowed: {', '.join(sorted(allowed))})"
                             if where else f"{key}: unknown key (allowed: {', '.join(sorted(allowed))})")


def _albedo(value: Any, where: str) -> np.ndarray:
    """A diffuse reflectance: 3 numbers in [0, 1] -> (3,) float64."""
    albedo = _vector(value, where, nonnegative=True)
    if (albedo > 1).any():
        raise JaxlmError(f"{where}: must lie in [0, 1], got {value!r}")
    return albedo


def _vector(value: Any, where: str, *, nonnegative: bool = False) -> np.ndarray:
    """A list of 3 finite numbers -> (3,) float64."""
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
        raise JaxlmError(f"{where}: expected a list of 3 numbers, got {value!r}")
    v = np.asarray(value, dtype=np.float64)
    if not np.isfinite(v).all():
        raise JaxlmError(f"{where}: holds NaN or Inf: {value!r}")
    if nonnegative and (v < 0).any():
        raise JaxlmError(f"{where}: must not be negative, got {value!r}")
    return v


def _matrix(value: Any, where: str) -> np.ndarray:
    """A 4x4 list of finite numbers, affine (last row 0 0 0 1), invertible -> (4, 4) float64."""
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise JaxlmError(f"{where}: expected a 4x4 list of numbers") from None
    if m.shape != (4, 4):
        raise JaxlmError(f"{where}: expected a 4x4 matrix, got shape {m.shape}")
    if not np.isfinite(m).all():
        raise JaxlmError(f"{where}: holds NaN or Inf")
    if not np.allclose(m[3], (0, 0, 0, 1)):
        raise JaxlmError(f"{where}: last row must be [0, 0, 0, 1], got {m[3].tolist()}")
    return m


def _number(d: dict, key: str, where: str, kind: type, *, minimum: float, default: Any,
            maximum: float | None = None) -> Any:
    if key not in d:
        return default
    v = d[key]
    ok = isinstance(v, (int, float)) if kind is float else isinstance(v, int)
    if isinstance(v, bool) or not ok or (kind is float and not math.isfinite(v)):
        raise JaxlmError(f"{where}.{key}: expected {'a number' if kind is float else 'an integer'}, got {v!r}")
    if v < minimum or (kind is float and v <= 0):
        need = f"at least {minimum}" if minimum > 1 else "positive" if minimum > 0 or kind is float else ">= 0"
        raise JaxlmError(f"{where}.{key}: must be {need}, got {v!r}")
    if maximum is not None and v > maximum:
        raise JaxlmError(f"{where}.{key}: at most {maximum}, got {v!r}")
    return kind(v)


def _parse_configs(light: dict, where: str) -> tuple[str, ...]:
    configs = light.get("configs", ["hq", "lq"])
    if (not isinstance(configs, list) or not configs or len(set(configs)) != len(configs)
            or not all(c in ("hq", "lq") for c in configs)):
        raise JaxlmError(f"{where}.configs: expected a non-empty subset of [\"hq\", \"lq\"], got {configs!r}")
    return tuple(c for c in ("hq", "lq") if c in configs)


def _parse_light(d: Any, where: str) -> Light:
    if not isinstance(d, dict):
        raise JaxlmError(f"{where}: expected an object, got {type(d).__name__}")
    kind = d.get("type")
    if kind not in LIGHT_KEYS:
        raise JaxlmError(f"{where}.type: unknown light type {kind!r} (known: {', '.join(LIGHT_KEYS)})")
    _check_keys(d, LIGHT_KEYS[kind], where)
    color_key = LIGHT_COLOR_KEY[kind]
    if color_key not in d:
        raise JaxlmError(f"{where}: a {kind} light needs '{color_key}'")
    color = _vector(d[color_key], f"{where}.{color_key}", nonnegative=True)
    configs = _parse_configs(d, where)
    if kind == "directional":
        if "direction" not in d:
            raise JaxlmError(f"{where}: a directional light needs 'direction'")
        direction = _vector(d["direction"], f"{where}.direction")
        norm = np.linalg.norm(direction)
        if norm == 0:
            raise JaxlmError(f"{where}.direction: must not be the zero vector")
        return Light(kind, color, configs, direction=direction / norm)
    if kind == "point":
        if "position" not in d:
            raise JaxlmError(f"{where}: a point light needs 'position'")
        return Light(kind, color, configs, position=_vector(d["position"], f"{where}.position"))
    if kind == "rect":
        if "transform" not in d:
            raise JaxlmError(f"{where}: a rect light needs 'transform'")
        t = _matrix(d["transform"], f"{where}.transform")
        if np.linalg.norm(np.cross(t[:3, 0], t[:3, 1])) == 0:
            raise JaxlmError(f"{where}.transform: maps the rectangle to zero area")
        if "albedo" in d:
            _albedo(d["albedo"], f"{where}.albedo")
        return Light(kind, color, configs, transform=t)
    return Light(kind, color, configs)


def _parse_settings(d: Any, where: str = "bake") -> BakeSettings:
    _check_keys(d, BAKE_KEYS, where)
    if "resolution" in d and "texels_per_unit" in d:
        raise JaxlmError(f"{where}: give either 'resolution' or 'texels_per_unit', not both")
    default = BakeSettings()
    tpu = _number(d, "texels_per_unit", where, float, minimum=0, default=None)
    resolution = _number(d, "resolution", where, int, minimum=MIN_RESOLUTION, maximum=MAX_RESOLUTION,
                         default=None if tpu else default.resolution)
    denoise = d.get("denoise", default.denoise)
    if not isinstance(denoise, bool):
        raise JaxlmError(f"{where}.denoise: expected true or false, got {denoise!r}")
    return BakeSettings(
        resolution=resolution, texels_per_unit=tpu,
        bounces=_number(d, "bounces", where, int, minimum=0, maximum=MAX_BOUNCES, default=default.bounces),
        samples=_number(d, "samples", where, int, minimum=1, maximum=MAX_SAMPLES, default=default.samples),
        seed=_number(d, "seed", where, int, minimum=0, maximum=2 ** 32 - 1, default=default.seed),
        denoise=denoise,
        noise_target=_number(d, "noise_target", where, float, minimum=0, default=None))


def _settings_dict(s: BakeSettings) -> dict:
    return {k: v for k, v in dataclasses.asdict(s).items() if v is not None}


# --- geometry -----------------------------------------------------------------------------

@dataclasses.dataclass
class _Part:
    """One mesh of the scene in world space (float64), before concatenation."""

    vertices: np.ndarray            # (V, 3)
    faces: np.ndarray               # (F, 3) int64
    albedo: np.ndarray              # (F, 3)
    tex_uv: np.ndarray              # (V, 2), NaN when absent
    vertex_normals: np.ndarray | None   # (V, 3) from the file, or None
    light: int = -1


def _primitive(shape: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mitsuba's rectangle ([-1,1]^2, z=0, normal +z) or cube ([-1,1]^3, outward normals).

    Returns vertices (V, 3), faces (F, 3) int64, texture uv (V, 2) in [0, 1]."""
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)
    uv = (quad[:, :2] + 1) / 2
    faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    if shape == "rectangle":
        return quad, faces, uv
    # Six faces: the +z quad moved to z=1 and rotated onto each axis direction.
    rotations = [rotate("x", 0), rotate("x", 180), rotate("y", 90), rotate("y", -90),
                 rotate("x", -90), rotate("x", 90)]
    verts = [(r[:3, :3] @ (quad + [0, 0, 1]).T).T for r in rotations]
    return (np.concatenate(verts), np.concatenate([faces + 4 * i for i in range(6)]),
            np.tile(uv, (6, 1)))


def _material_albedo(geometry) -> np.ndarray:
    """(F, 3) albedo from a trimesh geometry's visual: face colours, else the material's
    main colour, else DEFAULT_ALBEDO."""
    n = len(geometry.faces)
    visual = geometry.visual
    kind = getattr(visual, "kind", None)
    if kind in ("face", "vertex"):
        return np.asarray(visual.face_colors[:, :3], dtype=np.float64) / 255.0
    material = getattr(visual, "material", None)
    color = getattr(material, "main_color", None) if material is not None else None
    if color is not None:
        return np.tile(np.asarray(color[:3], dtype=np.float64) / 255.0, (n, 1))
    return np.full((n, 3), DEFAULT_ALBEDO)


def _load_mesh_file(path: Path, where: str) -> list[_Part]:
    """All geometries of a mesh file, with their scene-graph transforms applied."""
    import trimesh

    if not path.is_file():
        raise JaxlmError(f"{where}.path: mesh file not found: {path}")
    try:
        loaded = trimesh.load(path, force="scene", process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise JaxlmError(f"{where}.path: cannot load mesh {path}: {e}") from None
    parts = []
    for node in loaded.graph.nodes_geometry:
        matrix, name = loaded.graph[node]
        g = loaded.geometry[name]
        if not isinstance(g, trimesh.Trimesh) or len(g.faces) == 0:
            continue
        uv = getattr(g.visual, "uv", None)
        v = np.asarray(g.vertices, dtype=np.float64)
        tex_uv = (np.asarray(uv, dtype=np.float64) if uv is not None and len(uv) == len(v)
                  else np.full((len(v), 2), np.nan))
        # Normals the file provided sit in trimesh's cache (computed ones would appear lazily).
        normals = g._cache.cache.get("vertex_normals")
        part = _Part(v, np.asarray(g.faces, dtype=np.int64), _material_albedo(g), tex_uv,
                     None if normals is None else np.asarray(normals, dtype=np.float64))
        parts.append(part if np.allclose(matrix, np.eye(4)) else _transform_part(part, matrix))
    if not parts:
        raise JaxlmError(f"{where}.path: mesh {path} has no faces")
    return parts


def _transform_part(part: _Part, t: np.ndarray) -> _Part:
    """Apply p' = T p; normals by the inverse transpose; flip winding if det < 0."""
    linear = t[:3, :3]
    det = np.linalg.det(linear)
    if det == 0:
        raise JaxlmError("transform is singular")
    vertices = part.vertices @ linear.T + t[:3, 3]
    faces = part.faces[:, ::-1].copy() if det < 0 else part.faces
    normals = None if part.vertex_normals is None else part.vertex_normals @ np.linalg.inv(linear)
    return dataclasses.replace(part, vertices=vertices, faces=faces, vertex_normals=normals)


def _parse_mesh(d: Any, where: str, base_dir: Path) -> list[_Part]:
    _check_keys(d, MESH_KEYS, where)
    if ("path" in d) == ("shape" in d):
        raise JaxlmError(f"{where}: give exactly one of 'path' or 'shape'")
    if "shape" in d:
        if d["shape"] not in ("rectangle", "cube"):
            raise JaxlmError(f"{where}.shape: unknown shape {d['shape']!r} (known: rectangle, cube)")
        v, f, uv = _primitive(d["shape"])
        parts = [_Part(v, f, np.full((len(f), 3), DEFAULT_ALBEDO), uv, None)]
    else:
        if not isinstance(d["path"], str):
            raise JaxlmError(f"{where}.path: expected a string, got {d['path']!r}")
        parts = _load_mesh_file(base_dir / d["path"], where)
    if "transform" in d:
        t = _matrix(d["transform"], f"{where}.transform")
        try:
            parts = [_transform_part(p, t) for p in parts]
        except JaxlmError as e:
            raise JaxlmError(f"{where}.transform: {e}") from None
    if "albedo" in d:
        albedo = _albedo(d["albedo"], f"{where}.albedo")
        parts = [dataclasses.replace(p, albedo=np.tile(albedo, (len(p.faces), 1))) for p in parts]
    for p in parts:
        if not np.isfinite(p.vertices).all():
            raise JaxlmError(f"{where}: vertices hold NaN or Inf")
    return parts


def _rect_part(light: Light, albedo: np.ndarray, index: int) -> _Part:
    """The emitting quad of a rect light as two triangles facing its emission normal."""
    v, f, uv = _primitive("rectangle")
    part = _Part(v, f, np.tile(albedo, (2, 1)), uv, None, light=index)
    t = light.transform
    part = dataclasses.replace(part, vertices=v @ t[:3, :3].T + t[:3, 3])
    # The rectangle's winding faces cross(T e_x, T e_y), the emission normal, for any T.
    return part


def _concatenate(parts: list[_Part]) -> dict[str, np.ndarray]:
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    normals = [corner_normals(p.vertices, p.faces, p.vertex_normals) for p in parts]
    return {
        "vertices": np.concatenate([p.vertices for p in parts]),
        "faces": np.concatenate([p.faces + o for p, o in zip(parts, offsets)]),
        "albedo": np.concatenate([p.albedo for p in parts]),
        "tex_uv": np.concatenate([p.tex_uv for p in parts]),
        "corner_normals": np.concatenate(normals),
        "face_light": np.concatenate([np.full(len(p.faces), p.light, dtype=np.int64) for p in parts]),
    }


def scene_from_dict(d: Any, base_dir: Path | str) -> Scene:
    """Validate a scene dict (the parsed JSON) and load its meshes; mesh paths are relative
    to base_dir. Raises JaxlmError naming the offending key."""
    base_dir = Path(base_dir)
    _check_keys(d, TOP_KEYS, "")
    meshes = d.get("meshes")
    if not isinstance(meshes, list) or not meshes:
        raise JaxlmError("meshes: expected a non-empty list of meshes")
    lights_raw = d.get("lights", [])
    if not isinstance(lights_raw, list):
        raise JaxlmError("lights: expected a list")
    lights = tuple(_parse_light(l, f"lights[{i}]") for i, l in enumerate(lights_raw))
    settings = _parse_settings(d.get("bake", {}))
    parts = [p for i, m in enumerate(meshes) for p in _parse_mesh(m, f"meshes[{i}]", base_dir)]
    for i, (raw, light) in enumerate(zip(lights_raw, lights)):
        if light.type == "rect":
            albedo = np.asarray(raw.get("albedo", [DEFAULT_LIGHT_ALBEDO] * 3), dtype=np.float64)
            parts.append(_rect_part(light, albedo, i))
    soup = _concatenate(parts)
    with np.errstate(over="ignore"):  # baked.npz stores float32: the scene must fit it
        if not np.isfinite(soup["vertices"].astype(np.float32)).all():
            raise JaxlmError("meshes: vertices hold NaN or Inf, or lie beyond float32's range after "
                             "their transforms")
    has_uv = bool(np.isfinite(soup["tex_uv"]).all(axis=1).any())
    canonical = {"meshes": meshes, "lights": lights_raw, "bake": _settings_dict(settings)}
    return Scene(vertices=soup["vertices"], faces=soup["faces"], albedo=soup["albedo"],
                 tex_uv=soup["tex_uv"] if has_uv else None, lights=lights, settings=settings,
                 source_json=json.dumps(canonical), corner_normals=soup["corner_normals"],
                 sources=tuple(str(base_dir / m["path"]) for m in meshes if "path" in m),
                 face_light=soup["face_light"])
