"""What accuracy costs in a GI bake: noise, error, bias and merge reduction against samples per
texel, denoised or not (benchmarks/bake_noise.py's rows, notebooks/accuracy_vs_time's first
section), and the denoiser's own time (benchmarks/denoise_*.py).

A row (ROW_KEYS) is one (scene, spp, denoise) bake: the lighting stage runs twice (seeds 0 and
1) on the same atlas, the denoiser (jaxlm.baker.denoise) on each when on:
- bake_s: wall seconds of the lighting stage (seed 0) plus the denoiser when it is on;
  denoise_s: the denoiser's part;
- noise: (median, RMS) over lit b-map entries of |a − b| / (sqrt(2)·(a + b)/2) for the two
  seeds a, b, estimates of the relative standard deviation per texel (None on the one-seed
  reference rows);
- error: (median, 90th percentile) relative error of the b maps against the reference bake
  (raw, seed 0) per lit entry; it includes the reference's own noise;
- bias: Σ baker / Σ Mitsuba 3 of the b maps (both configs) on a seeded random subsample of
  texels (jaxlm.reference.mitsuba), seed 0; None when not measured;
- merge: reduction 1 − M/N of the exact greedy merge at eps = 1% (jaxlm.merging.exact), seed 0;
- texels: N.
The last rows per scene are the reference bake's (`ref_samples`, one seed).
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS, N_CHANNELS, map_columns
from jaxlm.contracts.errors import JaxlmError

SUN = {"type": "directional", "direction": [-0.3, -1.0, -0.2], "irradiance": [3.0, 2.9, 2.6]}
SKY = {"type": "sky", "radiance": [0.35, 0.45, 0.6]}
B_MAPS = np.concatenate([np.arange(N_CHANNELS)[map_columns(c, m)] for c in CONFIGS for m in ("b0", "b1", "b2")])
ROW_KEYS = ("scene", "spp", "denoise", "bake_s", "denoise_s", "noise", "bias", "merge", "texels")
# What a cached bake depends on besides the scene: the lighting code and the texel layout
# (modules of jaxlm.baker).
LIGHTING_CODE = ("direct", "indirect", "kernels", "lighting", "plan", "raster", "sampling",
                 "scene", "trace", "unwrap")
HEADER = ("| scene      |   spp | dn  |   bake s |   dn s | noise med | noise rms |   err med |"
          "   err p90 |    bias |   merge |\n"
          "|------------|-------|-----|----------|--------|-----------|-----------|-----------|"
          "-----------|---------|---------|")


def cornell_gi(resolution: int) -> tuple[dict, Path]:
    """The built-in Cornell box (rect lamp, lq point light) with a sky through its open side,
    one bounce, at `resolution`²: (scene dict, base folder)."""
    from jaxlm.baker.builtin import cornell_dict

    d = cornell_dict()
    d["lights"].append(dict(SKY))
    d["bake"].update(resolution=resolution, bounces=1)
    return d, Path(".")


def prepare(d: dict, base_dir: Path):
    """(scene, tracer, samples, geometry) of a scene dict: unwrapped and rasterized once;
    geometry is a Baked of its samples and mesh whose texels are zero (not lit here)."""
    from jaxlm.baker.bake import render_mesh
    from jaxlm.baker.raster import rasterize
    from jaxlm.baker.scene import scene_from_dict
    from jaxlm.baker.trace import Tracer
    from jaxlm.baker.unwrap import unwrap

    scene = scene_from_dict(d, base_dir)
    s = scene.settings
    unwrapped = unwrap(scene.vertices, scene.faces, resolution=s.resolution,
                       texels_per_unit=None if s.resolution else s.texels_per_unit)
    tracer = Tracer(scene.vertices, scene.faces)
    samples = rasterize(scene, unwrapped, tracer, progress=False)
    geometry = Baked(texels=np.zeros((len(samples.position), N_CHANNELS), np.float32),
                     texel_xy=samples.texel_xy.astype(np.int32),
                     atlas_size=np.asarray(samples.atlas_size, np.int32),
                     position=samples.position.astype(np.float32), normal=samples.normal.astype(np.float32),
                     basis=samples.basis.astype(np.float32), scene_json=scene.source_json,
                     **render_mesh(scene, unwrapped), source="the prepared scene")
    return scene, tracer, samples, geometry


def light(scene, tracer, samples, spp: int, seed: int):
    """(Lighting, seconds) of one lighting pass at `spp` samples per texel."""
    from jaxlm.baker.lighting import compute_lighting
    from jaxlm.baker.scene import with_settings

    start = time.perf_counter()
    lighting = compute_lighting(with_settings(scene, samples=spp, seed=seed), samples,
                                progress=False, tracer=tracer)
    return lighting, time.perf_counter() - start


def cached_light(name: str, scene, tracer, samples, spp: int, seed: int, cache_dir: Path | None):
    """`light`, kept in cache_dir (None: not cached) keyed by the scene, the texels, spp,
    seed and the lighting code's source (LIGHTING_CODE): a 4096-sample reference is baked
    once per code version. The seconds are those of the bake that filled the cache."""
    import jaxlm.baker
    from jaxlm.baker.lighting import Lighting, combine
    from jaxlm.baker.plan import make_plan

    if cache_dir is None:
        return light(scene, tracer, samples, spp, seed)
    key = hashlib.sha256(scene.source_json.encode() + samples.position.tobytes())
    for module in LIGHTING_CODE:
        key.update((Path(jaxlm.baker.__file__).parent / f"{module}.py").read_bytes())
    path = Path(cache_dir) / f"{name}_{spp}spp_seed{seed}_{key.hexdigest()[:16]}.npz"
    if path.exists():
        z = np.load(path)
        delta, stochastic, variance = z["delta"], z["stochastic"], z["variance"]
        print(f"  {spp} spp seed {seed}: cached in {path}", flush=True)
        return Lighting(texels=combine(delta, stochastic), delta=delta, stochastic=stochastic,
                        rays={}, culled={}, plan=make_plan(scene), variance=variance), float(z["seconds"])
    lighting, seconds = light(scene, tracer, samples, spp, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, delta=lighting.delta, stochastic=lighting.stochastic, variance=lighting.variance,
             seconds=seconds)
    return lighting, seconds


def residual_noise(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(median, RMS) relative per-texel standard deviation from two seeds' texels (N, 30)."""
    a, b = a[:, B_MAPS].astype(np.float64), b[:, B_MAPS].astype(np.float64)
    mean = 0.5 * (a + b)
    lit = mean > 1e-3 * mean.mean()
    rel = np.abs(a - b)[lit] / mean[lit] / np.sqrt(2)
    return float(np.median(rel)), float(np.sqrt(np.mean(rel ** 2)))


