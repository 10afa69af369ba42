"""Rate–distortion of the shipped lightmap: resident bytes against the error a player sees.

Points, each a `jaxlm.optimize` output of the scene:
- identity at full resolution;
- identity baked at lower resolutions (SIDES of the side): the plain way to save memory;
- optimized at eps 0.5 %, 1 %, 2 %, 4 % (fallback off: the layout itself, even where
  `jaxlm optimize` would ship identity instead).
Bytes: report.json's totals, payload plus indirection, with hq and lq resident (ten maps) and
with one config resident (five maps). Errors:
- texel RMSLE: report.json's mean over the eight lighting maps, against the point's own bake
  (for a reduced-resolution bake that is its own texels, not the full-resolution ones);
- render: the hq lighting as the runtime shader samples it (bilinear, jaxlm.rendering.sampling)
  from CAMERAS, against the full-resolution float bake sampled the same way, over the pixels
  both views hit: mean |Δ log2 luminance| and the share of pixels more than 2 % off.
For each residency case, each optimized point is set against the reduced-resolution identity
curve at the same bytes (interpolated in log bytes): the ratio of render errors (< 1 wins).

  flock /tmp/jaxlm-heavy.lock python -m benchmarks.rate_distortion --cornell 256
  flock /tmp/jaxlm-heavy.lock python -m benchmarks.rate_distortion --monastery 512
  flock /tmp/jaxlm-heavy.lock python -m benchmarks.rate_distortion --baked some_baked.npz

--monastery SIZE reads the benchmark data's monastery_SIZE.npz (`python -m benchmarks.data
--sizes SIZE` makes it) and bakes the reduced resolutions now; --baked has no reduced bakes.
Caveat: the reference is the full-resolution bake itself, so its sampling noise counts as
error for every other bake (the reduced ones) but not for outputs made from it.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.pipeline import optimize
from jaxlm.rendering import (BASIS_MAPS, Camera, default_camera, hit_lighting, sample_baked,
                             sample_optimized, trace_view)
from jaxlm.rendering.shading import luminance

SIDES = (0.5, 0.6, 0.7, 0.8, 0.9)
EPS = (0.005, 0.01, 0.02, 0.04)
SIZE = (256, 256)
CORNELL_CAMERAS = (Camera(eye=(0.0, 0.0, 3.9), target=(0.0, 0.0, 0.0), fov_deg=39.3077),
                   Camera(eye=(0.7, 0.5, 2.2), target=(-0.2, -0.3, -0.6), fov_deg=50.0),
                   Camera(eye=(-0.6, -0.5, 1.6), target=(0.3, 0.4, -1.0), fov_deg=55.0))
OFF = np.log2(1.02)   # "more than 2 % off" in log2 luminance


def view_lighting(baked: Baked, camera: Camera, optimized=None) -> tuple[np.ndarray, np.ndarray]:
    """(hit bool (H, W), hq lighting float32 (H, W, 3), 0 off the hits) of `baked`, or of its
    output `optimized`, sampled bilinearly as the runtime does."""
    view = trace_view(baked, camera, SIZE)
    uv = view.uv[view.hit]
    b = (sample_baked(baked, uv, "hq", BASIS_MAPS) if optimized is None
         else sample_optimized(optimized, baked, uv, "hq", BASIS_MAPS))
    lit = np.zeros(view.hit.shape + (3,), np.float32)
    lit[view.hit] = hit_lighting(view, baked, b, "hq")
    return view.hit, lit


def render_error(reference: list, candidate: list) -> tuple[float, float]:
    """(mean |Δ log2 luminance|, share of pixels > 2 % off) over all cameras' common hits;
    reference, candidate: view_lighting results per camera. Luminance floors at 1e-3 of the
    reference's mean, so black stays comparable."""
    diffs = []
    for (hit_r, lit_r), (hit_c, lit_c) in zip(reference, candidate):
        both = hit_r & hit_c
        lum_r, lum_c = luminance(lit_r[both].astype(np.float64)), luminance(lit_c[both].astype(np.float64))
        floor = 1e-3 * max(lum_r.mean(), 1e-12)
        diffs.append(np.abs(np.log2(np.maximum(lum_c, 0) + floor) - np.log2(lum_r + floor)))
    d = np.concatenate(diffs)
    return float(d.mean()), float((d > OFF).mean())


def point(name: str, baked: Baked, reference: list, cameras, **options) -> dict:
    """One row: optimize `baked` with `options`, its bytes and errors."""
    start = time.perf_counter()
    out = optimize(baked, progress=False, **options)
    b = out.report["bytes"]
    mean_log, share = render_error(reference, [view_lighting(baked, c, out) for c in cameras])
    return {"point": name, "texels": len(baked), "total_both": b["total_both"], "total_one": b["total_one"],
            "indirection": b["indirection"], "texel_rmsle": out.report["mean_rmsle_lighting"],
            "render_dlog2": mean_log, "render_off2": share, "seconds": time.perf_counter() - start}


