"""What accuracy costs in time: GI bakes (1 bounce + sky) at 16..1024 samples, denoised or not.

For each scene and samples-per-texel count, the lighting stage runs twice (seeds 0 and 1) on the
same atlas; the denoiser (bake/denoise.py) runs on each. Columns:
- bake s: wall seconds of the lighting stage (seed 0), plus the denoiser when it is on
  (unwrap and rasterization are shared by all rows and excluded);
- noise med / rms: residual noise from the two seeds a, b: the median and the RMS over lit
  b-map entries of |a - b| / (sqrt(2) * (a + b) / 2), estimates of the relative standard
  deviation per texel (the RMS is dominated by the worst texels: lamp borders, corners);
- err med / p90: the relative error of the b maps against the reference bake (below, raw,
  seed 0) per lit texel entry, median and 90th percentile: what smoothing costs in accuracy
  (it includes the reference's own noise, ~0.5% at 4096 samples);
- bias: mean ratio baker / Mitsuba 3 of the b maps (both configs) on a fixed random subsample
  of texels (tests/bake/mitsuba_ref.py, `--ref-spp` samples), seed 0;
- merge: reduction 1 - M/N of the exact greedy merge at eps = 1% (jaxlm.merge.exact), seed 0.
The last rows per scene bake `--ref-samples` (4096) samples, one seed: the goal compares the
64-sample denoised merge reduction with theirs (raw and denoised both printed). That bake is
cached in /work/bench_data/bake_noise_cache, keyed by the scene, texels and lighting code.
The denoiser is OIDN plus the edge-aware smoothing within charts (`--no-smooth`: OIDN only).

The monastery is baked as a crop at the texel density of the full level's 3500² atlas, so its
charts have their real size: the faces whose centroid lies in the `--crop`-metre (x, z)
square with the most triangles among those holding at most `--crop-area` m² of surface.
The Cornell box is baked at `--cornell-res`.

`--denoise-3500` also times the denoiser on the full level's 3500² atlas (6.6 M texels) and
compares it with the lighting time of a 64-sample sun + sky + 1-bounce bake there, timed on a
seeded random 1% of its texels (`--lighting-subset`; a full 3500² GI bake takes hours on this
2-core machine; the estimate and its standard error are printed as such).

`--denoise-npz BAKED.npz --bake-log LOG` re-times the denoise stage on a real bake's atlas
(e.g. a 64-sample 3500² GI bake of the full level) and compares it with the stage times that
bake's `jaxlm bake` log printed: a measurement, not an extrapolation.

Run: python benchmarks/bake_noise.py [--scenes cornell monastery] [--denoise-3500]
(heavy: run as `flock /tmp/jaxlm-heavy.lock python benchmarks/bake_noise.py`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bake.bake import render_mesh  # noqa: E402
from bake.denoise import denoise_lighting  # noqa: E402
from bake.lighting import Lighting, combine, compute_lighting  # noqa: E402
from bake.plan import make_plan  # noqa: E402
from bake.raster import cover, rasterize  # noqa: E402
from bake.scene import cornell_dict, scene_from_dict, with_settings  # noqa: E402
from bake.trace import Tracer  # noqa: E402
from bake.unwrap import unwrap  # noqa: E402
from jaxlm.io import CHANNELS  # noqa: E402
from jaxlm.merge.criterion import DEFAULT_ABS_TOL  # noqa: E402
from jaxlm.merge.exact import exact_merge  # noqa: E402

MONASTERY = ROOT.parent / "shared" / "scenes" / "samurai_monastry.obj"
BENCH_DATA = Path("/work/bench_data")
SUN = {"type": "directional", "direction": [-0.3, -1.0, -0.2], "irradiance": [3.0, 2.9, 2.6]}
SKY = {"type": "sky", "radiance": [0.35, 0.45, 0.6]}
B_MAPS = np.array([c for c, name in enumerate(CHANNELS) if name.split(".")[1] in ("b0", "b1", "b2")])


def cornell_gi(resolution: int) -> tuple[dict, Path]:
    """The built-in Cornell box (rect lamp, lq point light) with a sky through its open side."""
    d = cornell_dict()
    d["lights"].append(dict(SKY))
    d["bake"].update(resolution=resolution, bounces=1)
    return d, ROOT


def monastery_texels_per_unit(resolution: int = 3500) -> tuple[float, object, object]:
    """The density of the full level's atlas at `resolution`, with its unwrap and coverage."""
    mesh = trimesh.load(MONASTERY, force="mesh", process=False)
    v, f = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    unwrapped = unwrap(v, f, resolution=resolution)
    uv_pixels = unwrapped.uv[unwrapped.faces] * np.asarray(unwrapped.atlas_size, np.float64)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return unwrapped.texels_per_unit, unwrapped, cover(uv_pixels, unwrapped.atlas_size, area)


