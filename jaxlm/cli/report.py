"""`jaxlm report`: one self-contained HTML page about a `jaxlm optimize` output."""

from __future__ import annotations

import argparse

from jaxlm.contracts.channels import CONFIGS


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report", help="write a self-contained HTML report of a `jaxlm optimize` output",
        description="Numbers from OUT/report.json, histograms of the merge groups and of the "
                    "decoded per-texel error, and before/after/diff only-lighting renders, "
                    "in one HTML file with every image embedded.")
    parser.add_argument("out", metavar="OUT", help="output folder of `jaxlm optimize`")
    parser.add_argument("-o", "--output", required=True, help="HTML file to write (atomically)")
    parser.add_argument("--baked", help="the baked.npz that OUT was made from (default: the path "
                                        "report.json records; without one the page has no "
                                        "renders and no error histogram)")
    parser.add_argument("--camera", metavar="EX,EY,EZ,TX,TY,TZ[,FOV]",
                        help="camera of the renders, as in `jaxlm render` (default: the scene's)")
    parser.add_argument("--config", choices=CONFIGS, default="hq",
                        help="light configuration of the renders (default: hq)")
    parser.add_argument("--size", default="384x384", help="render size WxH (default: 384x384)")
    parser.add_argument("--diff-tol", type=float, default=0.02,
                        help="the second diff image marks texels whose decoded lighting moved by "
                             "more than this, relative (default: 0.02)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from jaxlm.cli import echo
    from jaxlm.cli.render import parse_size
    from jaxlm.contracts.files import check_output
    from jaxlm.rendering import parse_camera
    from jaxlm.report import write_report

    check_output(args.output, inputs=[args.out] + ([args.baked] if args.baked else []), what="-o")
    camera = parse_camera(args.camera) if args.camera else None
    baked = write_report(args.out, args.output, args.baked, camera=camera, size=parse_size(args.size),
                         config=args.config, diff_tol=args.diff_tol)
    echo(f"wrote {args.output}" + ("" if baked else " (no baked.npz: numbers and groups only)"))
    return 0
