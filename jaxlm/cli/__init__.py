"""The `jaxlm` command: a thin layer over the library.

Each subcommand lives in its own module in this package with two functions:
`register(subparsers)` adds its parser and sets `func`, and the func takes the parsed
arguments and returns an exit code. Library errors (JaxlmError) become one line on stderr
and exit 2; Ctrl-C exits 130. Outputs are written atomically by the library, so neither
leaves a partial file.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from jaxlm.contracts.errors import JaxlmError

# The pipeline order: scene -> bake -> merge -> optimize -> verify -> render -> report.
SUBCOMMANDS = ("bake", "merge", "optimize", "verify", "render", "report")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or of `only` (importing only its module)."""
    parser = argparse.ArgumentParser(
        prog="jaxlm",
        description="Bake lightmaps, merge similar texels and pack them into BC6H/BC7 textures.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS if only is None else (only,):
        importlib.import_module(f"jaxlm.cli.{name}").register(sub)
    return parser


def _one_jax_device_per_core() -> None:
    """The merge spreads clusters over JAX devices; on the CPU that means one per core.

    Must run before jax is imported; an explicit device count in XLA_FLAGS wins.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "jax" not in sys.modules and "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={os.cpu_count()}".strip()


def main(argv: list[str] | None = None) -> int:
    _one_jax_device_per_core()
    argv = sys.argv[1:] if argv is None else argv
    # Import only the subcommand that runs: some modules use JAX at import, and
    # `jaxlm merge --coordinator` must start jax.distributed before anything uses JAX.
    args = build_parser(argv[0] if argv and argv[0] in SUBCOMMANDS else None).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except JaxlmError as e:
        print(f"jaxlm {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxlm {args.command}: interrupted; no output written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
