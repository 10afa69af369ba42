"""What accuracy costs in time: the BC6H lighting maps of one layout encoded as before this
refinement existed, fitted to their reads (jaxlm.bc.texel_refine: every texel and padding tap
counts once, stored values the texels' log-space mean), then refined with more optax steps.

For one bake and layout (the merge and blocks stages run once), every row encodes the eight
lighting maps of the same packed atlas:
- "before": jaxlm.bc.encode_texture on the packed linear means, every pixel weighted 1 (the
  encode loop of `jaxlm optimize` before jaxlm.bc.texel_refine);
- "reads, mode 11": texel_refine.encode_read with steps 0, no polish and all_modes False (the
  weighted mode-11 encoder only);
- "refine K": texel_refine.refine from the "reads, mode 11" blocks, K Adam steps then POLISH
  rounds of the exact polish (K = 0: the polish alone), without the all-mode encoder;
- "reads + all modes": texel_refine.encode_read as `jaxlm optimize` runs it: the compiled
  encoder of every mode, weighted by the reads (texel_refine.READ_ENCODER).
The row `jaxlm optimize` runs (texel_refine's defaults) is marked *.
Per row: seconds (the eight maps: encode, or encode + refine; after a warm-up that compiles), the weighted loss Σ w·(m(d) − ȳ)²
summed over the maps, each map's texel RMSLE as report.json measures it (every texel against
the decoded map at its remap_xy), their mean and worst/mean, and with --reference the render
error of the hq maps (benchmarks.rate_distortion's cameras and measure: mean |Δ log2
luminance| against the reference bake sampled the same way; first the float bake's own, the floor).

  python -m benchmarks.refine                                  # the GI monastery crop (256², its 1024-spp reference)
  python -m benchmarks.refine --baked .bench_data/monastery_1024.npz --no-render --steps 16
  python -m benchmarks.refine --json notebooks/results/refine.json
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np

from jaxlm import bc, pipeline
from jaxlm.bc import texel_refine
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import LIGHTING, texture_columns
from jaxlm.contracts.optimized import BLOCKS
from jaxlm.contracts.files import write_json
from jaxlm.merging import criterion
from jaxlm.studies.data import bench_data

GI = bench_data() / "rate_distortion" / "monastery_gi_256_64.npz"
GI_REFERENCE = bench_data() / "rate_distortion" / "monastery_gi_256_1024.npz"
STEPS = (0, 4, 16, 64)
POLISH = 1   # polish rounds after the steps of each "refine K" row


def packing_of(baked: Baked, layout: str, eps: float):
    """The merge and blocks stages of `jaxlm optimize` (pipeline internals): (Merged, Packing)."""
    if layout == BLOCKS:
        merged, sharing = pipeline.share_blocks(baked, eps=eps, abs_tol=criterion.DEFAULT_ABS_TOL,
                                                seed=0, progress=False)
        return merged, pipeline.block_packing(merged, baked, sharing)
    merged = pipeline._merge(baked.texels, layout=layout, method="fast", eps=eps,
                             abs_tol=criterion.DEFAULT_ABS_TOL, seed=0, progress=False)
    return merged, pipeline._blocks(merged, baked, layout, False)


def map_rmsle(baked: Baked, packing, encoded: dict) -> dict:
    """Texel RMSLE per lighting map (pipeline.texture_errors at each texel's remap_xy)."""
    xy = packing.remap_xy
    return {t: pipeline.texture_errors(bc.decode_texture(encoded[t])[xy[:, 1], xy[:, 0]],
                                       baked.texels[:, texture_columns(t)], False)["rmsle"] for t in LIGHTING}


def row(name: str, seconds: float, baked, packing, encoded: dict, loss: float, render=None) -> dict:
    rmsle = map_rmsle(baked, packing, encoded)
    mean = float(np.mean(list(rmsle.values())))
    r = {"row": name, "seconds": seconds, "loss": loss, "rmsle": rmsle, "mean_rmsle": mean,
         "worst_vs_mean": max(rmsle.values()) / mean}
    if render is not None:
        r["render_dlog2"], r["render_off2"] = render(encoded)
    print(f"{name:>18}  {seconds:7.2f} s  loss {loss:10.4f}  mean RMSLE {mean:.5f}  worst/mean "
          f"{r['worst_vs_mean']:.2f}" + (f"  render {r['render_dlog2']:.5f}" if render else ""), flush=True)
    return r


def renderer(baked: Baked, reference_bake: Baked, layout: str, eps: float, cameras: str = "auto"):
    """encoded lighting maps -> (render mean |Δ log2 lum|, share > 2 % off) from one of the
    rate–distortion benchmark's camera sets (auto: the GI crop's, turned about the mesh's auto
    camera; cornell; courtyard: the direct-only monastery's), through the output `jaxlm
    optimize` makes of this layout."""
    from benchmarks.rate_distortion import CORNELL_CAMERAS, COURTYARD, SIZE, turned_cameras
    from jaxlm.rendering.camera import auto_camera
    from jaxlm.studies.view_error import render_error, runtime_lighting

    cameras = {"auto": lambda: turned_cameras(auto_camera(baked.mesh_vertices, fov_deg=40.0)),
               "cornell": lambda: CORNELL_CAMERAS, "courtyard": lambda: turned_cameras(COURTYARD)}[cameras]()
    reference = [runtime_lighting(reference_bake, c, SIZE) for c in cameras]
    out = pipeline.optimize(baked, layout=layout, eps=eps, fallback=False, progress=False)

    def render(encoded: dict | None):
        """None: the float bake itself (the error no encoding can go below)."""
        candidate = None if encoded is None else replace(out, textures={**out.textures, **encoded})
        return render_error(reference, [runtime_lighting(baked, c, SIZE, candidate) for c in cameras])
    return render


def run(baked: Baked, layout: str, eps: float, steps, render=None, padding_weight=None) -> list[dict]:
    """The rows (module doc); padding_weight: a padding read's weight (None: texel_refine's)."""
    merged, packing = packing_of(baked, layout, eps)
    start = time.perf_counter()
    reads = pipeline.encoder_reads(baked, packing, layout)
    reads_seconds = time.perf_counter() - start
    if padding_weight is not None:
        reads = replace(reads, weight=np.where(reads.weight == 1.0, 1.0, padding_weight))
    weights = texel_refine.read_weights(reads)
    images = {t: packing.values[:, texture_columns(t)][packing.source] for t in LIGHTING}
    targets = {t: texel_refine.pixel_targets(baked.texels[:, texture_columns(t)][reads.rows], reads, images[t])
               for t in LIGHTING}
    loss = lambda enc: sum(texel_refine.weighted_loss(enc[t], targets[t], weights) for t in LIGHTING)  # noqa: E731
    print(f"{len(baked):,} texels, layout {layout} eps {eps:g}: {len(merged.merged):,} merged, atlas "
          f"{packing.size[0]}x{packing.size[1]}, {len(reads.rows):,} reads (found in {reads_seconds:.1f} s); load "
          f"{os.getloadavg()[0]:.2f}", flush=True)
    rows = []
    if render is not None:
        floor = render(None)
        print(f"{'float bake':>18}  render {floor[0]:.5f} (uncompressed: the floor)", flush=True)
        rows.append({"row": "float bake", "render_dlog2": floor[0], "render_off2": floor[1]})
    before, seconds = timed_maps(lambda t: bc.encode_texture(images[t]))
    rows.append(row("before", seconds, baked, packing, before, loss(before), render))
    values = {t: baked.texels[:, texture_columns(t)][reads.rows] for t in LIGHTING}
    fitted, encode_seconds = timed_maps(lambda t: texel_refine.encode_read(images[t], values[t], reads, weights,
                                                                           steps=0, polish_rounds=0, all_modes=False))
    rows.append(row("reads, mode 11", encode_seconds, baked, packing, fitted, loss(fitted), render))
    default = (texel_refine.DEFAULT_STEPS, texel_refine.DEFAULT_POLISH_ROUNDS)
    for k in steps:
        refined, seconds = timed_maps(lambda t: texel_refine.refine(fitted[t], targets[t], weights, steps=k,
                                                                     polish_rounds=POLISH))
        mark = "*" if (k, POLISH) == default else ""
        rows.append(row(f"refine {k}{mark}", encode_seconds + seconds, baked, packing, refined, loss(refined), render))
    both, seconds = timed_maps(lambda t: texel_refine.encode_read(images[t], values[t], reads, weights,
                                                                  steps=0, polish_rounds=0))
    rows.append(row("reads + all modes" + "*" * (default == (0, 0)), seconds, baked, packing, both, loss(both), render))
    return rows


def timed_maps(encode_map) -> tuple[dict, float]:
    """{map: encode_map(map)} over the eight lighting maps and its seconds, after one untimed
    warm-up call (the compilation: one per chunk shape, the same for every map)."""
    encode_map(LIGHTING[0])
    start = time.perf_counter()
    out = {t: encode_map(t) for t in LIGHTING}
    return out, time.perf_counter() - start


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--baked", default=str(GI), help="baked.npz to measure (default: the GI monastery crop)")
    p.add_argument("--reference", default=str(GI_REFERENCE),
                   help="the high-sample bake the render error compares with (default: the GI crop's)")
    p.add_argument("--render", action=argparse.BooleanOptionalAction, default=True,
                   help="measure the render error too (needs --reference and a mesh)")
    p.add_argument("--cameras", choices=("auto", "cornell", "courtyard"), default="auto",
                   help="the rate-distortion benchmark's camera set of the render error")
    p.add_argument("--layout", default="optimized", choices=("optimized", "sorted", "identity", BLOCKS))
    p.add_argument("--eps", type=float, default=criterion.DEFAULT_EPS)
    p.add_argument("--steps", type=int, nargs="+", default=list(STEPS), help="refinement steps of the rows")
    p.add_argument("--padding-weight", type=float, default=texel_refine.PADDING_WEIGHT,
                   help="how much a padding pixel's read counts against a texel's")
    p.add_argument("--json", help="write the rows here as JSON")
    args = p.parse_args(argv)
    if any(k < 0 for k in args.steps):
        p.error("--steps must be ≥ 0")
    if not 0 < args.padding_weight <= 1:
        p.error("--padding-weight must be in (0, 1]")
    baked = Baked.load(args.baked)
    render = (renderer(baked, Baked.load(args.reference), args.layout, args.eps, args.cameras)
              if args.render else None)
    rows = run(baked, args.layout, args.eps, args.steps, render, args.padding_weight)
    print(f"uptime load: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        write_json(args.json, {"baked": os.path.basename(args.baked), "layout": args.layout, "eps": args.eps,
                               "cameras": args.cameras if args.render else None,
                               "padding_weight": args.padding_weight,
                               "load": os.getloadavg()[0], "rows": rows})


if __name__ == "__main__":
    main()