def densest_square(mesh, side: float, max_area: float, cell: float = 2.0) -> np.ndarray:
    """(x, z) centre of the side x side square with the most triangles (detail: stairs, pillars,
    roofs) among those holding at most `max_area` m² of surface (the bake's time budget)."""
    xz = mesh.triangles_center[:, [0, 2]]
    lo = xz.min(axis=0)
    bins = np.maximum(1, np.ceil((xz.max(axis=0) - lo) / cell).astype(int))
    extent = [(lo[0], lo[0] + bins[0] * cell), (lo[1], lo[1] + bins[1] * cell)]
    count, _, _ = np.histogram2d(xz[:, 0], xz[:, 1], bins=bins, range=extent)
    area, _, _ = np.histogram2d(xz[:, 0], xz[:, 1], bins=bins, range=extent, weights=mesh.area_faces)
    window = max(1, int(round(side / cell)))
    count, area = (ndimage.uniform_filter(x, size=window, mode="constant") * window**2
                   for x in (count, area))
    i, j = np.unravel_index(np.argmax(np.where(area <= max_area, count, -1)), count.shape)
    return lo + (np.array([i, j]) + 0.5) * cell


def monastery_crop(texels_per_unit: float, crop: float, max_area: float) -> tuple[dict, Path]:
    """Sun + sky + 1 bounce on the faces whose centroid lies in a crop x crop (x, z) square of
    the level (`densest_square`)."""
    mesh = trimesh.load(MONASTERY, force="mesh", process=False)
    centre = densest_square(mesh, crop, max_area)
    keep = np.all(np.abs(mesh.triangles_center[:, [0, 2]] - centre) <= crop / 2, axis=1)
    part = mesh.submesh([np.flatnonzero(keep)], append=True)
    print(f"monastery crop: {crop:g} m square at (x, z) = ({centre[0]:.1f}, {centre[1]:.1f}), "
          f"{int(keep.sum()):,} triangles, {mesh.area_faces[keep].sum():.0f} m²", flush=True)
    BENCH_DATA.mkdir(parents=True, exist_ok=True)
    path = BENCH_DATA / f"monastery_crop{crop:g}.obj"
    part.export(path)
    d = {"meshes": [{"path": path.name, "albedo": [0.64, 0.64, 0.64]}], "lights": [SUN, SKY],
         "bake": {"texels_per_unit": float(texels_per_unit), "bounces": 1, "samples": 16,
                  "seed": 0}}
    return d, BENCH_DATA


def prepare(d: dict, base_dir: Path):
    """Scene, tracer, its samples (unwrap + rasterize once) and the geometry of a baked dict."""
    scene = scene_from_dict(d, base_dir)
    s = scene.settings
    unwrapped = unwrap(scene.vertices, scene.faces, resolution=s.resolution,
                       texels_per_unit=None if s.resolution else s.texels_per_unit)
    tracer = Tracer(scene.vertices, scene.faces)
    samples = rasterize(scene, unwrapped, tracer, progress=False)
    baked = {"scene_json": scene.source_json, "position": samples.position,
             "normal": samples.normal, "basis": samples.basis, **render_mesh(scene, unwrapped)}
    return scene, tracer, samples, baked


def light(scene, tracer, samples, spp: int, seed: int):
    """(Lighting, seconds) of one lighting pass."""
    start = time.perf_counter()
    lighting = compute_lighting(with_settings(scene, samples=spp, seed=seed), samples,
                                progress=False, tracer=tracer)
    return lighting, time.perf_counter() - start


# what a cached bake depends on besides the scene: the lighting code and the texel layout
LIGHTING_CODE = ("direct", "indirect", "kernels", "lighting", "plan", "raster", "sampling",
                 "scene", "trace", "unwrap")


