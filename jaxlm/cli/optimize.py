"""`jaxlm optimize baked.npz -o OUT`: merge, assign blocks, BC-encode, write OUT/ (jaxlm.pipeline)."""

from __future__ import annotations

from jaxlm.cli.merge import METHOD_HELP, add_rule_options
from jaxlm.merging import METHODS
from jaxlm.pipeline import AUTO, DEFAULT_RESIDENT, LAYOUTS, RESIDENT, balance_summary, bytes_summary, optimize_file


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "optimize", help="merge texels, pack them into BC blocks and write DDS textures",
        description="Merge similar texels (jaxlm merge's rule), assign the merged texels to 4x4 "
                    "blocks minimizing the BC error, encode the ten textures and write "
                    "OUT/{hq,lq}_{dir,dom,b0,b1,b2}.dds, OUT/indirection.dds (the runtime's "
                    "lookup, R16G16_UINT; per 4x4 block for --layout blocks, none for --layout "
                    "identity), OUT/optimized.npz and OUT/report.json (all or nothing). By default "
                    "(--layout auto) it chooses the layout and eps itself: the least shaded error x bytes "
                    "(with --resident configs resident) within identity's bytes, or what --budget and "
                    "--max-error ask for, printing one line per candidate. An explicit --layout that loses to identity on both bytes (one config "
                    "resident) and error is replaced by the blocks layout if that does not lose, "
                    "else by identity.")
    p.add_argument("baked", help="baked.npz from `jaxlm bake`")
    p.add_argument("-o", "--out", required=True,
                   help="output folder, replaced atomically; it may be new, empty or an earlier "
                        "optimize output (files jaxlm did not write there are kept)")
    p.add_argument("--force", action="store_true",
                   help="write OUT into a folder that is not an earlier optimize output (its other "
                        "files are kept)")
    add_rule_options(p)
    p.set_defaults(eps=None)   # auto tries every eps of CHOICE_EPS unless --eps is given
    p.add_argument("--method", choices=METHODS, default="fast", help=f"merge method: {METHOD_HELP}")
    p.add_argument("--layout", choices=LAYOUTS, default=AUTO,
                   help="auto (default): choose among identity, blocks and optimized at eps 0.5-4%% "
                        "(only --eps where given; other layouts default to 0.01) by --budget, --max-error and --resident; optimized: blocks "
                        "chosen to minimize BC error; sorted: merged texels in "
                        "group order; identity: no merge, texels at their baked pixels (baseline); "
                        "blocks: whole 4x4 blocks of the baked atlas shared when every texel pair "
                        "meets the rule (merged with the exact method whatever --method says), "
                        "an indirection entry per block")
    p.add_argument("--budget", type=int, metavar="BYTES",
                   help="auto: at most this many resident bytes (BC payload plus indirection, with "
                        "--resident configs resident); the least error that fits")
    p.add_argument("--max-error", type=float, metavar="E",
                   help="auto: at most this shaded error (mean |delta log2 luminance| of the RNM "
                        "lighting at every texel against the bake, the worse config: the texel-space "
                        "proxy of benchmarks/rate_distortion.py's render error); the fewest bytes "
                        "that reach it (within --budget if given)")
    p.add_argument("--resident", choices=RESIDENT, default=DEFAULT_RESIDENT,
                   help="auto: the bytes that count: one config (hq or lq, what a player runs; "
                        "default) or both")
    p.add_argument("--no-fallback", dest="fallback", action="store_false",
                   help="write the --layout asked for even where it loses to identity on both bytes "
                        "(one config resident) and error")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or stage lines")
    p.set_defaults(func=run)


def run(args) -> int:
    from jaxlm.cli import echo

    optimized = optimize_file(args.baked, args.out, eps=args.eps, abs_tol=args.abs_tol, method=args.method,
                              layout=args.layout, seed=args.seed, progress=not args.quiet, force=args.force,
                              fallback=args.fallback, budget=args.budget, max_error=args.max_error,
                              resident=args.resident,
                              log=None if args.quiet else echo)
    if not args.quiet:
        report = optimized.report
        echo(f"jaxlm optimize: wrote {args.out}: layout {report['layout']} eps {100 * report['eps']:g}%: "
             f"{bytes_summary(report['bytes'])}; {balance_summary(report)}")
    return 0
