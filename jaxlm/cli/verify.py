"""`jaxlm verify baked.npz OUT`: re-check an optimize output (jaxlm.verification); exit 1 on any problem."""

from __future__ import annotations

import sys

from jaxlm.verification import verify


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "verify", help="re-check an OUT folder of `jaxlm optimize` against its baked.npz",
        description="Independently of the writer, check the merge rule, the remap, that every DDS "
                    "decodes with imagecodecs, and that the decoded errors match report.json. "
                    "Prints each problem; exits 1 if there is any.")
    p.add_argument("baked", help="the baked.npz that OUT was made from")
    p.add_argument("out", help="the OUT folder written by `jaxlm optimize`")
    p.set_defaults(func=run)


def run(args) -> int:
    problems = verify(args.baked, args.out)
    for problem in problems:
        print(f"jaxlm verify: {problem}", file=sys.stderr)
    if problems:
        print(f"jaxlm verify: {len(problems)} problem(s) in {args.out}", file=sys.stderr)
        return 1
    from jaxlm.cli import echo

    echo(f"jaxlm verify: {args.out} is valid")   # a closed stdout (`| head -c 1`) keeps the verdict
    return 0
