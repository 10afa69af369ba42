"""An independent Mitsuba 3 reference for the baker's basis irradiance.

From a `Baked` (jaxlm.contracts.baked) this rebuilds the scene in Mitsuba 3 and computes, at
the baker's own sample points, for one light config,

    b_k(i) = ∫_{hemisphere of n_i} L(ω) max(0, b_k·ω) dω          k = 0, 1, 2, per RGB channel,

split by effect, each with Mitsuba doing the geometry, visibility and light transport:

- "delta": directional and point lights, one `Emitter.sample_direction` + `Scene.ray_test` per
  light and sample: exact, no noise.
- "area": rect lights, sampled on the emitter (`Emitter.sample_direction` with QMC points) with a
  shadow ray each.
- "sky": the constant environment, sampled over the hemisphere; a direction counts when
  `Scene.ray_intersect` escapes, with the environment's own `eval`.
- "indirect": light reflected by the scene, `bounces` deep: Mitsuba's `path` integrator on rays
  leaving the sample point, less the emission seen directly along them (that is the direct
  part above), with `max_depth = bounces + 1` (Mitsuba counts path vertices: 1 = emitters
  seen directly, 2 = their light reflected once at the first hit, ...).

Hemisphere directions come in two equal halves, cosine-weighted about n and uniform, weighted by
the balance heuristic (the mixture pdf), so max(0, b_k·ω)/pdf stays bounded near the horizon
(cosine sampling alone has infinite variance there: b_k is 54.7° off n). Sample points come from a
scrambled Sobol sequence with a random rotation per texel; every random choice takes `seed`.

Choices that must match the baker (see `bake/scene.py`, `bake/direct.py`):
- rect lights are surfaces too, as in Mitsuba: their quad (in the baker's mesh) occludes and
  reflects with its albedo, and emits toward local +z only;
- diffuse surfaces reflect on both sides (`twosided`), with the faces' albedo from `mesh_albedo`.

Mitsuba 3 is a dev extra (`pip install jaxlm[dev]`): it is imported on first use, by
`load_mitsuba`; `unavailable()` says why it cannot run on this machine, if it cannot.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import map_columns

# Mitsuba's LLVM backend crashes with Debian's libLLVM 14-16 but works with 19: use that one
# when it is installed and DRJIT_LIBLLVM_PATH names no other.
LLVM19 = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"
mi = dr = None   # the mitsuba and drjit modules, once load_mitsuba() has imported them
VARIANT = "llvm_ad_rgb"
EFFECTS = ("delta", "area", "sky", "indirect")
WAVEFRONT = 1 << 19      # rays per Mitsuba launch: bounds memory (~100 B per lane and vertex)


def load_mitsuba() -> None:
    """Import Mitsuba 3 (module globals mi, dr), select the LLVM RGB variant and run one JIT
    kernel. Raises ImportError/RuntimeError when Mitsuba cannot run here (e.g. no libLLVM)."""
    global mi, dr
    if mi is None:
        if os.path.exists(LLVM19):
            os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM19)
        import drjit
        import mitsuba

        mi, dr = mitsuba, drjit
    if mi.variant() != VARIANT:
        mi.set_variant(VARIANT)
    dr.eval(mi.Float([1.0, 2.0]) + 1.0)


def unavailable() -> str | None:
    """Why Mitsuba's LLVM variant cannot run on this machine, or None when it can."""
    try:
        load_mitsuba()
    except (ImportError, RuntimeError, AttributeError) as exc:  # not installed, no LLVM backend
        return f"Mitsuba LLVM variant unavailable: {exc}"
    return None


@dataclass
class Effect:
    """One effect of the reference, float64 (n, 3 basis, 3 rgb): its value, and the standard
    error plain Monte Carlo would have with as many samples (0 for delta lights). The QMC points
    do better: on an open plane under a sky, 1024 samples give 0.13% mean error, not 2.9%."""

    value: np.ndarray
    stderr: np.ndarray