def cached_light(name: str, scene, tracer, samples, spp: int, seed: int):
    """`light`, kept in BENCH_DATA/bake_noise_cache keyed by the scene, the texels, spp, seed
    and the lighting code's source: a 4096-sample reference is baked once per code version.
    The seconds are those of the bake that filled the cache."""
    key = hashlib.sha256(scene.source_json.encode() + samples.position.tobytes())
    for module in LIGHTING_CODE:
        key.update((ROOT / "bake" / f"{module}.py").read_bytes())
    path = BENCH_DATA / "bake_noise_cache" / f"{name}_{spp}spp_seed{seed}_{key.hexdigest()[:16]}.npz"
    if path.exists():
        z = np.load(path)
        delta, stochastic = z["delta"], z["stochastic"]
        print(f"  {spp} spp seed {seed}: cached in {path}", flush=True)
        return Lighting(texels=combine(delta, stochastic), delta=delta, stochastic=stochastic,
                        rays={}, culled={}, plan=make_plan(scene)), float(z["seconds"])
    lighting, seconds = light(scene, tracer, samples, spp, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, delta=lighting.delta, stochastic=lighting.stochastic, seconds=seconds)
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
    group = exact_merge(texels, eps=0.01, abs_tol=DEFAULT_ABS_TOL, seed=0, progress=False)
    return 1.0 - (int(group.max()) + 1) / len(texels)


def mitsuba_reference(baked: dict, n: int, idx: np.ndarray, spp: int) -> np.ndarray:
    """float64 (len(idx), 18): Mitsuba 3's b maps of both configs at the texels idx."""
    sys.path.insert(0, str(ROOT / "tests" / "bake"))
    from mitsuba_ref import reference_irradiance

    return np.concatenate([reference_irradiance(baked, config, idx, spp=spp, seed=0)
                           .reshape(len(idx), 9) for config in ("hq", "lq")], axis=1)


