"""Bake benchmark: the monastery (125k triangles) under a sun, two point lights and an lq-only
point light, direct light only, at 1024^2 and 3500^2 (about 12 M texels, the study's size).

Each size runs in its own subprocess so that its peak memory (ru_maxrss) is its own. Per size
it prints texels, rays per effect, the direct pass's rays/s, wall time per stage (load, unwrap,
bvh, raster incl. anti-leak, lighting, write) and peak memory; and, in the same process on the
same machine, the raw embreex occlusion-ray rate (jaxlm.baker.trace.raw_ray_rate: random rays
through the level; --raw-repeats runs before and as many after the bake, median), the ceiling
of this stack. The direct pass traces in Embree packets of 8 (jaxlm.baker.embree), which embreex does
not offer, so it can pass that ceiling. Three more rates tell where time goes: "in trace", the
pass's rays over the time inside its tracing loop (ray building and Embree); raw on rays leaving
the samples into their hemisphere; and "bake bare": the bake's own shadow rays (a sample of its
chunks) traced by bare embreex. 4800^2 gives about 12 M covered texels on this level (its 31k
charts leave about half of a 3500^2 atlas to padding and block rounding).

Goals (issue 2 F): the direct pass traces at >= 70% of the raw embreex rate; the 12 M-texel
direct bake finishes in <= 3 min on 2 cores within 6 GB of peak memory.

GI rows (--gi-sizes, issue 16): the same level with a sky added (GI_SKY), 1 bounce, 64 samples,
denoised, baked end to end (every stage from loading the scene to the denoised texels; peak
memory). Then, in the same process, the pass rates against the packet tracer's raw rate on the
same kind of rays, alternated (--raw-repeats times, medians) so that the shared machine's load
hits both alike: the lighting of a slice of the bake's texels (GI_SLICE texels, in 8 runs of
consecutive ones, as the bake's chunks), then the ceilings: for the sampled pass, its own rays
on the slice (jaxlm.baker.direct.sampled_pass_rays), replayed in its order through the bare
packet tracer; for the indirect pass, whose first rays are drawn like the sky's (the same b_k
lobes, another stream), those rays as closest-hit queries for its closest-hit share, and for
the rest (next events, sky escapes: occlusion rays from path vertices) occlusion rays leaving
random texels into their hemisphere, mixed in the pass's proportions. Goals: both passes at >= 60% of their ceiling; 3500²
(about 6.5 M texels) in <= 4 min and 8 GB, 4800² (about 12 M) in <= 8 min and 12 GB, on 2 cores.
--scene benchmarks/scenes/monastery_16_lights.json is the same level with 12 more point lights
(16 delta emitters): what next-event estimation costs per path vertex with many lights.

Old against new (--baseline REV): every size is baked by the code of git revision REV (checked
out into a temporary git worktree and run there in its own subprocess, so it uses its own
benchmarks/bake.py child) and by this tree's, --baseline-repeats times each in the order old,
new, new, old, ... (so that a drift of the shared machine's load hits both alike), each tree
warmed up first by a small GI bake so that neither pays numba's compilation; it prints the
medians of the lighting stage, each pass and the whole bake, old against new (issue 16: the GI
lighting faster, the direct-only bake at its speed).

Run from the repository root (heavy; serialize with the other helpers):
    flock /tmp/jaxlm-heavy.lock python -m benchmarks.bake [--sizes 1024 3500] [--gi-sizes 3500]
        [--out-dir DIR] [--baseline REV]
--out-dir also keeps each bake as DIR/monastery_<size>.npz (`python -m benchmarks.data` makes
the benchmark data's bakes without the timing).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from jaxlm.reference.scenes import MONASTERY_SCENE

GI_SKY = {"type": "sky", "radiance": [0.35, 0.45, 0.6]}   # jaxlm.studies.bake_noise's sky
GI_SLICE = 1 << 16       # texels of the GI rate comparison


def gi_scene(scene_path: str, size: int):
    """The level of scene_path with GI_SKY added, at size², 1 bounce, 64 samples, denoised."""
    from jaxlm.baker.scene import scene_from_dict

    d = json.loads(Path(scene_path).read_text())
    d["lights"].append(GI_SKY)
    d["bake"].update(resolution=size, bounces=1, samples=64, denoise=True)
    return scene_from_dict(d, Path(scene_path).parent)


def gi_slice(n: int, total: int = GI_SLICE, runs: int = 8):
    """(m,) int64: `runs` runs of consecutive texels spread over the n, m <= total."""
    import numpy as np

    length = min(total // runs, n // runs) or n
    starts = np.linspace(0, n - length, runs).astype(np.int64)
    return np.unique(np.concatenate([np.arange(a, a + length) for a in starts]))


def sampled_rays_of(tracer, scene, samples):
    """The sampled pass's own rays on these samples, in its order (chunks, then rounds):
    origin, direction (r, 3), tmax (r,) float32 (jaxlm.baker.direct.sampled_pass_rays)."""
    import numpy as np

    from jaxlm.baker.direct import SampledLights, sampled_pass_rays
    from jaxlm.baker.lighting import NOISE_ROUNDS, PATHS_CHUNK, round_plans
    from jaxlm.baker.plan import make_plan

    plan = make_plan(scene)
    lights = SampledLights.of(plan)
    n, size = len(samples.position), max(1, PATHS_CHUNK // plan.samples)
    parts = [sampled_pass_rays(tracer, p, lights, np.arange(a, min(a + size, n)),
                               *(np.ascontiguousarray(x[a:a + size], np.float64)
                                 for x in (samples.position, samples.normal, samples.basis)))
             for a in range(0, n, size) for p in round_plans(plan, NOISE_ROUNDS)]
    return tuple(np.concatenate(arrays) for arrays in zip(*parts))


def gi_rates(scene, samples, threads: int | None, repeats: int) -> dict:
    """Pass rates on a slice of the texels and their ceilings, alternated (module docstring)."""
    from jaxlm.baker.lighting import compute_lighting
    from jaxlm.baker.trace import Tracer, raw_ray_rate, ray_rate

    tracer = Tracer(scene.vertices, scene.faces, threads=threads)
    part = samples.take(gi_slice(len(samples.position)))
    origin, direction, tmax = sampled_rays_of(tracer, scene, part)
    runs = []
    for i in range(repeats):
        before = dict(tracer.rays)
        lighting = compute_lighting(scene, part, progress=False, tracer=tracer)
        rays = {k: v - before.get(k, 0) for k, v in tracer.rays.items()}
        indirect = rays.get("indirect.path", 0) + rays.get("indirect.nee", 0)
        closest = rays.get("indirect.path.closest", 0)
        replayed = ray_rate(tracer, origin, direction, tmax, packets=True)
        closest_rate = ray_rate(tracer, origin, direction, tmax, closest=True)
        scattered = raw_ray_rate(tracer, n=max(indirect - closest, 1 << 16), seed=i,
                                 position=part.position, normal=part.normal, packets=True)
        runs.append({
            "sampled": lighting.timings["sampled.rays_per_s"],
            "indirect": lighting.timings["indirect.rays_per_s"],
            "sampled_ceiling": replayed,
            "indirect_ceiling": indirect / (closest / closest_rate + (indirect - closest) / scattered),
            "closest_ceiling": closest_rate, "occlusion_ceiling": scattered})
    return {"slice_texels": len(part.position),
            **{k: statistics.median(r[k] for r in runs) for k in runs[0]}, "runs": runs}


def peak_rss_gb() -> float:
    """This process's peak resident memory so far, GB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20