def baseline_at(rows: list, key: str, nbytes: float) -> float | None:
    """Render error of the identity curve (reduced and full) at `nbytes` of residency `key`,
    linear in log bytes; None outside its range."""
    curve = sorted((r[key], r["render_dlog2"]) for r in rows if r["point"].startswith("identity"))
    xs, ys = np.log([c[0] for c in curve]), [c[1] for c in curve]
    if not xs[0] <= np.log(nbytes) <= xs[-1]:
        return None
    return float(np.interp(np.log(nbytes), xs, ys))


def table(rows: list) -> str:
    """The rows as a markdown table."""
    lines = ["| point | texels | bytes hq+lq | bytes one config | indirection | texel RMSLE | "
             "render mean abs dlog2 lum | render > 2 % off | s |", "|" + "---|" * 9]
    for r in rows:
        lines.append(f"| {r['point']} | {r['texels']:,} | {r['total_both']:,} | {r['total_one']:,} | "
                     f"{r['indirection']:,} | {r['texel_rmsle']:.5f} | {r['render_dlog2']:.5f} | "
                     f"{100 * r['render_off2']:.2f} % | {r['seconds']:.1f} |")
    return "\n".join(lines)


def verdicts(rows: list) -> list[str]:
    """Per residency case and optimized point: its render error against the identity curve's."""
    lines = []
    for key, label in (("total_both", "hq and lq resident"), ("total_one", "one config resident")):
        for r in rows:
            if r["point"].startswith("identity"):
                continue
            base = baseline_at(rows, key, r[key])
            if base is None:
                side = "above full-resolution identity" if r[key] > rows[0][key] else "below the smallest identity bake"
                lines.append(f"{label}: {r['point']} at {r[key]:,} bytes lies {side}: no baseline at these bytes "
                             f"(full identity {rows[0][key]:,} bytes, render error {rows[0]['render_dlog2']:.5f}; "
                             f"this point {r['render_dlog2']:.5f})")
            else:
                verdict = "wins" if r["render_dlog2"] < base else "LOSES"
                lines.append(f"{label}: {r['point']} at {r[key]:,} bytes: render error {r['render_dlog2']:.5f} vs "
                             f"reduced-resolution identity {base:.5f} at the same bytes: "
                             f"{r['render_dlog2'] / base:.2f}x, {verdict}")
    return lines


def run(full: Baked, bake_at, cameras) -> list:
    """All points for one data set; bake_at(scale) bakes it at a reduced side (None: skip)."""
    reference = [view_lighting(full, c) for c in cameras]
    rows = [point("identity full", full, reference, cameras, layout="identity")]
    if bake_at is not None:
        for side in SIDES:
            try:
                reduced = bake_at(side)
            except JaxlmError as e:   # e.g. more charts than a small atlas holds
                print(f"identity x{side}: no bake ({e})")
                continue
            rows.append(point(f"identity x{side}", reduced, reference, cameras, layout="identity"))
    for eps in EPS:
        rows.append(point(f"optimized eps {100 * eps:g}%", full, reference, cameras, eps=eps, fallback=False))
    return rows


def reduced_monastery(bake_monastery, size: int, side: float) -> Baked:
    """The monastery baked now at (side·size)² (benchmarks.data.bake_monastery), in memory."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "baked.npz"
        bake_monastery(round(size * side), path)
        return Baked.load(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cornell", type=int, metavar="RES", help="bake the Cornell box at RES² (and at SIDES of it)")
    parser.add_argument("--monastery", type=int, metavar="SIZE",
                        help="the benchmark data's monastery bake at SIZE² (and bakes at SIDES of it)")
    parser.add_argument("--baked", help="a baked.npz (no reduced-resolution bakes: identity at full res only)")
    parser.add_argument("--json", help="also write the rows here")
    args = parser.parse_args()
    if args.cornell:
        from jaxlm.studies.bakes import bake_cornell

        full, cameras = bake_cornell(args.cornell), CORNELL_CAMERAS
        bake_at = lambda side: bake_cornell(max(8, round(args.cornell * side)))
    elif args.monastery:
        from benchmarks.data import bake_monastery
        from jaxlm.studies.data import missing_bake, monastery_bake

        if not monastery_bake(args.monastery).exists():
            raise SystemExit(missing_bake(args.monastery))
        full = Baked.load(monastery_bake(args.monastery))
        cameras, bake_at = (default_camera(full, SIZE),), lambda side: reduced_monastery(bake_monastery, args.monastery, side)
    else:
        full = Baked.load(args.baked)
        cameras, bake_at = (default_camera(full, SIZE),), None
    rows = run(full, bake_at, cameras)
    print(table(rows))
    print()
    print("\n".join(verdicts(rows)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
