"""What accuracy costs in time: GI bakes (1 bounce + sky) at 16..1024 samples, denoised or not.

For each scene and samples-per-texel count, the lighting stage runs twice (seeds 0 and 1) on the
same atlas; the denoiser (bake/denoise.py) runs on each. The columns are jaxlm.studies.bake_noise's
rows:
- bake s: wall seconds of the lighting stage (seed 0), plus the denoiser when it is on
  (unwrap and rasterization are shared by all rows and excluded);
- noise med / rms: residual noise from the two seeds a, b: the median and the RMS over lit
  b-map entries of |a - b| / (sqrt(2) * (a + b) / 2), estimates of the relative standard
  deviation per texel (the RMS is dominated by the worst texels: lamp borders, corners);
- err med / p90: the relative error of the b maps against the reference bake (below, raw,
  seed 0) per lit texel entry, median and 90th percentile: what smoothing costs in accuracy
  (it includes the reference's own noise, ~0.5% at 4096 samples);
- bias: mean ratio baker / Mitsuba 3 of the b maps (both configs) on a fixed random subsample
  of texels (jaxlm.reference.mitsuba, `--ref-spp` samples), seed 0;
- merge: reduction 1 - M/N of the exact greedy merge at eps = 1% (jaxlm.merging.exact), seed 0.
The last rows per scene bake `--ref-samples` (4096) samples, one seed: the goal compares the
64-sample denoised merge reduction with theirs (raw and denoised both printed). That bake is
cached in bench_data()/bake_noise_cache (jaxlm.studies.data), keyed by the scene, texels and
lighting code. The denoiser is the bake's: the noise-guided smoothing within charts
(`--no-smooth`: OIDN only).

The monastery is baked as a crop at the texel density of the full level's 3500² atlas, so its
charts have their real size: the faces whose centroid lies in the `--crop`-metre (x, z)
square with the most triangles among those holding at most `--crop-area` m² of surface.
The Cornell box is baked at `--cornell-res`; `--scenes curved` adds jaxlm.reference.cases'
curved-object scene (sphere, capsule, torus, cylinder by two walls; sun, point, sky) at
`--curved-res`. The goals also print the denoiser's share of the bake time (goal <= 30%).

What the denoiser costs against the lighting is measured by benchmarks/denoise_vs_lighting.py
(the full level's 3500² atlas) and benchmarks/denoise_vs_bake_log.py (a real bake).

Run from the repository root: python -m benchmarks.bake_noise [--scenes cornell monastery]
[--json FILE] (heavy: run as `flock /tmp/jaxlm-heavy.lock python -m benchmarks.bake_noise`).
`python -m benchmarks.data` writes its rows to bench_data()/bake_noise.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage

from jaxlm.studies.bake_noise import HEADER, SKY, SUN, cornell_gi, format_row, run_scene
from jaxlm.reference.cases import curved
from jaxlm.reference.scenes import SHARED_LEVEL
from jaxlm.studies.data import bench_data


def monastery_texels_per_unit(resolution: int = 3500) -> tuple[float, object, object]:
    """The density of the full level's atlas at `resolution`, with its unwrap and coverage."""
    from jaxlm.baker.raster import cover
    from jaxlm.baker.unwrap import unwrap

    mesh = trimesh.load(SHARED_LEVEL, force="mesh", process=False)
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


