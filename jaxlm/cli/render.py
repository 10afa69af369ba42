"""`jaxlm render`: an "only lighting" PNG of a baked scene, before or after optimization."""

from __future__ import annotations

import argparse

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import Optimized


def parse_size(text: str) -> tuple[int, int]:
    """"WxH" → (W, H), both in 1..8192."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise JaxlmError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 512x512") from None
    if not (1 <= width <= 8192 and 1 <= height <= 8192):
        raise JaxlmError(f"--size {text!r}: each side must lie in 1..8192")
    return width, height


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "render", help="render an 'only lighting' view of a baked scene to PNG",
        description="Trace primary rays (Embree) against the baked mesh, filter the lightmap at "
                    "each hit's lightmap UV as the runtime shader does (jaxlm/runtime/"
                    "lightmap.glsl: through OUT/indirection.dds for a packed layout) and combine "
                    "the RNM basis irradiances as Half-Life 2's shader does; tone-map to an "
                    "8-bit PNG.")
    parser.add_argument("baked", help="baked.npz from `jaxlm bake` (with its mesh)")
    parser.add_argument("-o", "--output", required=True, help="PNG file to write (atomically)")
    parser.add_argument("--optimized", metavar="OUT",
                        help="render the decoded textures of this `jaxlm optimize` output folder "
                             "(OUT/*.dds through OUT/optimized.npz remap_xy) instead of the "
                             "original texels")
    parser.add_argument("--diff", action="store_true",
                        help="with --optimized: the original view with changed texels in red")
    parser.add_argument("--diff-mode", choices=("merged", "error"), default="merged",
                        help="what --diff marks: 'merged' = texels whose merge group has more "
                             "than one member (the study's Fig. 9), 'error' = texels whose "
                             "decoded shaded lighting moved by more than --diff-tol times its "
                             "brightest channel (merge and BC6H together) (default: merged)")
    parser.add_argument("--diff-tol", type=float, default=0.01,
                        help="relative tolerance of --diff-mode error (default: 0.01)")
    parser.add_argument("--camera", metavar="EX,EY,EZ,TX,TY,TZ[,FOV]",
                        help="eye and target in world units, optional vertical/smaller-axis fov "
                             "in degrees (default: the built-in scene's camera, e.g. Mitsuba's "
                             "for cornell, else an automatic 3/4 view from above)")
    parser.add_argument("--config", choices=CONFIGS, default="hq",
                        help="light configuration to show (default: hq)")
    parser.add_argument("--filter", choices=("bilinear", "nearest"), default="bilinear",
                        help="lightmap filtering: bilinear (four taps, as a GPU samples) or the "
                             "nearest texel (default: bilinear)")
    parser.add_argument("--size", default="512x512", help="image size WxH (default: 512x512)")
    parser.add_argument("--threads", type=int, default=None,
                        help="ray-tracing threads (default: all cores)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from jaxlm.cli import echo
    from jaxlm.contracts.files import check_output
    from jaxlm.rendering import parse_camera, render, write_png

    check_output(args.output, inputs=[args.baked] + ([args.optimized] if args.optimized else []), what="-o")
    camera = parse_camera(args.camera) if args.camera else None
    size = parse_size(args.size)
    if args.diff and not args.optimized:
        raise JaxlmError("--diff needs --optimized OUT to compare against")
    baked = Baked.load(args.baked)
    optimized = Optimized.load(args.optimized) if args.optimized else None
    image = render(baked, optimized=optimized, camera=camera, diff=args.diff, size=size,
                   config=args.config, diff_mode=args.diff_mode, diff_tol=args.diff_tol,
                   threads=args.threads, filter=args.filter)
    write_png(args.output, image)
    echo(f"wrote {args.output} ({size[0]}x{size[1]})")
    return 0