def reference_error(texels: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(median, 90th percentile) relative per-texel error of the b maps against the reference
    bake's (N, 30), over its lit entries (it includes the reference's own noise)."""
    a, ref = texels[:, B_MAPS].astype(np.float64), reference[:, B_MAPS].astype(np.float64)
    lit = ref > 1e-3 * ref.mean()
    rel = np.abs(a - ref)[lit] / ref[lit]
    return float(np.median(rel)), float(np.percentile(rel, 90))


def mean_ratio(texels: np.ndarray, idx: np.ndarray, reference: np.ndarray) -> float:
    """Sum of the baker's b maps over idx (both configs) over the reference's sum."""
    return float(texels[idx][:, B_MAPS].astype(np.float64).sum() / reference.sum())


def merge_reduction(texels: np.ndarray) -> float:
    """1 − M/N of the exact greedy merge at eps = 1% (default abs_tol), seed 0."""
    from jaxlm.merging.criterion import DEFAULT_ABS_TOL
    from jaxlm.merging.exact import exact_merge

    group = exact_merge(texels, eps=0.01, abs_tol=DEFAULT_ABS_TOL, seed=0, progress=False)
    return 1.0 - (int(group.max()) + 1) / len(texels)


def mitsuba_reference(geometry: Baked, idx: np.ndarray, spp: int) -> np.ndarray:
    """float64 (len(idx), 18): Mitsuba 3's b maps of both configs at the texels idx."""
    from jaxlm.reference.mitsuba import reference_irradiance

    return np.concatenate([reference_irradiance(geometry, config, idx, spp=spp, seed=0)
                           .reshape(len(idx), 9) for config in CONFIGS], axis=1)