def write_stage(result, out: str | None, stages: dict) -> None:
    """Write a bake's baked.npz to `out` (if given), timed as stages["write"]."""
    from jaxlm.baker.io import write_baked

    if out:
        t0 = time.perf_counter()
        write_baked(out, result.baked())
        stages["write"] = time.perf_counter() - t0


def gi_child(size: int, scene_path: str, threads: int | None, repeats: int, out: str | None) -> dict:
    """The whole-level GI bake at size² end to end (written to `out` when given: a "write"
    stage, and the peak memory also with it), then its pass rates against their ceilings."""
    from jaxlm.baker.bake import bake_scene

    t0 = time.perf_counter()
    scene = gi_scene(scene_path, size)
    load_s = time.perf_counter() - t0
    result = bake_scene(scene, progress=False, threads=threads, log=None)
    stages = {"load": load_s, **result.timings}
    peak = peak_rss_gb()
    write_stage(result, out, stages)
    lighting = result.lighting
    return {"size": size, "texels": len(result.texels), "threads": result.threads,
            "rays": result.rays, "stages": stages, "total_s": sum(stages.values()),
            "passes": {k: v for k, v in lighting.timings.items()}, "peak_rss_gb": peak,
            "peak_rss_with_write_gb": peak_rss_gb(),
            **gi_rates(scene, result.samples, threads, repeats)}


