""""Only lighting" views of a baked scene, as a game shows its lightmap.

Embree primary rays hit the baked mesh; the hit triangle's barycentrics interpolate the
lightmap UV; the nearest atlas texel gives three RNM basis irradiances b0, b1, b2 (from the
original texels or from the decoded optimized textures), and they are combined with the
surface normal the way Half-Life 2's shaders do. The result is tone-mapped to 8-bit sRGB.

The pieces compose: `trace_view` (rays → texel per pixel) runs once, then `shade` turns any
per-texel lighting into an image, so before/after/diff views share one trace and one exposure.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from jaxlm.errors import JaxlmError
from jaxlm.io import CONFIGS, MAPS, atomic_path, check_finite, load_npz

BACKGROUND = np.array([24, 24, 32], np.uint8)   # misses: dark blue-grey, unlike any unlit wall
DIFF_RED = np.array([1.0, 0.0, 0.0], np.float32)
DIFF_MODES = ("merged", "error")
MESH_KEYS = {"mesh_vertices": (None, 3), "mesh_faces": (None, 3), "mesh_uv": (None, 2)}


# ----------------------------------------------------------------------------- cameras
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


def scene_name(baked: dict) -> str | None:
    """The built-in scene that baked['scene_json'] is, if any: a "name" key, or meshes and
    lights equal to a built-in scene's (bake settings such as the resolution may differ)."""
    from bake.scene import BUILTIN_SCENES

    try:
        scene = json.loads(str(np.asarray(baked.get("scene_json", ""))[()]))
    except json.JSONDecodeError:
        return None
    if not isinstance(scene, dict):
        return None
    if isinstance(scene.get("name"), str):
        return scene["name"]
    for name, make in BUILTIN_SCENES.items():
        builtin = json.loads(json.dumps(make()))
        if all(scene.get(key) == builtin[key] for key in ("meshes", "lights")):
            return name
    return None


def default_camera(baked: dict, size: tuple[int, int] = (1, 1)) -> Camera:
    """The built-in scene's camera (cornell: Mitsuba's), else `auto_camera` of the mesh
    for an image of `size` (W, H)."""
    return (BUILTIN_CAMERAS.get(scene_name(baked))
            or auto_camera(baked["mesh_vertices"], aspect=size[0] / size[1]))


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


