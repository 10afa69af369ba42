"""Rate–distortion of the shipped lightmap: resident bytes against the error a player sees.

One table and one plot per data set. Points, each a `jaxlm.optimize` output (fallback off:
the layout itself, even where `jaxlm optimize` would ship another):
- identity at full resolution;
- identity baked at lower resolutions (SIDES of the side): the plain way to save memory;
- optimized at eps 0.5 %, 1 %, 2 %, 4 %;
- blocks (whole 4x4 blocks shared, one indirection entry per block) at the same eps;
- `jaxlm optimize`'s default choice (layout auto) with one config and with both resident, and
  its choice within each reduced identity bake's one-config bytes (--budget).
Bytes: report.json's totals, payload plus indirection, with hq and lq resident (ten maps) and
with one config resident (five maps). Errors:
- render: the hq lighting as the runtime shader samples it (bilinear, jaxlm.rendering.sampling)
  from the data set's fixed cameras, against a HIGH-SAMPLE float bake of the scene at full
  resolution sampled the same way, over the pixels both views hit: mean |Δ log2 luminance|
  and the share of pixels more than 2 % off;
- texel RMSLE: report.json's mean over the eight lighting maps, against the point's own bake
  (for a reduced-resolution bake its own texels), and the worst map's over the mean;
- shaded (proxy): report.json "shaded_dlog2", the texel-space estimate `jaxlm optimize
  --max-error` uses; render vs bake: the render error against the float bake itself (what
  compression alone adds, which the proxy estimates); the floor line: the float bake against
  the reference (what no layout of this bake can go below).
Verdicts, per residency case: at each byte budget (the bytes of each identity point) the best
jaxlm layout that fits against the identity bake of that budget, and each jaxlm point against
the identity curve interpolated (in log bytes) at its own bytes; ratios of render error, < 1
wins. The goal (issue 12): best layout <= 0.7x the reduced-resolution baseline's render error
at the same bytes on the GI monastery, one config resident. Issue 13's goals: the default
choice <= 0.85x the render error of what optimize shipped before (before_line), the worst map's
RMSLE <= 1.5x the mean (balance_line); and how well the proxy predicts (proxy_line).

Data sets (--sets, default all):
- cornell: the built-in Cornell box (rect lamp, one bounce, 64 spp, denoised) at --cornell²
  (default 256), reference at REFERENCE_SAMPLES spp;
- monastery_direct: benchmarks/scenes/monastery.json (sun and point lights, direct only) at
  --monastery² (default 512; the benchmark data's bake when present). Its lights are all delta
  lights, traced with one exact shadow ray each: the bake has no sampled effect, so it is its
  own reference. Reduced bakes the level's charts do not fit in are said and skipped;
- monastery_gi: a crop of the level (benchmarks.bake_noise.monastery_crop: 10 m square, sun +
  sky, one bounce, 64 spp, denoised) at --gi² (default 256), reference at REFERENCE_SAMPLES spp.
Bakes are cached in bench_data()/rate_distortion/ (--fresh rebakes); the rows and plots go to
--out (default that folder): <set>.json, <set>.png (notebooks/accuracy_vs_time.ipynb plots the
JSON rows at full size). The measuring is jaxlm.studies (fronts.rate_distortion_point,
view_error.runtime_lighting / render_error).

  flock /tmp/jaxlm-heavy.lock python -m benchmarks.rate_distortion [--sets cornell monastery_gi]
  python -m benchmarks.rate_distortion --sets monastery_gi --sides 0.5 0.6 0.7 0.8 0.9 0.92 0.95

(the second: identity bakes at the blocks layout's bytes too). A run's output, rows and plots
are kept in notebooks/results/rate_distortion/.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.rendering import Camera
from jaxlm.rendering.camera import auto_camera
from jaxlm.studies.fronts import (RESIDENCY, baseline_at, budget_verdicts, plot_rate_distortion,
                                  rate_distortion_point)
from jaxlm.studies.view_error import render_error, runtime_lighting

SIDES = (0.5, 0.6, 0.7, 0.8, 0.9)
EPS = (0.005, 0.01, 0.02, 0.04)
SIZE = (256, 256)
REFERENCE_SAMPLES = 1024
GOAL = 0.7   # best layout / reduced-resolution identity, render error, same bytes
GOAL_BEFORE = 0.85   # issue 13: the default choice / the layout shipped before it, render error
GOAL_BALANCE = 1.5   # issue 13: worst lighting map's RMSLE / the mean map's
AUTO_POINT = "auto default"
BEFORE_POINT = "optimized eps 1%"   # what `jaxlm optimize` shipped by default before issue 13 (see before_line)
CORNELL_CAMERAS = (Camera(eye=(0.0, 0.0, 3.9), target=(0.0, 0.0, 0.0), fov_deg=39.3077),
                   Camera(eye=(0.7, 0.5, 2.2), target=(-0.2, -0.3, -0.6), fov_deg=50.0),
                   Camera(eye=(-0.6, -0.5, 1.6), target=(0.3, 0.4, -1.0), fov_deg=55.0))
COURTYARD = Camera(eye=(28.0, 22.0, 34.0), target=(0.0, 4.0, 0.0), fov_deg=55.0)   # jaxlm.studies.bakes


# ----------------------------------------------------------------------------- data sets
@dataclass(frozen=True)
class DataSet:
    """A scene to measure: scene(resolution, samples) -> jaxlm Scene; samples the bake's,
    reference_samples the reference bake's (None: the bake has no sampled effect and is its
    own reference); cameras(full bake) the fixed views."""

    name: str
    scene: Callable
    resolution: int
    samples: int
    reference_samples: int | None
    cameras: Callable[[Baked], tuple[Camera, ...]]


def turned_cameras(camera: Camera, n: int = 3) -> tuple[Camera, ...]:
    """`camera` and n − 1 copies turned about the vertical (y) axis through its target by
    equal steps: fixed views of one place from several sides."""
    target, offset = np.asarray(camera.target), np.asarray(camera.eye) - np.asarray(camera.target)
    views = []
    for k in range(n):
        a = 2 * np.pi * k / n
        turned = np.array([offset[0] * np.cos(a) + offset[2] * np.sin(a), offset[1],
                           -offset[0] * np.sin(a) + offset[2] * np.cos(a)])
        views.append(Camera(eye=tuple(target + turned), target=tuple(target), fov_deg=camera.fov_deg))
    return tuple(views)


def cornell_scene(resolution: int, samples: int):
    from jaxlm.baker.scene import builtin_scene, with_settings

    return with_settings(builtin_scene("cornell"), resolution=resolution, samples=samples)


def monastery_direct_scene(resolution: int, samples: int):
    from jaxlm.baker.scene import load_scene, with_settings
    from jaxlm.reference.scenes import MONASTERY_SCENE

    return with_settings(load_scene(MONASTERY_SCENE), resolution=resolution, samples=samples)


def monastery_gi_scene(folder: Path) -> Callable:
    """scene(resolution, samples) of the GI crop, its OBJ written once into `folder`."""
    from benchmarks.bake_noise import monastery_crop
    from jaxlm.baker.scene import scene_from_dict

    crop = {}

    def scene(resolution: int, samples: int):
        if not crop:
            crop["dict"], crop["folder"] = monastery_crop(1.0, 10.0, 450.0, folder)
        d = dict(crop["dict"], bake={"resolution": resolution, "bounces": 1, "samples": samples, "seed": 0,
                                     "denoise": True})
        return scene_from_dict(d, base_dir=crop["folder"])
    return scene


def data_sets(args, cache: Path) -> dict[str, DataSet]:
    return {
        "cornell": DataSet("cornell", cornell_scene, args.cornell, 64, REFERENCE_SAMPLES, lambda b: CORNELL_CAMERAS),
        "monastery_direct": DataSet("monastery_direct", monastery_direct_scene, args.monastery, 64, None,
                                    lambda b: turned_cameras(COURTYARD)),
        "monastery_gi": DataSet("monastery_gi", monastery_gi_scene(cache), args.gi, 64, REFERENCE_SAMPLES,
                                lambda b: turned_cameras(auto_camera(b.mesh_vertices, fov_deg=40.0))),
    }


def cached_bake(data: DataSet, resolution: int, samples: int, cache: Path, fresh: bool) -> Baked:
    """The data set baked at resolution² and `samples`, from cache/<name>_<res>_<spp>.npz (the
    benchmark data's monastery bake for monastery_direct at its size) or baked now and cached."""
    from jaxlm.baker.bake import bake_scene
    from jaxlm.studies.data import monastery_bake

    path = cache / f"{data.name}_{resolution}_{samples}.npz"
    if data.name == "monastery_direct" and monastery_bake(resolution).is_file() and not path.is_file():
        path = monastery_bake(resolution)
    if path.is_file() and not fresh:
        return Baked.load(path)
    start = time.perf_counter()
    baked = bake_scene(data.scene(resolution, samples), progress=False, log=None).baked()
    print(f"{data.name}: baked {resolution}² at {samples} spp in {time.perf_counter() - start:.0f} s", flush=True)
    path = cache / f"{data.name}_{resolution}_{samples}.npz"
    baked.save(path)
    return baked


# ----------------------------------------------------------------------------- measuring
def point(name: str, baked: Baked, reference: list, cameras, **options) -> dict:
    """One row (jaxlm.studies.fronts.rate_distortion_point), said as it lands."""
    row = rate_distortion_point(name, baked, reference, cameras, SIZE, **options)
    print(f"  {name}: {row['layout']} eps {100 * row['eps']:g}%, {row['total_one']:,} bytes one config, "
          f"render {row['render_dlog2']:.5f}, worst map {row['worst_map']} {row['worst_vs_mean']:.2f}x the mean "
          f"({row['seconds']:.0f} s)", flush=True)
    return row


def run(data: DataSet, cache: Path, fresh: bool, sides=SIDES, eps_grid=EPS, budgets: bool = True
        ) -> tuple[list, float]:
    """All points of one data set (identity also baked at `sides` of the side; the fixed layouts
    at eps_grid; `jaxlm optimize`'s default choice for each residency and, with `budgets`, the
    choice within each reduced identity bake's and BEFORE_POINT's one-config bytes), and the
    float bake's own render error (the floor)."""
    full = cached_bake(data, data.resolution, data.samples, cache, fresh)
    reference_bake = (full if data.reference_samples is None
                      else cached_bake(data, data.resolution, data.reference_samples, cache, fresh))
    cameras = data.cameras(full)
    reference = [runtime_lighting(reference_bake, c, SIZE) for c in cameras]
    bake_views = [runtime_lighting(full, c, SIZE) for c in cameras]
    print(f"  floor: the float bake itself (no compression), render {render_error(reference, bake_views)[0]:.5f}",
          flush=True)
    at_full = dict(reference=reference, cameras=cameras, bake_views=bake_views)
    rows = [point("identity full", full, layout="identity", **at_full)]
    for side in sides:
        try:
            reduced = cached_bake(data, max(8, round(data.resolution * side)), data.samples, cache, fresh)
        except JaxlmError as e:   # e.g. more charts than a small atlas holds
            print(f"{data.name}: identity x{side}: no bake ({e})")
            continue
        rows.append(point(f"identity x{side}", reduced, reference, cameras, layout="identity"))
    for layout in ("optimized", "blocks"):
        for eps in eps_grid:
            rows.append(point(f"{layout} eps {100 * eps:g}%", full, layout=layout, eps=eps, **at_full))
    for resident in ("one", "both"):
        rows.append(point(f"{AUTO_POINT} ({resident})", full, layout="auto", resident=resident, **at_full))
    bases = [r for r in rows if (is_identity(r) and r["point"] != "identity full") or r["point"] == BEFORE_POINT]
    for base in bases if budgets else []:
        try:
            rows.append(point(f"auto budget {base['point']} ({base['total_one']:,})", full, layout="auto",
                              budget=base["total_one"], **at_full))
        except JaxlmError as e:
            print(f"  auto budget {base['point']}: {e}")
    return rows, render_error(reference, bake_views)[0]


# ----------------------------------------------------------------------------- verdicts
def is_identity(row: dict) -> bool:
    return row["layout"] == "identity"


def verdict_lines(name: str, rows: list) -> list[str]:
    """The plain verdicts of a data set (module doc)."""
    lines = []
    for key, label in RESIDENCY:
        lines.append(f"{name}, {label}:")
        for v in budget_verdicts(rows, key):
            base = v["identity"]
            if v["best"] is None:
                lines.append(f"  budget {v['budget']:,} bytes ({base['point']}, render {base['render_dlog2']:.5f}): "
                             f"no jaxlm layout fits; {base['point']} wins")
                continue
            best, ratio = v["best"], v["ratio"]
            winner = f"{best['point']} wins by {1 / ratio:.2f}x" if ratio < 1 else f"{base['point']} wins by {ratio:.2f}x"
            lines.append(f"  budget {v['budget']:,} bytes: best jaxlm {best['point']} ({best[key]:,} bytes, render "
                         f"{best['render_dlog2']:.5f}) vs {base['point']} ({base['render_dlog2']:.5f}): "
                         f"{ratio:.2f}x, {winner}")
        for r in rows:
            if is_identity(r):
                continue
            base = baseline_at(rows, key, r[key])
            if base is None:
                side = "above full-resolution identity" if r[key] > rows[0][key] else "below the smallest identity bake"
                lines.append(f"  {r['point']} at {r[key]:,} bytes lies {side}: no baseline at these bytes")
            else:
                lines.append(f"  {r['point']} at {r[key]:,} bytes: {r['render_dlog2'] / base:.2f}x the identity curve "
                             f"there ({'wins' if r['render_dlog2'] < base else 'LOSES'})")
    return lines


def goal_line(rows: list) -> str:
    """The issue's goal on one data set, one config resident: each jaxlm point that takes fewer
    bytes than full-resolution identity against the reduced-resolution identity curve at its
    bytes (baseline_at); met where the ratio is <= GOAL."""
    key, full = "total_one", next(r for r in rows if r["point"] == "identity full")
    ratios = []
    for r in rows:
        base = None if is_identity(r) or r[key] >= full[key] else baseline_at(rows, key, r[key])
        if base is not None:
            ratios.append((r["render_dlog2"] / base, r))
    head = f"goal (<= {GOAL}x the reduced-resolution identity at the same bytes, one config resident):"
    if not ratios:
        return f"{head} NOT MET: no jaxlm layout takes fewer bytes than full-resolution identity"
    ratio, best = min(ratios, key=lambda t: t[0])
    met = [r["point"] for q, r in ratios if q <= GOAL]
    return (f"{head} {'MET' if met else 'NOT MET'}; best {best['point']} at {best[key]:,} bytes: {ratio:.2f}x; "
            f"met by {len(met)} of {len(ratios)} points below full-resolution bytes{': ' + ', '.join(met) if met else ''}")


def table(rows: list) -> str:
    """The rows as a markdown table."""
    lines = ["| point | layout | texels | bytes hq+lq | bytes one config | indirection | texel RMSLE | "
             "worst map / mean | shaded (proxy) | render vs bake | render mean abs dlog2 lum | "
             "render > 2 % off | s |", "|" + "---|" * 13]
    for r in rows:
        vs_bake = f"{r['render_vs_bake']:.5f}" if "render_vs_bake" in r else "-"
        lines.append(f"| {r['point']} | {r['layout']} {100 * r['eps']:g}% | {r['texels']:,} | {r['total_both']:,} | "
                     f"{r['total_one']:,} | {r['indirection']:,} | {r['texel_rmsle']:.5f} | "
                     f"{r['worst_map']} {r['worst_vs_mean']:.2f}x | {r['shaded_dlog2']:.5f} | {vs_bake} | "
                     f"{r['render_dlog2']:.5f} | {100 * r['render_off2']:.2f} % | {r['seconds']:.1f} |")
    return "\n".join(lines)


def before_line(rows: list, floor: float | None) -> str:
    """Issue 13's goal against the layout shipped before it, one config resident: before this
    issue `jaxlm optimize` shipped BEFORE_POINT unless it lost to identity on both one-config
    bytes and texel RMSLE (then blocks eps 1%, or identity). Compared: the default choice now
    (AUTO_POINT, one), and the choice within the before layout's own bytes (same bytes); floor:
    the float bake's own render error, below which no layout of this bake goes."""
    by = {r["point"]: r for r in rows}
    full, before = by["identity full"], by.get(BEFORE_POINT)
    if before is None:
        return "goal vs before: not measured (no eps 1% row)"
    if before["total_one"] >= full["total_one"] and before["texel_rmsle"] >= full["texel_rmsle"]:
        before = by.get("blocks eps 1%", full)
        if before["total_one"] >= full["total_one"] and before["texel_rmsle"] >= full["texel_rmsle"]:
            before = full
    head = (f"goal vs before (<= {GOAL_BEFORE}x the render error of what optimize shipped before, one config): "
            f"before {before['point']} {before['total_one']:,} bytes, render {before['render_dlog2']:.5f}")
    parts = []
    for name in (f"{AUTO_POINT} (one)", f"auto budget {BEFORE_POINT} ({by[BEFORE_POINT]['total_one']:,})"):
        now = by.get(name)
        if now is not None:
            ratio = now["render_dlog2"] / before["render_dlog2"]
            parts.append(f"{name} ({now['layout']} eps {100 * now['eps']:g}%) {now['total_one']:,} bytes, render "
                         f"{now['render_dlog2']:.5f}: {ratio:.2f}x at {now['total_one'] / before['total_one']:.2f}x "
                         f"the bytes, {'MET' if ratio <= GOAL_BEFORE else 'NOT MET'}")
    if floor is not None:
        parts.append(f"the float bake itself: {floor:.5f} ({floor / before['render_dlog2']:.2f}x before: the least "
                     f"any layout of this bake can reach)")
    return head + "; " + "; ".join(parts)


def balance_line(rows: list) -> str:
    """Issue 13's balance goal: the worst lighting map's RMSLE over the mean map's, for the
    default choice and for every row (identity's own, for comparison)."""
    by = {r["point"]: r for r in rows}
    worst = max(rows, key=lambda r: r["worst_vs_mean"])
    default = by.get(f"{AUTO_POINT} (one)", by["identity full"])
    return (f"balance (worst map <= {GOAL_BALANCE}x the mean): default {default['worst_map']} "
            f"{default['worst_vs_mean']:.2f}x ({'MET' if default['worst_vs_mean'] <= GOAL_BALANCE else 'NOT MET'}); "
            f"identity full {by['identity full']['worst_map']} {by['identity full']['worst_vs_mean']:.2f}x; "
            f"worst row {worst['point']} {worst['worst_map']} {worst['worst_vs_mean']:.2f}x")


def proxy_line(rows: list) -> str:
    """How well the shaded error (texel space, no render) predicts the render error compression
    adds (render vs the bake), over the full-resolution rows: Pearson and rank correlation and
    the ratio's spread."""
    pairs = np.array([(r["shaded_dlog2"], r["render_vs_bake"]) for r in rows if "render_vs_bake" in r])
    if len(pairs) < 3:
        return "proxy: too few rows"
    ranks = pairs.argsort(axis=0).argsort(axis=0)
    ratio = pairs[:, 1] / np.maximum(pairs[:, 0], 1e-12)
    return (f"proxy (shaded error vs render error against the bake, {len(pairs)} rows): Pearson "
            f"{np.corrcoef(pairs.T)[0, 1]:.3f}, rank {np.corrcoef(ranks.T)[0, 1]:.3f}; render/shaded "
            f"{ratio.min():.2f}-{ratio.max():.2f}")


def plot(name: str, rows: list, path: Path) -> None:
    """The data set's plot (jaxlm.studies.fronts.plot_rate_distortion) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    plot_rate_distortion(name, rows, axes)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    from jaxlm.studies.data import bench_data

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sets", nargs="+", choices=("cornell", "monastery_direct", "monastery_gi"),
                        default=["cornell", "monastery_direct", "monastery_gi"])
    parser.add_argument("--cornell", type=int, default=256, metavar="RES", help="Cornell box atlas side")
    parser.add_argument("--monastery", type=int, default=512, metavar="RES", help="direct-only monastery atlas side")
    parser.add_argument("--gi", type=int, default=256, metavar="RES", help="GI monastery crop atlas side")
    parser.add_argument("--out", type=Path, help="rows and plots (default bench_data()/rate_distortion)")
    parser.add_argument("--fresh", action="store_true", help="rebake instead of reading cached bakes")
    parser.add_argument("--sides", type=float, nargs="+", default=list(SIDES),
                        help="the reduced resolutions of the identity baseline, as fractions of the side")
    parser.add_argument("--eps", type=float, nargs="+", default=list(EPS),
                        help="the eps of the fixed optimized and blocks points")
    parser.add_argument("--no-budgets", dest="budgets", action="store_false",
                        help="leave out the default choice within each reduced identity bake's bytes")
    parser.add_argument("--report", action="store_true",
                        help="measure nothing: print the table and verdicts of the rows in --out and replot")
    args = parser.parse_args()
    cache = bench_data() / "rate_distortion"
    cache.mkdir(parents=True, exist_ok=True)
    out = args.out or cache
    out.mkdir(parents=True, exist_ok=True)
    sets = data_sets(args, cache)
    for name in args.sets:
        print(f"\n## {name}", flush=True)
        if args.report:
            rows, floor = json.loads((out / f"{name}.json").read_text()), None
        else:
            rows, floor = run(sets[name], cache, args.fresh, args.sides, args.eps, args.budgets)
        print(table(rows))
        print()
        print("\n".join(verdict_lines(name, rows)))
        print(goal_line(rows))
        for line in (before_line(rows, floor), balance_line(rows), proxy_line(rows)):
            print(line)
        if not args.report:
            (out / f"{name}.json").write_text(json.dumps(rows, indent=1))
        plot(name, rows, out / f"{name}.png")
        print(f"wrote {out / f'{name}.json'}, {out / f'{name}.png'}", flush=True)


if __name__ == "__main__":
    main()