@dataclass
class RefScene:
    """The Mitsuba scene of one config plus what the estimators need to know about it."""

    scene: object          # mitsuba.Scene
    delta: list            # Mitsuba emitters: directional and point
    area: list             # Mitsuba emitters of the rect lights
    has_sky: bool
    bounces: int
    extent: float          # diagonal of the mesh's bounding box, world units
    integrator: object = None      # Mitsuba 'path' integrator for the indirect effect
    integrator_seed: int = 0       # advanced per launch

    def offsets(self, p: np.ndarray) -> np.ndarray:
        """(m,) ray origin offsets along n for points p (m, 3): the baker's convention
        (jaxlm.baker.trace: 1e-5 · extent + 4e-6 · max|p|), so that both sides test the same rays."""
        return 1e-5 * self.extent + 4e-6 * np.abs(p).max(axis=1)


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(v) for v in value]}


def _bsdf(albedo, twosided: bool):
    bsdf = {"type": "diffuse", "reflectance": _rgb(np.clip(albedo, 0.0, 1.0))}
    return mi.load_dict({"type": "twosided", "bsdf": bsdf} if twosided else bsdf)


def _mesh(name: str, vertices: np.ndarray, faces: np.ndarray, albedo, twosided: bool):
    """A Mitsuba mesh from arrays: only the vertices the faces use, flat shading (no normals)."""
    used, local = np.unique(faces.ravel(), return_inverse=True)
    props = mi.Properties()
    props["bsdf"] = _bsdf(albedo, twosided)
    mesh = mi.Mesh(name, len(used), len(faces), props)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices[used], np.float32).ravel())
    params["faces"] = mi.UInt(local.astype(np.uint32))
    params.update()
    return mesh


def _rect_faces(vertices: np.ndarray, faces: np.ndarray, transform, tol: float = 1e-4) -> np.ndarray:
    """(F,) bool: faces lying in the rect light's quad (local z = 0, |x|, |y| <= 1)."""
    to_local = np.linalg.inv(np.asarray(transform, np.float64))
    local = vertices @ to_local[:3, :3].T + to_local[:3, 3]
    inside = (np.abs(local[:, 2]) < tol) & np.all(np.abs(local[:, :2]) <= 1 + tol, axis=1)
    return np.all(inside[faces], axis=1)


def _rectangle(transform, bsdf) -> dict:
    """Mitsuba's rectangle for a rect light. Ours faces T e_x × T e_y; Mitsuba's faces
    T^-T e_z, the opposite way when det T < 0."""
    t = np.asarray(transform, np.float64)
    return {"type": "rectangle", "to_world": mi.ScalarTransform4f(t), "bsdf": bsdf,
            "flip_normals": bool(np.linalg.det(t[:3, :3]) < 0)}


def _light_object(light: dict, bsdf) -> dict:
    """The Mitsuba dict of one light of our scene format (the rect with its surface `bsdf`)."""
    kind = light["type"]
    if kind == "directional":
        return {"type": "directional", "direction": light["direction"],
                "irradiance": _rgb(light["irradiance"])}
    if kind == "point":
        return {"type": "point", "position": light["position"], "intensity": _rgb(light["intensity"])}
    if kind == "rect":
        return dict(_rectangle(light["transform"], bsdf),
                    emitter={"type": "area", "radiance": _rgb(light["radiance"])})
    if kind == "sky":
        return {"type": "constant", "radiance": _rgb(light["radiance"])}
    raise ValueError(f"unknown light type {kind!r}")