# ----------------------------------------------------------------------------- tracing
def trace_primary(vertices: np.ndarray, faces: np.ndarray, origins: np.ndarray,
                  dirs: np.ndarray, *, threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Closest hits with the baker's Embree tracer: prim int32 (P,) (-1 on a miss) and
    barycentrics float32 (P, 2) = (u, v) with hit = (1-u-v)·v0 + u·v1 + v·v2.

    Chunks run on the tracer's thread pool (embreex releases the GIL while tracing).
    """
    from bake.trace import CHUNK_RAYS, Tracer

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


def atlas_index(texel_xy: np.ndarray, atlas_size: np.ndarray) -> np.ndarray:
    """Texel row index per atlas pixel, int32 (H, W), every pixel filled.

    Pixels that no sample covers take the index of the nearest covered pixel (Euclidean, via
    scipy's distance transform), as bilinear-free dilation would, so a hit that lands in a
    chart's gutter still reads its own chart's edge.
    """
    width, height = (int(s) for s in atlas_size)
    index = np.full((height, width), -1, np.int32)
    index[texel_xy[:, 1], texel_xy[:, 0]] = np.arange(len(texel_xy), dtype=np.int32)
    empty = index < 0
    if empty.all():
        raise JaxlmError("baked data has no texels to render")
    if empty.any():
        nearest = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
        index = index[nearest[0], nearest[1]]
    return index


@dataclass(frozen=True)
class View:
    """One traced view: texel (H, W) int64 row of baked texels seen by each pixel, -1 on a
    miss; face (H, W) int64 the mesh triangle hit, -1 on a miss."""

    texel: np.ndarray
    face: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.texel >= 0


def check_render_inputs(baked: dict) -> None:
    """Raise JaxlmError unless `baked` holds a renderable mesh and the texel frame data."""
    for key, shape in {**MESH_KEYS, "basis": (None, 3, 3), "normal": (None, 3)}.items():
        if key not in baked:
            raise JaxlmError(f"baked data lacks '{key}', needed to render")
        arr = np.asarray(baked[key])
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
            raise JaxlmError(f"baked '{key}' has shape {arr.shape}, expected {shape}")
    faces, n_vertices = np.asarray(baked["mesh_faces"]), len(baked["mesh_vertices"])
    if len(faces) == 0:
        raise JaxlmError("baked mesh has no faces")
    if len(baked["mesh_uv"]) != n_vertices:
        raise JaxlmError(f"baked 'mesh_uv' has {len(baked['mesh_uv'])} rows, "
                         f"'mesh_vertices' has {n_vertices}")
    if faces.min() < 0 or faces.max() >= n_vertices:
        raise JaxlmError("baked 'mesh_faces' indexes vertices out of range")
    for key in ("mesh_vertices", "mesh_uv"):
        check_finite(np.asarray(baked[key]), f"baked '{key}'")
    n_texels = len(baked["texels"])
    for key in ("basis", "normal"):
        if len(baked[key]) != n_texels:
            raise JaxlmError(f"baked '{key}' has {len(baked[key])} rows, 'texels' has {n_texels}")


def trace_view(baked: dict, camera: Camera, size: tuple[int, int], *,
               threads: int | None = None) -> View:
    """Trace primary rays against the baked mesh and find the atlas texel each pixel sees.

    The hit's lightmap UV (interpolated with the barycentrics) picks the nearest texel:
    pixel (x, y) = floor(u·W), floor(v·H), clamped to the atlas.
    """
    check_render_inputs(baked)
    width, height = size
    if width < 1 or height < 1:
        raise JaxlmError(f"image size {width}x{height} must be at least 1x1")
    origins, dirs = primary_rays(camera, size)
    prim, bary = trace_primary(baked["mesh_vertices"], baked["mesh_faces"], origins, dirs,
                               threads=threads)
    hit = prim >= 0
    corners = np.asarray(baked["mesh_uv"], np.float64)[np.asarray(baked["mesh_faces"])[prim[hit]]]
    u, v = bary[hit, :1].astype(np.float64), bary[hit, 1:].astype(np.float64)
    uv = (1 - u - v) * corners[:, 0] + u * corners[:, 1] + v * corners[:, 2]
    atlas_w, atlas_h = (int(s) for s in baked["atlas_size"])
    x = np.clip(np.floor(uv[:, 0] * atlas_w), 0, atlas_w - 1).astype(np.int64)
    y = np.clip(np.floor(uv[:, 1] * atlas_h), 0, atlas_h - 1).astype(np.int64)
    texel = np.full(len(prim), -1, np.int64)
    texel[hit] = atlas_index(baked["texel_xy"], baked["atlas_size"])[y, x]
    return View(texel=texel.reshape(height, width), face=prim.astype(np.int64).reshape(height, width))


# ----------------------------------------------------------------------------- lighting
def rnm_weights(normal: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Half-Life 2 RNM blend weights, float32 (P, 3).

    normal: (P, 3) unit shading normal; basis: (P, 3, 3) world-space b_k per row. Following
    Mitchell, McTaggart & Green, "Shading in Valve's Source Engine" (SIGGRAPH 2006 course,
    ch. 8, doi:10.1145/1185657.1185832) as the Source SDK's lightmappedgeneric pixel shader
    implements it: dp_k = saturate(n·B_k)², weights dp_k / Σ dp. Without a normal map n is
    the surface normal, n_t = (0,0,1) in tangent space, so every weight is 1/3.
    """
    dp = np.clip(np.einsum("pj,pkj->pk", normal.astype(np.float32), basis.astype(np.float32)),
                 0.0, 1.0) ** 2
    total = dp.sum(axis=1, keepdims=True)
    # A normal facing away from all three (never for the true normal) falls back to 1/3 each.
    return np.where(total > 0, dp / np.maximum(total, 1e-30), np.float32(1 / 3)).astype(np.float32)


def rnm_lighting(b: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_k w_k · b_k: b float32 (P, 3 basis, 3 rgb), weights (P, 3) → float32 (P, 3)."""
    return np.einsum("pk,pkc->pc", weights, b).astype(np.float32)


def view_lighting(view: View, baked: dict, texels: np.ndarray, config: str = "hq") -> np.ndarray:
    """RNM lighting float32 (P, 3) of the hit pixels of `view`, read from `texels`
    (float32 (N, 30), e.g. the baked texels or a modified copy); lamps shown as emitters."""
    rows = view.texel[view.hit]
    weights = rnm_weights(np.asarray(baked["normal"])[rows], np.asarray(baked["basis"])[rows])
    return with_emitters(view, baked, rnm_lighting(basis_irradiance(np.asarray(texels)[rows], config),
                                                    weights), config)


def with_emitters(view: View, baked: dict, lighting: np.ndarray, config: str) -> np.ndarray:
    """`lighting` (float32 (P, 3) of the hit pixels) with the pixels on a rect light's own
    faces (baked "mesh_light" >= 0) set to π·radiance when the light is on in `config` —
    what a white surface lit that brightly would show. Unchanged without "mesh_light"."""
    if "mesh_light" not in baked:
        return lighting
    lamp = np.asarray(baked["mesh_light"])[view.face[view.hit]]
    if not (lamp >= 0).any():
        return lighting
    try:
        lights = json.loads(str(np.asarray(baked["scene_json"])[()]))["lights"]
    except (KeyError, TypeError, json.JSONDecodeError):
        return lighting
    out = lighting.copy()
    for index in np.unique(lamp[lamp >= 0]):
        light = lights[index] if index < len(lights) else {}
        if config in light.get("configs", CONFIGS) and "radiance" in light:
            out[lamp == index] = np.pi * np.asarray(light["radiance"], np.float32)
    return out


def channel_slice(config: str, name: str) -> slice:
    """Columns of `name` (one of MAPS) of `config` in the 30-channel texel layout."""
    if config not in CONFIGS:
        raise JaxlmError(f"config {config!r} is not one of {CONFIGS}")
    start = (CONFIGS.index(config) * len(MAPS) + MAPS.index(name)) * 3
    return slice(start, start + 3)


def basis_irradiance(texels: np.ndarray, config: str) -> np.ndarray:
    """b0, b1, b2 of `config` from 30-channel rows: float32 (P, 30) → (P, 3, 3)."""
    return np.stack([texels[:, channel_slice(config, m)] for m in ("b0", "b1", "b2")], axis=1)


# ----------------------------------------------------------------------------- optimized output
def load_optimized(out_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """OUT/optimized.npz (group, remap_xy, atlas_size, ...) with its shapes checked."""
    path = Path(out_dir) / "optimized.npz"
    data = load_npz(path, {"group": (None,), "remap_xy": (None, 2), "atlas_size": (2,)})
    if len(data["group"]) != len(data["remap_xy"]):
        raise JaxlmError(f"{path}: 'group' and 'remap_xy' differ in length")
    width, height = (int(s) for s in data["atlas_size"])
    xy = data["remap_xy"]
    if len(xy) and (xy.min() < 0 or xy[:, 0].max() >= width or xy[:, 1].max() >= height):
        raise JaxlmError(f"{path}: 'remap_xy' points outside the {width}x{height} atlas")
    return data


def decode_map(out_dir: str | os.PathLike, config: str, name: str,
               atlas_size: np.ndarray) -> np.ndarray:
    """Decode OUT/{config}_{name}.dds with imagecodecs (independent of jaxlm's own decoder).

    Returns float32 (H', W', 3) for the BC6H lighting maps. Raises JaxlmError when the file
    is missing, unreadable, the wrong size or not a float (BC6H) texture.
    """
    import imagecodecs

    path = Path(out_dir) / f"{config}_{name}.dds"
    if not path.is_file():
        raise JaxlmError(f"{path}: no such file")
    try:
        image = imagecodecs.dds_decode(path.read_bytes())
    except Exception as e:  # imagecodecs raises its own DdsError and ValueError types
        raise JaxlmError(f"{path}: cannot decode DDS ({e})") from None
    width, height = (int(s) for s in atlas_size)
    if image.shape[:2] != (height, width):
        raise JaxlmError(f"{path}: image is {image.shape[1]}x{image.shape[0]}, "
                         f"optimized.npz says {width}x{height}")
    if image.dtype.kind != "f":
        raise JaxlmError(f"{path}: decodes to {image.dtype}, expected a BC6H float texture")
    return image[..., :3].astype(np.float32)


def optimized_texels(out_dir: str | os.PathLike, optimized: dict, config: str,
                     rows: np.ndarray, maps: tuple[str, ...] = ("b0", "b1", "b2")) -> np.ndarray:
    """Decoded values of input texels `rows` (int (P,)): float32 (P, len(maps), 3).

    Each input texel reads its value at remap_xy in the decoded optimized atlas.
    """
    xy = optimized["remap_xy"][rows]
    return np.stack([decode_map(out_dir, config, m, optimized["atlas_size"])[xy[:, 1], xy[:, 0]]
                     for m in maps], axis=1)


def merged_mask(group: np.ndarray) -> np.ndarray:
    """bool (N,): texels whose group has more than one member (their value became a mean)."""
    counts = np.bincount(group, minlength=int(group.max()) + 1 if len(group) else 0)
    return counts[group] > 1


def changed_mask(original: np.ndarray, decoded: np.ndarray, tol: float) -> np.ndarray:
    """bool (P,): the shaded lighting moved visibly, max_c |d − o| > tol · max_c |o| + 1e-6.

    original, decoded: float32 (P, 3) RNM lighting. Relative to the texel's brightest channel,
    so a dark channel beside bright ones does not count; the 1e-6 floor keeps black black.
    """
    diff = np.abs(decoded.astype(np.float64) - original).max(axis=1)
    return diff > tol * np.abs(original.astype(np.float64)).max(axis=1) + 1e-6


# ----------------------------------------------------------------------------- images
def luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of float (..., 3)."""
    return rgb @ np.array([0.2126, 0.7152, 0.0722], rgb.dtype)


def auto_exposure(lighting: np.ndarray, percentile: float = 90.0) -> float:
    """A scale that puts the `percentile`-th luminance of the lit pixels at 1.

    lighting: float32 (P, 3) of the hit pixels. Unlit views get exposure 1.
    """
    lum = luminance(lighting.astype(np.float64))
    lum = lum[lum > 0]
    return 1.0 / float(np.percentile(lum, percentile)) if len(lum) else 1.0


def tonemap(rgb: np.ndarray, exposure: float) -> np.ndarray:
    """Reinhard x/(1+x) after exposure, then the sRGB transfer curve; float (..., 3) → uint8."""
    x = np.maximum(rgb.astype(np.float64) * exposure, 0.0)
    x = x / (1.0 + x)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.clip(np.round(srgb * 255), 0, 255).astype(np.uint8)


def shade(view: View, lighting: np.ndarray, exposure: float,
          marked: np.ndarray | None = None) -> np.ndarray:
    """Image of one lighting source: uint8 (H, W, 3).

    lighting: float32 (P, 3) for the hit pixels view.hit (row-major order).
    marked: optional bool (P,), those pixels are painted half red (the diff view).
    """
    image = np.empty(view.texel.shape + (3,), np.uint8)
    image[:] = BACKGROUND
    lit = tonemap(lighting, exposure)
    if marked is not None:
        lit[marked] = (0.5 * lit[marked] + 0.5 * 255 * DIFF_RED).astype(np.uint8)
    image[view.hit] = lit
    return image


@dataclass(frozen=True)
class Renders:
    """The views of one camera: original, and when an optimized OUT is given, its decoded
    version and the diff (original with changed texels in red). uint8 (H, W, 3) each.
    Also the traced view and the lighting of its hit pixels (float32 (P, 3)), to shade more."""

    original: np.ndarray
    optimized: np.ndarray | None
    diff: np.ndarray | None
    exposure: float
    changed_fraction: float | None  # of the hit pixels marked in the diff view
    view: View
    lit_original: np.ndarray
    lit_decoded: np.ndarray | None


def render_all(baked: dict, *, optimized_dir=None, camera: Camera | None = None,
               size: tuple[int, int] = (512, 512), config: str = "hq",
               diff_mode: str = "merged", diff_tol: float = 0.01,
               threads: int | None = None) -> Renders:
    """Trace once and shade every source with the original's exposure, so views compare.

    diff_mode "merged" marks texels whose group has > 1 member (the study's Fig. 9: the
    texels the merge changed); "error" marks texels whose decoded shaded lighting moved by
    more than diff_tol relative to the original (see `changed_mask`).
    """
    if diff_mode not in DIFF_MODES:
        raise JaxlmError(f"diff mode {diff_mode!r} is not one of {DIFF_MODES}")
    if not diff_tol >= 0:
        raise JaxlmError(f"diff tolerance {diff_tol} must be >= 0")
    channel_slice(config, "b0")  # validates config
    view = trace_view(baked, camera or default_camera(baked, size), size, threads=threads)
    lit_original = view_lighting(view, baked, baked["texels"], config)
    exposure = auto_exposure(lit_original)
    original = shade(view, lit_original, exposure)
    if optimized_dir is None:
        return Renders(original, None, None, exposure, None, view, lit_original, None)
    optimized = load_optimized(optimized_dir)
    if len(optimized["group"]) != len(baked["texels"]):
        raise JaxlmError(f"{optimized_dir}: optimized.npz has {len(optimized['group'])} texels, "
                         f"the baked data has {len(baked['texels'])}")
    rows = view.texel[view.hit]
    weights = rnm_weights(np.asarray(baked["normal"])[rows], np.asarray(baked["basis"])[rows])
    lit_decoded = with_emitters(view, baked, rnm_lighting(
        optimized_texels(optimized_dir, optimized, config, rows), weights), config)
    if diff_mode == "merged":
        marked = merged_mask(optimized["group"])[rows]
    else:
        marked = changed_mask(lit_original, lit_decoded, diff_tol)
    return Renders(original, shade(view, lit_decoded, exposure),
                   shade(view, lit_original, exposure, marked), exposure,
                   float(marked.mean()) if len(marked) else 0.0, view, lit_original, lit_decoded)


def render(baked: dict, *, optimized_dir=None, camera: Camera | None = None, diff: bool = False,
           size: tuple[int, int] = (512, 512), config: str = "hq", diff_mode: str = "merged",
           diff_tol: float = 0.01, threads: int | None = None) -> np.ndarray:
    """One view, uint8 (H, W, 3): the original lighting, the decoded optimized lighting when
    `optimized_dir` is given, or with diff=True the original with changed texels in red."""
    if diff and optimized_dir is None:
        raise JaxlmError("a diff view needs an optimized output folder to compare against")
    renders = render_all(baked, optimized_dir=optimized_dir, camera=camera, size=size,
                         config=config, diff_mode=diff_mode, diff_tol=diff_tol, threads=threads)
    if diff:
        return renders.diff
    return renders.original if optimized_dir is None else renders.optimized


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write uint8 (H, W, 3) as PNG, atomically."""
    from PIL import Image

    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")


def png_bytes(image: np.ndarray) -> bytes:
    """uint8 (H, W, 3) encoded as PNG bytes (for embedding)."""
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    return buffer.getvalue()