def run_scene(name: str, d: dict, base_dir: Path, *, samples: Sequence[int], ref_samples: int,
              ref_spp: int = 0, ref_texels: int = 256, smooth: bool = True,
              cache_dir: Path | None = None) -> list[dict]:
    """The rows (module docstring) of scene dict `d` at each of `samples` spp, then the
    `ref_samples` reference rows (that bake cached in cache_dir). ref_spp > 0 measures the
    bias against Mitsuba 3 at that many samples on `ref_texels` texels. smooth: the
    noise-guided smoothing (off: OIDN alone). Prints each row as it is done."""
    from jaxlm.baker.denoise import denoise_lighting

    t0 = time.perf_counter()
    scene, tracer, atlas, geometry = prepare(d, base_dir)
    n = len(geometry)
    charts = len(np.unique(atlas.extra["chart"]))
    print(f"\n{name}: {n:,} texels in {charts:,} charts, atlas {atlas.atlas_size}, "
          f"prepared in {time.perf_counter() - t0:.1f} s", flush=True)
    idx = np.sort(np.random.default_rng(0).choice(n, size=min(ref_texels, n), replace=False))
    t0 = time.perf_counter()
    reference = mitsuba_reference(geometry, idx, ref_spp) if ref_spp else None
    if reference is not None:
        print(f"  Mitsuba reference: {len(idx)} texels x {ref_spp} spp in "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
    ref_lighting, ref_seconds = cached_light(name, scene, tracer, atlas, ref_samples, 0, cache_dir)
    rows = []
    for spp in [*samples, ref_samples]:
        reference_row = spp == ref_samples
        la, ta = (ref_lighting, ref_seconds) if reference_row else light(scene, tracer, atlas, spp, seed=0)
        lb = None if reference_row else light(scene, tracer, atlas, spp, seed=1)[0]
        for denoise in (False, True):
            if denoise:
                a = denoise_lighting(la, atlas, smooth=smooth, progress=False)
                t_denoise = la.timings["denoise"]
                b = None if lb is None else denoise_lighting(lb, atlas, smooth=smooth, progress=False)
            else:
                a, b, t_denoise = la.texels, None if lb is None else lb.texels, 0.0
            row = {"scene": name, "spp": spp, "denoise": denoise, "bake_s": ta + t_denoise,
                   "denoise_s": t_denoise, "noise": residual_noise(a, b) if b is not None else None,
                   "error": None if reference_row and not denoise
                   else reference_error(a, ref_lighting.texels),
                   "bias": mean_ratio(a, idx, reference) if reference is not None else None,
                   "merge": merge_reduction(a), "texels": n}
            rows.append(row)
            print(format_row(row), flush=True)
    return rows


def cornell_rows(resolution: int, samples: Sequence[int], ref_samples: int, ref_spp: int = 0,
                 ref_texels: int = 64) -> list[dict]:
    """`run_scene` on the Cornell GI scene (cornell_gi) at `resolution`, not cached, after a
    1-spp warm-up bake (compilation is not bake time); the denoiser as the benchmark's default
    (the bake's)."""
    scene, tracer, atlas, _ = prepare(*cornell_gi(resolution))
    light(scene, tracer, atlas, 1, seed=0)
    return run_scene("cornell", *cornell_gi(resolution), samples=samples, ref_samples=ref_samples,
                     ref_spp=ref_spp, ref_texels=ref_texels)


def format_row(r: dict) -> str:
    """One row as a line of HEADER's Markdown table."""
    def pair(v):
        return (f"{100 * v[0]:8.2f}% | {100 * v[1]:8.2f}%" if v is not None
                else "        - |         -")

    bias = f"{r['bias']:7.4f}" if r["bias"] is not None else "      -"
    return (f"| {r['scene']:<10} | {r['spp']:>5} | {'on ' if r['denoise'] else 'off'} | "
            f"{r['bake_s']:8.1f} | {r['denoise_s']:6.1f} | {pair(r['noise'])} | "
            f"{pair(r.get('error'))} | {bias} | {100 * r['merge']:6.1f}% |")


def read_rows(paths) -> tuple[list[dict], dict[str, Path]]:
    """The rows of benchmarks/bake_noise.py JSON files (`--json`) and the file each scene's
    rows came from: per scene, the most recently written file that holds it (a rerun of one
    scene replaces that scene only). Raises JaxlmError on a file that is not such a list."""
    rows, source = {}, {}
    for path in sorted(map(Path, paths), key=lambda p: p.stat().st_mtime):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise JaxlmError(f"{path}: not a bake_noise JSON file ({e})") from e
        if not isinstance(data, list) or not all(isinstance(r, dict) and set(ROW_KEYS) <= set(r)
                                                 for r in data):
            raise JaxlmError(f"{path}: expected a list of rows with keys {', '.join(ROW_KEYS)}")
        for scene in {r["scene"] for r in data}:
            rows[scene] = [r for r in data if r["scene"] == scene]
            source[scene] = path
    return [r for scene in sorted(rows) for r in rows[scene]], dict(sorted(source.items()))


def series(rows: list[dict], scene: str, denoise: bool) -> dict[str, np.ndarray]:
    """One scene's rows with the given denoise flag as float64 arrays by spp: spp, bake_s,
    noise (median relative noise, NaN on the one-seed reference rows), noise_rms, error
    (median relative error against the reference bake, NaN where absent: older rows have
    no "error"), bias (NaN where not measured) and merge (reduction)."""
    mine = sorted((r for r in rows if r["scene"] == scene and r["denoise"] == denoise),
                  key=lambda r: r["spp"])
    nan = float("nan")
    return {"spp": np.array([r["spp"] for r in mine], np.float64),
            "bake_s": np.array([r["bake_s"] for r in mine], np.float64),
            "noise": np.array([r["noise"][0] if r["noise"] else nan for r in mine], np.float64),
            "noise_rms": np.array([r["noise"][1] if r["noise"] else nan for r in mine], np.float64),
            "error": np.array([r["error"][0] if r.get("error") else nan for r in mine], np.float64),
            "bias": np.array([nan if r["bias"] is None else r["bias"] for r in mine], np.float64),
            "merge": np.array([r["merge"] for r in mine], np.float64)}


STAND_IN_NOISE = 0.05   # relative standard error of denoise_seconds' stand-in variance


def denoise_seconds(stochastic: np.ndarray, samples, smooth: bool, what: str) -> float:
    """Seconds of the bake's denoise stage (jaxlm.baker.denoise.denoise_lighting) on stand-in
    sampled texels float32 (N, 30) over `samples`' atlas (texel_xy, normal, basis, atlas_size,
    extra["chart"]), with a stand-in measured noise (STAND_IN_NOISE of each value: the default,
    noise-guided path); prints them and their parts after `what`."""
    from jaxlm.baker.denoise import denoise_lighting
    from jaxlm.baker.lighting import Lighting

    variance = (STAND_IN_NOISE * stochastic) ** 2
    lighting = Lighting(texels=stochastic, delta=np.zeros_like(stochastic), stochastic=stochastic,
                        rays={}, culled={}, plan=None, variance=variance)
    denoise_lighting(lighting, samples, smooth=smooth, progress=True)
    t = lighting.timings
    parts = ", ".join(f"{label} {t[key]:.1f} s" for key, label in
                      (("denoise.noise", "noise"), ("denoise.oidn", "OIDN"), ("denoise.smooth", "smoothing"))
                      if key in t)
    print(f"  {what}: {t['denoise']:.1f} s ({parts})")
    return t["denoise"]