def build_scene(baked: Baked, config: str, *, twosided: bool = True) -> RefScene:
    """The Mitsuba scene of `config` ("hq" or "lq") of a bake (its scene_json and mesh).

    One mesh per distinct face albedo; lights from `scene_json`, kept when `config` is in their
    "configs" (default both); `bounces` from its "bake" settings (default 0). The baker's mesh
    holds each rect light's quad as a surface (faces marked by `mesh_light` when the bake has
    it, else found geometrically); those faces become the Mitsuba rectangle (with their albedo,
    emitting only when the light is in `config`), not a second, coincident mesh. A rect light
    with no quad in the mesh is a black occluder.
    """
    load_mitsuba()
    scene_dict = json.loads(baked.scene_json)
    vertices = np.asarray(baked.mesh_vertices, np.float64)
    faces = np.asarray(baked.mesh_faces, np.int64)
    albedo = np.asarray(baked.mesh_albedo, np.float32)
    objects: dict = {"type": "scene"}
    ordinary = np.ones(len(faces), bool)
    kinds = {}
    for j, light in enumerate(scene_dict.get("lights", [])):
        in_config = config in light.get("configs", ("hq", "lq"))
        name = f"light{j}"
        bsdf = None
        if light["type"] == "rect":
            quad = (baked.mesh_light == j if baked.mesh_light is not None
                    else _rect_faces(vertices, faces, light["transform"]))
            ordinary &= ~quad
            bsdf = _bsdf(albedo[quad].mean(axis=0) if quad.any() else np.zeros(3), twosided)
            if not in_config:       # the lamp is there, switched off: it occludes and reflects
                objects[name] = _rectangle(light["transform"], bsdf)
        if in_config:
            objects[name] = _light_object(light, bsdf)
            kinds[name] = light["type"]
    colours, face_colour = np.unique(albedo[ordinary], axis=0, return_inverse=True)
    for c, colour in enumerate(colours):
        objects[f"mesh{c}"] = _mesh(f"mesh{c}", vertices, faces[ordinary][face_colour.ravel() == c],
                                    colour, twosided)
    scene = mi.load_dict(objects)
    emitters = {e.id(): e for e in scene.emitters()}
    emitters.update({s.id(): s.emitter() for s in scene.shapes() if s.emitter() is not None})
    extent = float(np.linalg.norm(np.ptp(vertices, axis=0))) if len(vertices) else 1.0
    return RefScene(
        scene=scene,
        delta=[emitters[n] for n, k in kinds.items() if k in ("directional", "point")],
        area=[emitters[n] for n, k in kinds.items() if k == "rect"],
        has_sky="sky" in kinds.values(),
        bounces=int(scene_dict.get("bake", {}).get("bounces", 0)),
        extent=max(extent, 1e-6),
    )


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (n, 3) completing unit normals n (n, 3) to an orthonormal frame."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    s = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, s


def _qmc_points(n_texels: int, spp: int, rng: np.random.Generator) -> np.ndarray:
    """(n_texels, spp, 2) points in [0,1)²: one scrambled Sobol set, rotated per texel."""
    base = qmc.Sobol(d=2, scramble=True, seed=rng).random(spp)
    shift = rng.random((n_texels, 1, 2))
    return (base[None] + shift) % 1.0


