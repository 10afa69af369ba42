"""`jaxlm bake`: bake a scene's 30-channel lightmap data into baked.npz (bake/ does the work)."""

from __future__ import annotations

import argparse



def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "bake", help="bake a scene into baked.npz (Embree + xatlas)",
        description="Bake the hq and lq lightmaps of a scene: per texel the direction and "
                    "irradiance of the dominant light and the irradiance of the three Half-Life 2 "
                    "RNM basis normals (30 floats). Writes baked.npz atomically. Options given "
                    "here override the scene's \"bake\" settings.")
    parser.add_argument("scene", metavar="SCENE",
                        help="a scene .json file, a mesh file (.obj/.ply/.glb/.stl, baked under a "
                             "default sun), or a built-in scene name: cornell")
    parser.add_argument("-o", "--output", required=True, metavar="BAKED.npz",
                        help="where to write the baked data (the baked.npz contract)")
    parser.add_argument("--exr", metavar="DIR",
                        help="also write the ten maps {hq,lq}_{dir,dom,b0,b1,b2}.exr into DIR "
                             "(float RGB, atlas layout, empty texels filled from the nearest one)")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--resolution", type=int, metavar="R",
                      help="atlas width = height in texels (default: the scene's, else 1024)")
    size.add_argument("--texels-per-unit", type=float, metavar="T",
                      help="texel density in texels per world unit instead of a fixed resolution")
    parser.add_argument("--samples", type=int, metavar="S",
                        help="samples per texel for the sampled effects: rect lights, sky, indirect")
    parser.add_argument("--noise-target", type=float, metavar="E",
                        help="adaptive sampling: stop sampling a texel once the relative standard "
                             "error of its light falls to E (e.g. 0.01), or at --samples; prints "
                             "the samples spent (default: the scene's bake.noise_target, else "
                             "fixed --samples per texel)")
    parser.add_argument("--bounces", type=int, metavar="B",
                        help="indirect bounces (0 = direct light only)")
    parser.add_argument("--seed", type=int, metavar="SEED",
                        help="random seed; the same scene, settings and seed give the same bytes")
    parser.add_argument("--denoise", action=argparse.BooleanOptionalAction, default=None,
                        help="denoise the sampled part with OIDN (default: the scene's, else on); "
                             "exact delta-light values are never touched")
    parser.add_argument("--threads", type=int, metavar="T",
                        help="tracing threads (default: all cores); results do not depend on it")
    parser.add_argument("--force", action="store_true",
                        help="let --exr replace a folder that is not an earlier --exr output (files "
                             "jaxlm did not write there are kept)")
    parser.add_argument("--quiet", action="store_true", help="no plan, timings or progress bars")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from jaxlm.baker.bake import bake
    from jaxlm.baker.io import check_bake_outputs, write_baked
    from jaxlm.baker.scene import load_scene
    from jaxlm.cli import echo

    scene = load_scene(args.scene)
    check_bake_outputs(args.output, args.exr, inputs=scene.sources, force=args.force)
    baked = bake(scene, progress=not args.quiet, threads=args.threads, log=None if args.quiet else echo,
                 resolution=args.resolution, texels_per_unit=args.texels_per_unit, samples=args.samples,
                 bounces=args.bounces, seed=args.seed, denoise=args.denoise, noise_target=args.noise_target)
    write_baked(args.output, baked, exr_dir=args.exr, force=args.force)
    if not args.quiet:
        echo(f"wrote {args.output}: {len(baked):,} texels, atlas {baked.atlas_size[0]}x{baked.atlas_size[1]}"
              + (f"; EXR maps in {args.exr}" if args.exr else ""))
    return 0
