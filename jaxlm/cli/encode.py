"""`jaxlm encode IMAGE -o OUT.dds`: an HDR image as BC6H with its mip chain (jaxlm.bc.encoding)."""

from __future__ import annotations

import argparse

from jaxlm.bc.encoding import FORMATS, PRESETS
from jaxlm.bc.images import SUFFIXES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "encode", help="BC6H-encode an HDR image (EXR, .hdr, PFM, .npy) into a DDS file",
        description="Encode an HDR image as BC6H (DX10 DDS) with its full mip chain (box filter in "
                    "linear light). Any size: the last blocks are padded by edge replication and the "
                    "header holds the true size. NaN/Inf, values over 65504 and (for uf16) negatives "
                    "are counted, warned about and replaced. Prints the RMSLE (log2(1+x)) of level 0.")
    p.add_argument("image", help=f"input image ({', '.join(SUFFIXES)})")
    p.add_argument("-o", "--output", required=True, help="output .dds (written atomically)")
    p.add_argument("--quality", choices=tuple(PRESETS), default="default",
                   help="fast: a preview, faster than ISPC's basic profile; default: lower error; "
                        "both run the compiled encoder (its first run compiles it, about a minute, "
                        "then it is cached); best: the JAX search, slowest, lowest error "
                        "(default: default)")
    p.add_argument("--format", choices=tuple(FORMATS), default="uf16",
                   help="uf16 (unsigned; negatives become 0) or sf16 for signed data (default: uf16)")
    p.add_argument("--no-mips", dest="mips", action="store_false", help="write level 0 only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    from jaxlm.bc.encoding import encode
    from jaxlm.cli import echo

    start = time.perf_counter()
    result = encode(args.image, args.output, quality=args.quality, mips=args.mips,
                    format=args.format, progress=True)
    seconds = time.perf_counter() - start
    echo(f"{result.width}x{result.height}, {len(result.levels)} level(s), BC6H {args.format} "
         f"({args.quality}): RMSLE {result.rmsle:.5f} (level 0), {seconds:.1f} s")
    echo(f"wrote {args.output}")
    return 0