def bake_ray_rate(tracer, scene, samples, total_rays: int, max_rays: int = 4_000_000) -> float:
    """Bare embreex rate (jaxlm.baker.trace.ray_rate) on the bake's own shadow rays: those of
    every k-th delta-pass chunk (k so that about max_rays rays are replayed), each chunk's rays
    in the bake's order (light by light; jaxlm.baker.kernels.delta_light_rays builds the same rays as
    the pass); total_rays: the bake's delta rays."""
    import numpy as np

    from jaxlm.baker.direct import DeltaLights
    from jaxlm.baker.kernels import delta_light_rays
    from jaxlm.baker.lighting import DELTA_CHUNK
    from jaxlm.baker.plan import make_plan
    from jaxlm.baker.trace import ray_rate

    lights = DeltaLights.of(make_plan(scene))
    n = len(samples.position)
    step = max(1, -(-total_rays // max_rays)) * DELTA_CHUNK
    rays = []
    for a in range(0, n, step):
        position = samples.position[a:a + DELTA_CHUNK]
        normal = samples.normal[a:a + DELTA_CHUNK]
        for kind, vec in zip(lights.kinds, lights.vecs):
            _, origin, direction, tmax, _, _ = delta_light_rays(kind, vec, position, normal,
                                                                tracer.eps(position))
            rays.append((origin, direction.astype(np.float32), tmax))
    origin, direction, tmax = (np.concatenate(parts) for parts in zip(*rays))
    return ray_rate(tracer, origin, direction, tmax)


def child(size: int, scene_path: str, threads: int | None, out: str | None, raw_repeats: int) -> dict:
    """Bake one size in this process; returns the figures as a dict."""
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import load_scene, with_settings
    from jaxlm.baker.trace import Tracer, raw_ray_rate

    t0 = time.perf_counter()
    scene = with_settings(load_scene(scene_path), resolution=size, bounces=0)
    load_s = time.perf_counter() - t0
    # The machine is shared: raw rates are taken before and after the bake, median of all.
    tracer = Tracer(scene.vertices, scene.faces, threads=threads)
    raw = [raw_ray_rate(tracer, seed=i) for i in range(raw_repeats)]
    result = bake_scene(scene, progress=False, threads=threads, log=None)
    stages = {"load": load_s, **result.timings}
    write_stage(result, out, stages)
    raw += [raw_ray_rate(tracer, seed=raw_repeats + i) for i in range(raw_repeats)]
    # the same random rays in jaxlm.baker.embree's packets of 8 (what the direct pass traces with)
    packets = [raw_ray_rate(tracer, seed=i, packets=True) for i in range(raw_repeats)]
    # the same ceiling on rays like the bake's: leaving the samples into their hemisphere
    surface = [raw_ray_rate(tracer, seed=i, position=result.samples.position,
                                  normal=result.samples.normal) for i in range(raw_repeats)]
    bare = [bake_ray_rate(tracer, scene, result.samples, result.rays.get("delta", 0))
            for _ in range(raw_repeats)]
    lighting = result.lighting
    return {
        "size": size, "texels": len(result.texels), "threads": tracer.threads,
        "rays": result.rays, "stages": stages,
        "lighting_passes": {k: v for k, v in lighting.timings.items() if "." not in k},
        "direct_rays_per_s": lighting.timings.get("delta.rays_per_s", 0.0),
        # the same rays' rate counting only the time inside the tracing loop (per wall second)
        "direct_trace_rays_per_s": (result.rays.get("delta", 0) * result.threads
                                     / max(result.trace_seconds.get("delta", 0.0), 1e-12)),
        "raw_rays_per_s": statistics.median(raw), "raw_runs": raw,
        "raw_packet_rays_per_s": statistics.median(packets),
        "raw_surface_rays_per_s": statistics.median(surface), "raw_surface_runs": surface,
        "bake_rays_bare_per_s": statistics.median(bare), "bake_rays_bare_runs": bare,
        "peak_rss_gb": peak_rss_gb(),
    }


def print_table(rows: list[dict]) -> None:
    print()
    print(f"{'size':>6} {'texels':>12} {'delta rays':>12} {'antileak':>11} {'direct Mray/s':>14} "
          f"{'in trace':>10} {'raw Mray/s':>11} {'ratio':>6} {'surf. raw':>10} {'ratio':>6} "
          f"{'bake bare':>10} {'ratio':>6} {'raw pkt8':>9} {'ratio':>6} {'total s':>8} {'peak GB':>8}")
    for r in rows:
        total = sum(r["stages"].values())
        ratio = r["direct_rays_per_s"] / r["raw_rays_per_s"] if r["raw_rays_per_s"] else 0.0
        surf = r["raw_surface_rays_per_s"]
        surf_ratio = r["direct_rays_per_s"] / surf if surf else 0.0
        bare = r["bake_rays_bare_per_s"]
        print(f"{r['size']:>6} {r['texels']:>12,} {r['rays'].get('delta', 0):>12,} "
              f"{r['rays'].get('antileak', 0):>11,} {r['direct_rays_per_s'] / 1e6:>14.2f} "
              f"{r['direct_trace_rays_per_s'] / 1e6:>10.2f} {r['raw_rays_per_s'] / 1e6:>11.2f} {ratio:>6.0%} "
              f"{surf / 1e6:>10.2f} {surf_ratio:>6.0%} {bare / 1e6:>10.2f} "
              f"{r['direct_rays_per_s'] / bare if bare else 0.0:>6.0%} "
              f"{r['raw_packet_rays_per_s'] / 1e6:>9.2f} "
              f"{r['direct_rays_per_s'] / r['raw_packet_rays_per_s']:>6.0%} {total:>8.1f} "
              f"{r['peak_rss_gb']:>8.2f}")
    print("direct Mray/s: delta-pass rays per wall second of the pass; in trace: the same rays "
          "counting only time inside its tracing loop (ray building + Embree packets);\nraw: "
          "jaxlm.baker.trace.raw_ray_rate (random rays in the level's bounding box, median); "
          "ratio = direct / raw;\nsurf. raw: the same on rays "
          "leaving random samples into their normal's hemisphere (like the bake's shadow rays);\nbake "
          "bare: the bake's own shadow rays (every k-th chunk, ~4 M rays) traced by bare embreex "
          "(median), ratio = direct / bake bare;\nraw pkt8: the raw random rays in jaxlm.baker.embree's "
          "packets of 8 (median), ratio = direct / raw pkt8.")
    print()
    for r in rows:
        print(f"{r['size']}: stages " + ", ".join(f"{k} {v:.1f} s" for k, v in r["stages"].items())
              + f"; rays " + ", ".join(f"{k} {v:,}" for k, v in r["rays"].items())
              + f"; threads {r['threads']}; raw runs "
              + ", ".join(f"{x / 1e6:.2f}" for x in r["raw_runs"]) + " Mrays/s; bake bare runs "
              + ", ".join(f"{x / 1e6:.2f}" for x in r["bake_rays_bare_runs"]) + " Mrays/s")
    big = [r for r in rows if r["texels"] >= 10_000_000]
    print()
    for r in rows:
        ratio = r["direct_rays_per_s"] / r["raw_rays_per_s"] if r["raw_rays_per_s"] else 0.0
        packet_ratio = r["direct_rays_per_s"] / r["raw_packet_rays_per_s"]
        print(f"goal {r['size']}: direct pass at {ratio:.0%} of raw embreex (goal >= 70%): "
              f"{'met' if ratio >= 0.7 else 'NOT met'}; at {packet_ratio:.0%} of the same random "
              f"rays in jaxlm.baker.embree packets")
    for r in big:
        total = sum(r["stages"].values())
        print(f"goal {r['size']} ({r['texels']:,} texels): total {total:.0f} s (goal <= 180 s): "
              f"{'met' if total <= 180 else 'NOT met'}; peak {r['peak_rss_gb']:.2f} GB (goal <= 6 GB): "
              f"{'met' if r['peak_rss_gb'] <= 6 else 'NOT met'}")


GI_GOALS = {3500: (240, 8), 4800: (480, 12)}   # size: (seconds, GB) on 2 cores


def print_gi_table(rows: list[dict]) -> None:
    print()
    print(f"{'GI size':>7} {'texels':>11} {'sky rays':>13} {'path rays':>13} {'nee rays':>13} "
          f"{'lighting s':>10} {'denoise s':>9} {'total s':>8} {'peak GB':>8}")
    for r in rows:
        print(f"{r['size']:>7} {r['texels']:>11,} {r['rays'].get('sky', 0):>13,} "
              f"{r['rays'].get('indirect.path', 0):>13,} {r['rays'].get('indirect.nee', 0):>13,} "
              f"{r['stages']['lighting']:>10.1f} {r['stages'].get('denoise', 0.0):>9.1f} "
              f"{r['total_s']:>8.1f} {r['peak_rss_gb']:>8.2f}")
    print(f"\n{'GI size':>7} {'pass':>9} {'bake Mray/s':>12} {'slice Mray/s':>13} "
          f"{'ceiling':>8} {'ratio':>6}")
    for r in rows:
        for name in ("sampled", "indirect"):
            print(f"{r['size']:>7} {name:>9} {r['passes'].get(name + '.rays_per_s', 0) / 1e6:>12.2f} "
                  f"{r[name] / 1e6:>13.2f} {r[name + '_ceiling'] / 1e6:>8.2f} "
                  f"{r[name] / r[name + '_ceiling']:>6.0%}")
    print("bake Mray/s: the whole bake's pass; slice: the same pass on a slice of its texels "
          "(median), alternated with its ceiling (median): raw packet rays of the same kind "
          "(module docstring).\n")
    for r in rows:
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in r["stages"].items())
        print(f"GI {r['size']}: stages {stages}; threads {r['threads']}; slice "
              f"{r['slice_texels']:,} texels; closest-hit ceiling {r['closest_ceiling'] / 1e6:.2f}, "
              f"scattered occlusion {r['occlusion_ceiling'] / 1e6:.2f} Mrays/s")
        for name in ("sampled", "indirect"):
            ratio = r[name] / r[name + "_ceiling"]
            print(f"goal GI {r['size']}: {name} pass at {ratio:.0%} of its ceiling (goal >= 60%): "
                  f"{'met' if ratio >= 0.6 else 'NOT met'}")
        if r["size"] in GI_GOALS:
            seconds, gb = GI_GOALS[r["size"]]
            print(f"goal GI {r['size']} ({r['texels']:,} texels): total {r['total_s']:.0f} s "
                  f"(goal <= {seconds} s): {'met' if r['total_s'] <= seconds else 'NOT met'}; "
                  f"peak {r['peak_rss_gb']:.2f} GB (goal <= {gb} GB): "
                  f"{'met' if r['peak_rss_gb'] <= gb else 'NOT met'}")
        if "write" in r["stages"]:
            print(f"GI {r['size']}: the bake written in {r['stages']['write']:.1f} s (in the total); "
                  f"peak with the write {r['peak_rss_with_write_gb']:.2f} GB")


WARM_UP_SIZE = 512      # the GI bake that loads (or compiles) each tree's compiled loops first


def run_child(flag: str, size: int, args, tree: Path | None) -> dict | None:
    """One benchmark child (--child / --gi-child SIZE) in its own process, by this tree's code
    or (tree) by the baseline worktree's; its figures, None if it failed (stderr printed)."""
    script = (tree / "benchmarks" / "bake.py") if tree else Path(__file__).resolve()
    cmd = [sys.executable, str(script), flag, str(size), "--scene", args.scene,
           "--raw-repeats", str(args.raw_repeats)]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    if args.out_dir and tree is None:
        cmd += ["--out-dir", args.out_dir]
    env = dict(os.environ, PYTHONPATH=str(tree)) if tree else None
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tree)
    label = f"{flag[2:]} {size}" + (" (baseline)" if tree else "")
    if proc.returncode != 0:
        print(f"{label}: failed\n{proc.stderr[-3000:]}")
        return None
    print(f"{label}: done in {time.perf_counter() - t0:.0f} s; load average "
          f"{os.getloadavg()[0]:.2f}", flush=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _median_times(runs: list[dict]) -> dict[str, float]:
    """Median seconds over benchmark runs of one row: the lighting stage, each lighting pass,
    the denoiser (where the row denoises), the whole bake."""
    def times(r):
        passes = r.get("passes") or r["lighting_passes"]
        return {"lighting stage": r["stages"]["lighting"],
                **{f"pass {k}": passes[k] for k in ("delta", "sampled", "indirect") if k in passes},
                **({"denoise stage": r["stages"]["denoise"]} if "denoise" in r["stages"] else {}),
                "whole bake": sum(r["stages"].values())}

    each = [times(r) for r in runs]
    return {k: statistics.median(t[k] for t in each) for k in each[0]}


def print_old_new(pairs: list[tuple[str, list[dict], list[dict]]]) -> None:
    """Per benchmark row: the lighting stage, each pass, the denoiser and the whole bake, old
    against new (medians of each side's runs), and the rays each traced."""
    print(f"\n{'row':>8} {'time (median)':>16} {'old s':>9} {'new s':>9} {'new/old':>8}  runs old | new")
    for label, old, new in pairs:
        a, b = _median_times(old), _median_times(new)
        for name in a:
            runs = " ".join(f"{_median_times([r])[name]:.1f}" for r in old) + " | " + " ".join(
                f"{_median_times([r]).get(name, 0.0):.1f}" for r in new)
            print(f"{label:>8} {name:>16} {a[name]:>9.2f} {b.get(name, 0.0):>9.2f} "
                  f"{b.get(name, 0.0) / a[name] if a[name] else 0.0:>8.2f}  {runs}")
        effects = sorted(set(old[0]["rays"]) | set(new[0]["rays"]))
        print(f"{label:>8} rays old: " + ", ".join(f"{e} {old[0]['rays'].get(e, 0):,}" for e in effects))
        print(f"{label:>8} rays new: " + ", ".join(f"{e} {new[0]['rays'].get(e, 0):,}" for e in effects))
    print("old: the --baseline revision's code, new: this tree's; each row's runs alternated "
          "old, new, new, old, ... in this run.")


def main() -> int:
    from benchmarks.baseline import alternated, baseline_tree   # the parent's only (a child runs as a script)

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 3500, 4800],
                        help="direct-only bakes (none: 0)")
    parser.add_argument("--gi-sizes", type=int, nargs="*", default=[],
                        help="whole-level GI bakes (module docstring), e.g. 3500 4800")
    parser.add_argument("--scene", default=str(MONASTERY_SCENE), type=lambda p: str(Path(p).resolve()))
    parser.add_argument("--threads", type=int, default=None, help="default: all cores")
    parser.add_argument("--out-dir", help="keep the bakes as OUT_DIR/monastery_<size>.npz "
                        "(GI: monastery_gi_<size>.npz, written as a timed stage)")
    parser.add_argument("--raw-repeats", type=int, default=2)
    parser.add_argument("--baseline", metavar="REV",
                        help="also bake every size with git revision REV's code, old against new "
                             "(module docstring)")
    parser.add_argument("--baseline-repeats", type=int, default=2,
                        help="with --baseline: bakes of each size per side (default 2)")
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--gi-child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.baseline_repeats < 1:
        parser.error(f"--baseline-repeats must be at least 1, got {args.baseline_repeats}")
    out_for = ((lambda s, kind="": str(Path(args.out_dir) / f"monastery_{kind}{s}.npz")) if args.out_dir
               else (lambda s, kind="": None))
    if args.child:
        print(json.dumps(child(args.child, args.scene, args.threads, out_for(args.child), args.raw_repeats)))
        return 0
    if args.gi_child:
        print(json.dumps(gi_child(args.gi_child, args.scene, args.threads, args.raw_repeats,
                                  out_for(args.gi_child, "gi_"))))
        return 0
    sizes = [s for s in args.sizes if s > 0]
    print(f"bake benchmark: {args.scene}, direct sizes {sizes}, GI sizes {args.gi_sizes}, "
          f"cores {os.cpu_count()}; load average {os.getloadavg()[0]:.2f}"
          + (f"; baseline {args.baseline}" if args.baseline else ""))
    with contextlib.ExitStack() as stack:
        trees = [None]
        if args.baseline:
            trees = [stack.enter_context(baseline_tree(args.baseline)), None]
            for tree in trees:                   # not timed: numba's caches of both trees
                if run_child("--gi-child", WARM_UP_SIZE, args, tree) is None:
                    return 1
        rows, gi_rows, pairs = [], [], []
        order = alternated(*trees, args.baseline_repeats) if args.baseline else trees
        for flag, size, into in [("--child", s, rows) for s in sizes] + [("--gi-child", s, gi_rows)
                                                                          for s in args.gi_sizes]:
            results = [(tree, run_child(flag, size, args, tree)) for tree in order]
            if any(r is None for _, r in results):
                return 1
            into.append([r for tree, r in results if tree is None][-1])
            if args.baseline:
                pairs.append((f"{'GI ' if flag == '--gi-child' else ''}{size}",
                              [r for tree, r in results if tree is not None],
                              [r for tree, r in results if tree is None]))
    if rows:
        print_table(rows)
    if gi_rows:
        print_gi_table(gi_rows)
    if pairs:
        print_old_new(pairs)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