def run_scene(name: str, d: dict, base_dir: Path, args) -> list[dict]:
    t0 = time.perf_counter()
    scene, tracer, samples, baked = prepare(d, base_dir)
    n = len(samples.position)
    charts = len(np.unique(samples.extra["chart"]))
    print(f"\n{name}: {n:,} texels in {charts:,} charts, atlas {samples.atlas_size}, "
          f"prepared in {time.perf_counter() - t0:.1f} s", flush=True)
    idx = np.sort(np.random.default_rng(0).choice(n, size=min(args.ref_texels, n), replace=False))
    t0 = time.perf_counter()
    reference = mitsuba_reference(baked, n, idx, args.ref_spp) if args.ref_spp else None
    if reference is not None:
        print(f"  Mitsuba reference: {len(idx)} texels x {args.ref_spp} spp in "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
    ref_lighting, ref_seconds = cached_light(name, scene, tracer, samples, args.ref_samples, 0)
    rows = []
    for spp in args.samples + [args.ref_samples]:
        reference_row = spp == args.ref_samples
        la, ta = (ref_lighting, ref_seconds) if reference_row else light(scene, tracer, samples,
                                                                          spp, seed=0)
        lb = None if reference_row else light(scene, tracer, samples, spp, seed=1)[0]
        for denoise in (False, True):
            if denoise:
                a = denoise_lighting(la, samples, smooth=args.smooth, progress=False)
                t_denoise = la.timings["denoise"]
                b = None if lb is None else denoise_lighting(lb, samples, smooth=args.smooth,
                                                             progress=False)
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


def format_row(r: dict) -> str:
    def pair(v):
        return (f"{100 * v[0]:8.2f}% | {100 * v[1]:8.2f}%" if v is not None
                else "        - |         -")

    bias = f"{r['bias']:7.4f}" if r["bias"] is not None else "      -"
    return (f"| {r['scene']:<10} | {r['spp']:>5} | {'on ' if r['denoise'] else 'off'} | "
            f"{r['bake_s']:8.1f} | {r['denoise_s']:6.1f} | {pair(r['noise'])} | "
            f"{pair(r.get('error'))} | {bias} | {100 * r['merge']:6.1f}% |")


HEADER = ("| scene      |   spp | dn  |   bake s |   dn s | noise med | noise rms |   err med |"
          "   err p90 |    bias |   merge |\n"
          "|------------|-------|-----|----------|--------|-----------|-----------|-----------|"
          "-----------|---------|---------|")


def goals(rows: list[dict], ref_samples: int) -> None:
    print("\ngoals:")
    for name in sorted({r["scene"] for r in rows}):
        mine = [r for r in rows if r["scene"] == name]
        at64 = next((r for r in mine if r["spp"] == 64 and r["denoise"]), None)
        for dn in (False, True):
            ref = next((r for r in mine if r["spp"] == ref_samples and r["denoise"] == dn), None)
            if at64 and ref and ref["merge"] > 0:
                share = at64["merge"] / ref["merge"]
                print(f"  {name}: merge at 64 spp denoised {100 * at64['merge']:.1f}% = "
                      f"{100 * share:.0f}% of {ref_samples} spp {'denoised' if dn else 'raw'} "
                      f"{100 * ref['merge']:.1f}% (goal >= 80%: {'met' if share >= 0.8 else 'NOT met'})")
        biases = [r["bias"] for r in mine if r["denoise"] and r["bias"] is not None]
        if biases:
            worst = max(abs(b - 1) for b in biases)
            print(f"  {name}: worst |bias - 1| denoised {100 * worst:.2f}% "
                  f"(goal <= 2%: {'met' if worst <= 0.02 else 'NOT met'})")


def time_denoiser(stochastic: np.ndarray, samples, smooth: bool, what: str) -> float:
    """Seconds of the bake's denoise stage (bake.denoise.denoise_lighting) on stand-in sampled
    texels (N, 30) float32 over `samples`' atlas; prints them and their parts after `what`."""
    lighting = Lighting(texels=stochastic, delta=np.zeros_like(stochastic), stochastic=stochastic,
                        rays={}, culled={}, plan=None)
    denoise_lighting(lighting, samples, smooth=smooth, progress=True)
    t = lighting.timings
    print(f"  {what}: {t['denoise']:.1f} s (OIDN {t['denoise.oidn']:.1f} s, "
          f"smoothing {t.get('denoise.smooth', 0.0):.1f} s)")
    return t["denoise"]


def denoise_cost_3500(subset: float, batches: int, smooth: bool) -> None:
    """The denoiser's time on the full level's 3500² atlas against its 64-spp GI lighting time.

    Lighting all 6.6 M texels (sun + sky + 1 bounce) takes hours on this machine, so it is timed
    on a seeded uniform random `subset` of the texels in `batches` batches: a texel's lighting
    cost does not depend on the other texels, and the batches' spread gives the estimate's
    standard error. The denoiser runs on the whole real atlas (its charts and normals) with
    noisy stand-in maps: its time depends on the atlas, not on the values."""
    d = {"meshes": [{"path": str(MONASTERY), "albedo": [0.64, 0.64, 0.64]}], "lights": [SUN, SKY],
         "bake": {"resolution": 3500, "bounces": 1, "samples": 64, "seed": 0}}
    t0 = time.perf_counter()
    scene, tracer, samples, _ = prepare(d, ROOT)
    n = len(samples.position)
    print(f"\nmonastery 3500²: {n:,} texels, atlas {samples.atlas_size} "
          f"(unwrap + rasterize {time.perf_counter() - t0:.1f} s)", flush=True)

    idx = np.sort(np.random.default_rng(0).choice(n, size=max(batches, int(subset * n)),
                                                  replace=False))
    per_texel = []
    for part in np.array_split(idx, batches):
        seconds = light(scene, tracer, samples.take(part), 64, seed=0)[1]
        per_texel.append(seconds / len(part))
        print(f"  64-spp lighting of {len(part):,} random texels: {seconds:.1f} s "
              f"({1e3 * per_texel[-1]:.3f} ms/texel)", flush=True)
    per_texel = np.asarray(per_texel)
    bake = per_texel.mean() * n
    error = per_texel.std(ddof=1) / np.sqrt(batches) * n if batches > 1 else float("nan")

    texels = np.random.default_rng(0).gamma(25.0, 1 / 25.0, (n, len(CHANNELS))).astype(np.float32)
    for config in ("hq", "lq"):                             # dir: unit vectors
        c0 = CHANNELS.index(f"{config}.dir.x")
        texels[:, c0:c0 + 3] = samples.normal
    seconds = time_denoiser(texels, samples, smooth, "denoise at 3500²")
    print(f"  64-spp lighting at 3500², from the {100 * len(idx) / n:.2f}% subset: {bake:.0f} s "
          f"± {error:.0f} s (1 s.e.); denoising adds {100 * seconds / bake:.1f}% "
          f"(goal <= 30%: {'met' if seconds <= 0.3 * bake else 'NOT met'})")


def denoise_cost_real(baked_path: Path, log_path: Path | None, smooth: bool) -> None:
    """Re-time the bake's denoise stage on a real bake's atlas (its charts, normals, coverage)
    and compare it with that bake's own stage times from its log (`jaxlm bake` prints them).

    baked.npz keeps only the final texels, not the sampled part apart: they stand in for it
    (the denoiser's time depends on the atlas and the maps, not on the values)."""
    from types import SimpleNamespace

    z = np.load(baked_path)
    texels = z["texels"]
    samples = SimpleNamespace(texel_xy=z["texel_xy"], normal=z["normal"],
                              atlas_size=tuple(int(v) for v in z["atlas_size"]),
                              extra={"chart": z["chart"]})
    print(f"\n{baked_path.name}: {len(texels):,} texels, atlas {samples.atlas_size}", flush=True)
    seconds = time_denoiser(texels, samples, smooth, "denoise stage re-timed")
    stages = None
    if log_path is not None and log_path.exists():
        lines = [ln for ln in log_path.read_text().splitlines() if ln.startswith("stages:")]
        if lines:
            stages = {k: float(v) for k, v in re.findall(r"(\w+) ([\d.]+) s", lines[-1])}
    if not stages:
        print(f"  no 'stages:' line in {log_path}: no bake time to compare with")
        return
    bake = sum(v for k, v in stages.items() if k not in ("denoise", "total"))
    print(f"  that bake's log: lighting {stages.get('lighting', 0):.1f} s, its own denoise stage "
          f"{stages.get('denoise', 0):.1f} s, the bake without it {bake:.1f} s")
    print(f"  denoising (re-timed) adds {100 * seconds / bake:.0f}% to the bake "
          f"(goal <= 30%: {'met' if seconds <= 0.3 * bake else 'NOT met'})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="*", default=["cornell", "monastery"],
                   choices=["cornell", "monastery"], help="none: only --denoise-npz's timing")
    p.add_argument("--samples", type=int, nargs="+", default=[16, 64, 256, 1024])
    p.add_argument("--ref-samples", type=int, default=4096, help="the undenoised reference bake")
    p.add_argument("--cornell-res", type=int, default=128)
    p.add_argument("--crop", type=float, default=10.0, help="monastery crop side, metres")
    p.add_argument("--crop-area", type=float, default=450.0,
                   help="most surface (m²) the crop may hold: its cost")
    p.add_argument("--ref-texels", type=int, default=256, help="texels compared with Mitsuba")
    p.add_argument("--ref-spp", type=int, default=4096, help="Mitsuba samples (0: skip)")
    p.add_argument("--smooth", action=argparse.BooleanOptionalAction, default=True,
                   help="the edge-aware smoothing after OIDN (bake.denoise.smooth_charts)")
    p.add_argument("--denoise-3500", action="store_true",
                   help="time the denoiser on the full level's 3500² atlas against its lighting")
    p.add_argument("--lighting-subset", type=float, default=0.01,
                   help="share of the 3500² texels whose lighting --denoise-3500 times")
    p.add_argument("--subset-batches", type=int, default=8,
                   help="batches of that subset (their spread gives the standard error)")
    p.add_argument("--denoise-npz", type=Path, metavar="BAKED.npz",
                   help="re-time the denoise stage on this real bake (see --bake-log)")
    p.add_argument("--bake-log", type=Path, metavar="LOG",
                   help="the `jaxlm bake` log of --denoise-npz, for its stage times")
    p.add_argument("--json", type=Path, help="also write the rows here")
    args = p.parse_args()

    scenes = {"cornell": lambda: cornell_gi(args.cornell_res)}
    level = None
    if "monastery" in args.scenes:
        t0 = time.perf_counter()
        level = monastery_texels_per_unit(3500)
        print(f"monastery: the full level's 3500² atlas has {len(level[2].face):,} texels at "
              f"{level[0]:.2f} texels/m (unwrap + cover {time.perf_counter() - t0:.1f} s)")
        scenes["monastery"] = lambda: monastery_crop(level[0], args.crop, args.crop_area)
    rows = []
    if args.denoise_npz:
        denoise_cost_real(args.denoise_npz, args.bake_log, args.smooth)
    for name in args.scenes:
        rows += run_scene(name, *scenes[name](), args)
    if rows:
        print("\n" + HEADER)
        for r in rows:
            print(format_row(r))
        goals(rows, args.ref_samples)
    if args.denoise_3500:
        denoise_cost_3500(args.lighting_subset, args.subset_batches, args.smooth)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