def _hemisphere_directions(normal: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directions about unit normals (n, 3) from points u (n, spp, 2): first half cosine,
    second half uniform. Returns world directions (n, spp, 3) and the mixture pdf (n, spp)."""
    spp = u.shape[1]
    phi = 2 * np.pi * u[..., 1]
    cos_cosine = np.sqrt(1.0 - u[..., 0])
    cos_uniform = 1.0 - u[..., 0]
    cos_t = np.where(np.arange(spp) < spp // 2, cos_cosine, cos_uniform)
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t ** 2))
    t, s = _frame(normal)
    d = ((sin_t * np.cos(phi))[..., None] * t[:, None] + (sin_t * np.sin(phi))[..., None] * s[:, None]
         + cos_t[..., None] * normal[:, None])
    pdf = 0.5 * cos_t / np.pi + 0.5 / (2 * np.pi)
    return d, pdf


def _interaction(p: np.ndarray, n: np.ndarray):
    """A Mitsuba SurfaceInteraction3f at points p (m, 3) with normals n (m, 3)."""
    si = dr.zeros(mi.SurfaceInteraction3f, len(p))
    si.p = mi.Point3f(*(np.ascontiguousarray(p[:, j], np.float32) for j in range(3)))
    si.n = mi.Normal3f(*(np.ascontiguousarray(n[:, j], np.float32) for j in range(3)))
    si.sh_frame = mi.Frame3f(si.n)
    si.time = 0.0
    return si


def _vec(a: np.ndarray):
    return mi.Vector3f(*(np.ascontiguousarray(a[:, j], np.float32) for j in range(3)))


def _point(a: np.ndarray):
    return mi.Point3f(*(np.ascontiguousarray(a[:, j], np.float32) for j in range(3)))


def _np3(v, size: int) -> np.ndarray:
    """Dr.Jit 3-vector / colour of `size` lanes (literals broadcast) → float64 (size, 3)."""
    return np.stack([np.broadcast_to(np.asarray(v[j], np.float64), (size,)) for j in range(3)],
                    axis=1)


class _Accumulator:
    """Per-texel mean and standard error of per-sample estimates (float64)."""

    def __init__(self, n: int, spp: int):
        self.total = np.zeros((n, 3, 3))
        self.total_sq = np.zeros((n, 3, 3))
        self.spp = spp

    def add(self, rows: slice, estimates: np.ndarray) -> None:
        """estimates: (m, spp, 3 basis, 3 rgb) for the texels `rows`."""
        self.total[rows] += estimates.sum(axis=1)
        self.total_sq[rows] += (estimates ** 2).sum(axis=1)

    def result(self) -> Effect:
        mean = self.total / self.spp
        var = np.maximum(self.total_sq / self.spp - mean ** 2, 0.0) / max(self.spp - 1, 1)
        return Effect(mean, np.sqrt(var))


def _lobes(basis: np.ndarray, normal: np.ndarray, d: np.ndarray) -> np.ndarray:
    """max(0, b_k·ω) on the hemisphere of n, 0 below: basis (m,3,3), normal (m,3), d (m,s,3) →
    (m, s, 3)."""
    cos_b = np.einsum("mkc,msc->msk", basis, d)
    above = np.einsum("mc,msc->ms", normal, d) > 0
    return np.maximum(cos_b, 0.0) * above[..., None]


def _emitter_samples(ref: RefScene, emitter, p, n, u) -> tuple[np.ndarray, np.ndarray]:
    """Emitter sampling with a shadow ray each, from points p (m, 3) with normals n and sample
    points u (m, s, 2): the visible weight (m, s, 3) (radiance/pdf, or E, or I/d²) and the unit
    direction toward the light (m, s, 3)."""
    m, s = u.shape[:2]
    rep = lambda a: np.repeat(a, s, axis=0)  # noqa: E731
    si = _interaction(rep(p), rep(n))
    sample = mi.Point2f(*(np.ascontiguousarray(u.reshape(-1, 2)[:, j], np.float32) for j in (0, 1)))
    ds, weight = emitter.sample_direction(si, sample)
    # The light is sampled from the point itself; the shadow ray starts off the surface and
    # stops short of the light, by the baker's margins (not Mitsuba's spawn_ray_to offsets).
    eps = rep(ref.offsets(p))
    origin = rep(p) + eps[:, None] * rep(n)
    to_light = _np3(ds.p, m * s) - origin
    dist = np.linalg.norm(to_light, axis=1)
    ray = mi.Ray3f(_point(origin), _vec(to_light / np.maximum(dist, 1e-30)[:, None]))
    ray.maxt = mi.Float(np.clip(dist - eps, 0.0, 1e30).astype(np.float32))
    occluded = ref.scene.ray_test(ray) | mi.Bool(dist <= 2 * eps)
    weight = dr.select(occluded, 0.0, weight)
    return _np3(weight, m * s).reshape(m, s, 3), _np3(ds.d, m * s).reshape(m, s, 3)


def _emitter_estimates(ref: RefScene, emitter, p, n, basis, u) -> np.ndarray:
    """Emitter-sampled direct light: (m, s, 3 basis, 3 rgb) from points u (m, s, 2)."""
    w, d = _emitter_samples(ref, emitter, p, n, u)
    return _lobes(basis, n, d)[..., None] * w[:, :, None, :]


def _ray(p: np.ndarray, d: np.ndarray):
    return mi.RayDifferential3f(_point(p), _vec(d))


def _seen_directly(scene, ray):
    """Emitted radiance seen along `ray`: the hit shape's area emitter, else the environment.

    The path integrator adds it with weight 1 on the first segment; subtracting it leaves the
    reflected light. (`hide_emitters=True` would not do: Mitsuba then lets these rays pass
    through area emitters, so a lamp's own surface would neither occlude nor reflect.)"""
    si = scene.ray_intersect(ray)
    emitted = dr.select(si.is_valid(), si.emitter(scene).eval(si, si.is_valid()), 0.0)
    env = scene.environment()
    if env is not None:
        emitted += dr.select(si.is_valid(), 0.0, env.eval(si, ~si.is_valid()))
    return emitted


def _hemisphere_estimates(ref: RefScene, effect: str, p, n, basis, u, sampler) -> np.ndarray:
    """Sky or indirect light along hemisphere rays: (m, s, 3 basis, 3 rgb)."""
    m, s = u.shape[:2]
    d, pdf = _hemisphere_directions(n, u)
    origin = np.repeat(p + ref.offsets(p)[:, None] * n, s, axis=0)
    ray = _ray(origin, d.reshape(-1, 3))
    if effect == "sky":
        si = ref.scene.ray_intersect(ray)
        radiance = dr.select(si.is_valid(), 0.0, ref.scene.environment().eval(si))
    else:
        sampler.seed(int(ref.integrator_seed), m * s)
        ref.integrator_seed += 1
        radiance, _, _ = ref.integrator.sample(ref.scene, sampler, ray)
        radiance -= _seen_directly(ref.scene, ray)
    L = _np3(radiance, m * s).reshape(m, s, 3)
    return (_lobes(basis, n, d) / pdf[..., None])[..., None] * L[:, :, None, :]


def sample_points(baked: Baked, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The positions and unit normals, float64 (len(idx), 3) each, of the bake's samples idx."""
    n = np.asarray(baked.normal, np.float64)[idx]
    return np.asarray(baked.position, np.float64)[idx], n / np.linalg.norm(n, axis=1, keepdims=True)


def reference_effects(baked: Baked, config: str, idx, spp: int = 1024, seed: int = 0, *,
                      effects=EFFECTS, twosided: bool = True) -> dict:
    """Per-effect reference b_k at the samples `idx` of `baked` for light config `config`.

    Returns {effect: Effect} for the effects of `effects` the scene has ("delta", "area", "sky",
    "indirect"); Effect.value and .stderr are float64 (len(idx), 3 basis, 3 rgb). `spp` samples
    per texel for each stochastic effect (per rect light for "area").
    """
    ref = build_scene(baked, config, twosided=twosided)
    idx = np.asarray(idx)
    p, n = sample_points(baked, idx)
    basis = np.asarray(baked.basis, np.float64)[idx]
    rng = np.random.default_rng(seed)
    spp = max(2, int(spp) + int(spp) % 2)    # two equal halves for the hemisphere mixture
    wanted = {"delta": bool(ref.delta), "area": bool(ref.area), "sky": ref.has_sky,
              "indirect": ref.bounces > 0}
    out = {}
    chunk = max(1, WAVEFRONT // spp)
    if wanted["indirect"] and "indirect" in effects:
        ref.integrator = mi.load_dict({"type": "path", "max_depth": ref.bounces + 1})
        ref.integrator_seed = int(rng.integers(2 ** 31))
    sampler = mi.load_dict({"type": "independent"})
    for effect in effects:
        if not wanted[effect]:
            continue
        if effect == "delta":
            total = np.zeros((len(idx), 3, 3))
            for emitter in ref.delta:
                for start in range(0, len(idx), WAVEFRONT):
                    rows = slice(start, start + WAVEFRONT)
                    u = np.full((len(p[rows]), 1, 2), 0.5)
                    total[rows] += _emitter_estimates(ref, emitter, p[rows], n[rows], basis[rows], u)[:, 0]
            out[effect] = Effect(total, np.zeros_like(total))
            continue
        emitters = ref.area if effect == "area" else [None]
        parts = []
        for emitter in emitters:
            acc = _Accumulator(len(idx), spp)
            for start in range(0, len(idx), chunk):
                rows = slice(start, start + chunk)
                u = _qmc_points(len(p[rows]), spp, rng)
                if effect == "area":
                    est = _emitter_estimates(ref, emitter, p[rows], n[rows], basis[rows], u)
                else:
                    est = _hemisphere_estimates(ref, effect, p[rows], n[rows], basis[rows], u, sampler)
                acc.add(rows, est)
            parts.append(acc.result())
        out[effect] = Effect(sum(e.value for e in parts),
                             np.sqrt(sum(e.stderr ** 2 for e in parts)))
    return out


def reference_irradiance(baked: Baked, config: str, idx, spp: int = 1024, seed: int = 0) -> np.ndarray:
    """Reference b_k, all effects of the scene summed: float64 (len(idx), 3 basis, 3 rgb).

    Same layout as texels[:, b0.r:b2.b + 1].reshape(-1, 3, 3) of the config.
    """
    effects = reference_effects(baked, config, idx, spp, seed)
    return sum((e.value for e in effects.values()), np.zeros((len(np.asarray(idx)), 3, 3)))


def reference_dominant(baked: Baked, config: str, idx) -> tuple[np.ndarray, np.ndarray]:
    """dom and dir of the delta lights of `config` at the samples `idx`: float64 (n, 3) each.

    dom: the shadowed irradiance at the true normal, E·max(0, n·l) or I/d²·max(0, n·l), of the
    light whose mean-RGB value is largest (the first on ties; 0 where none reaches); dir: the
    unit vector toward it, 0 where none reaches. Only for scenes without sampled lights.
    """
    ref = build_scene(baked, config)
    idx = np.asarray(idx)
    p, n = sample_points(baked, idx)
    dom, direction = np.zeros((len(idx), 3)), np.zeros((len(idx), 3))
    best = np.zeros(len(idx))
    for emitter in ref.delta:
        w, d = (a[:, 0] for a in _emitter_samples(ref, emitter, p, n, np.full((len(idx), 1, 2), 0.5)))
        irradiance = w * np.maximum(np.einsum("mc,mc->m", n, d), 0.0)[:, None]
        wins = irradiance.mean(axis=1) > best
        best[wins] = irradiance[wins].mean(axis=1)
        dom[wins], direction[wins] = irradiance[wins], d[wins]
    return dom, direction


def baked_basis(texels: np.ndarray, config: str) -> np.ndarray:
    """The baker's b_k of `config` from (n, 30) texels: float64 (n, 3 basis, 3 rgb)."""
    columns = slice(map_columns(config, "b0").start, map_columns(config, "b2").stop)
    return np.asarray(texels[:, columns], np.float64).reshape(-1, 3, 3)


@dataclass
class Comparison:
    """Baker against reference, per basis normal k and RGB channel (arrays (3, 3)).

    median_rel: median |baker - ref| / ref over the texels where ref is not ~0 (NaN if none);
    n_compared: those texels; n_dark: the texels where ref is ~0 (<= dark * the channel's mean);
    dark_max: max |baker| over the dark texels, relative to the channel's mean reference;
    dark_lit: the fraction of dark texels where the baker exceeds 1% of the channel's mean;
    mean_ratio: Σ baker / Σ reference over all texels (the bias; NaN where the reference is 0).
    """

    median_rel: np.ndarray
    n_compared: np.ndarray
    n_dark: np.ndarray
    dark_max: np.ndarray
    dark_lit: np.ndarray
    mean_ratio: np.ndarray

    def worst(self) -> float:
        return float(np.nanmax(self.median_rel))

    def table(self, label: str) -> str:
        rows = [f"{label}: median rel. error (r g b) | mean ratio (r g b) | texels compared/dark"
                " | dark max"]
        for k in range(3):
            rel = " ".join(f"{100 * r:6.3f}%" for r in self.median_rel[k])
            ratio = " ".join(f"{r:6.4f}" for r in self.mean_ratio[k])
            rows.append(f"  b{k}: {rel} | {ratio} | {self.n_compared[k].min()}/{self.n_dark[k].max()}"
                        f" | {self.dark_max[k].max():.2e}")
        return "\n".join(rows)


def compare(baker: np.ndarray, ref: np.ndarray, dark: float = 1e-3) -> Comparison:
    """Compare b_k arrays (n, 3, 3) of the baker and the reference (see Comparison)."""
    baker, ref = np.asarray(baker, np.float64), np.asarray(ref, np.float64)
    scale = np.maximum(ref.mean(axis=0), 1e-30)                       # (3, 3)
    lit = ref > dark * scale
    rel = np.abs(baker - ref) / np.where(lit, ref, 1.0)
    median = np.full((3, 3), np.nan)
    for k in range(3):
        for c in range(3):
            if lit[:, k, c].any():
                median[k, c] = np.median(rel[lit[:, k, c], k, c])
    dark_baker = np.where(~lit, np.abs(baker), 0.0) / scale
    n_dark = (~lit).sum(axis=0)
    dark_lit = (dark_baker > 1e-2).sum(axis=0) / np.maximum(n_dark, 1)
    total = ref.sum(axis=0)
    ratio = np.divide(baker.sum(axis=0), total, out=np.full((3, 3), np.nan), where=total > 0)
    return Comparison(median, lit.sum(axis=0), n_dark, dark_baker.max(axis=0, initial=0.0), dark_lit,
                      ratio)