def monastery_crop(texels_per_unit: float, crop: float, max_area: float, folder: Path) -> tuple[dict, Path]:
    """Sun + sky + 1 bounce on the faces whose centroid lies in a crop x crop (x, z) square of
    the level (`densest_square`), written as an OBJ in `folder`: (scene dict, folder)."""
    mesh = trimesh.load(SHARED_LEVEL, force="mesh", process=False)
    centre = densest_square(mesh, crop, max_area)
    keep = np.all(np.abs(mesh.triangles_center[:, [0, 2]] - centre) <= crop / 2, axis=1)
    part = mesh.submesh([np.flatnonzero(keep)], append=True)
    print(f"monastery crop: {crop:g} m square at (x, z) = ({centre[0]:.1f}, {centre[1]:.1f}), "
          f"{int(keep.sum()):,} triangles, {mesh.area_faces[keep].sum():.0f} m²", flush=True)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"monastery_crop{crop:g}.obj"
    part.export(path)
    d = {"meshes": [{"path": path.name, "albedo": [0.64, 0.64, 0.64]}], "lights": [SUN, SKY],
         "bake": {"texels_per_unit": float(texels_per_unit), "bounces": 1, "samples": 16,
                  "seed": 0}}
    return d, folder


def goals(rows: list[dict], ref_samples: int) -> None:
    """Print the goals: the 64-spp denoised merge reduction >= 80% of the reference's,
    denoising <= 30% of the bake time, and |bias - 1| <= 2% on every denoised row."""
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
        shares = {r["spp"]: r["denoise_s"] / r["bake_s"] for r in mine if r["denoise"] and r["bake_s"] > 0}
        if shares:
            each = ", ".join(f"{spp} spp {100 * share:.0f}%" for spp, share in shares.items())
            print(f"  {name}: denoising takes up to {100 * max(shares.values()):.0f}% of the bake time "
                  f"({each}; goal <= 30%: {'met' if max(shares.values()) <= 0.3 else 'NOT met'})")
        biases = [r["bias"] for r in mine if r["denoise"] and r["bias"] is not None]
        if biases:
            worst = max(abs(b - 1) for b in biases)
            print(f"  {name}: worst |bias - 1| denoised {100 * worst:.2f}% "
                  f"(goal <= 2%: {'met' if worst <= 0.02 else 'NOT met'})")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="+", default=["cornell", "monastery"],
                   choices=["cornell", "monastery", "curved"])
    p.add_argument("--samples", type=int, nargs="+", default=[16, 64, 256, 1024])
    p.add_argument("--ref-samples", type=int, default=4096, help="the undenoised reference bake")
    p.add_argument("--cornell-res", type=int, default=128)
    p.add_argument("--curved-res", type=int, default=96,
                   help="resolution of jaxlm.reference.cases' curved-object scene")
    p.add_argument("--crop", type=float, default=10.0, help="monastery crop side, metres")
    p.add_argument("--crop-area", type=float, default=450.0,
                   help="most surface (m²) the crop may hold: its cost")
    p.add_argument("--ref-texels", type=int, default=256, help="texels compared with Mitsuba")
    p.add_argument("--ref-spp", type=int, default=4096, help="Mitsuba samples (0: skip)")
    p.add_argument("--smooth", action=argparse.BooleanOptionalAction, default=True,
                   help="the noise-guided smoothing (jaxlm.baker.denoise.smooth_charts); off: OIDN only")
    p.add_argument("--json", type=Path, help="also write the rows here")
    args = p.parse_args(argv)

    scenes = {"cornell": lambda: cornell_gi(args.cornell_res),
              "curved": lambda: curved(resolution=args.curved_res)}
    if "monastery" in args.scenes:
        t0 = time.perf_counter()
        level = monastery_texels_per_unit(3500)
        print(f"monastery: the full level's 3500² atlas has {len(level[2].face):,} texels at "
              f"{level[0]:.2f} texels/m (unwrap + cover {time.perf_counter() - t0:.1f} s)")
        scenes["monastery"] = lambda: monastery_crop(level[0], args.crop, args.crop_area, bench_data())
    rows = []
    for name in args.scenes:
        rows += run_scene(name, *scenes[name](), samples=args.samples, ref_samples=args.ref_samples,
                          ref_spp=args.ref_spp, ref_texels=args.ref_texels, smooth=args.smooth,
                          cache_dir=bench_data() / "bake_noise_cache")
    print("\n" + HEADER)
    for r in rows:
        print(format_row(r))
    goals(rows, args.ref_samples)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
