"""The `jaxlm` command: a thin layer over the library.

Each subcommand lives in its own module in this package with two functions:
`register(subparsers)` adds its parser and sets `func`, and the func takes the parsed
arguments and returns an exit code. Before any work each command checks its outputs with
the one output policy (jaxlm.contracts.files.check_output). Library errors (JaxlmError)
and failed writes (OSError: disk full, ...) become one line on stderr and exit 2. SIGINT,
SIGTERM and SIGHUP end the run with 128 + the signal and no output (jaxlm.cli.stops).
Outputs are written atomically by the library, so none of this leaves a partial file.
"""

from __future__ import annotations

from jaxlm.cli import stops

stops.install()     # first: before numpy and JAX load, Ctrl-C must already end the run cleanly

import argparse  # noqa: E402
import importlib  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402

from jaxlm.contracts.errors import JaxlmError  # noqa: E402
from jaxlm.contracts.interrupts import committed, held  # noqa: E402

# The pipeline order: scene -> bake -> merge -> optimize -> verify -> render -> report.
SUBCOMMANDS = ("bake", "merge", "optimize", "verify", "render", "export", "view", "report", "encode")


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's one-line errors (argparse prints the usage block too)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or of `only` (importing only its module)."""
    parser = _Parser(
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


def echo(line: str) -> None:
    """print for the commands' progress lines (clear of tqdm's bars): a closed stdout
    (`| head -1`) does not stop the run, whose output still gets written."""
    from tqdm.auto import tqdm

    if sys.stdout is None:          # started with stdout closed
        return
    try:
        tqdm.write(line)
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_broken_pipe()
    except OSError:                 # stdout on a full device: the progress lines are lost, not the run
        pass


def _quiet_broken_pipe() -> None:
    """`jaxlm bake ... | head -1`: once the reader is gone, further output goes nowhere
    instead of failing the run."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def main(argv: list[str] | None = None) -> int:
    """The `jaxlm` command; argv None: this process is the command (it exits after main)."""
    exiting = argv is None
    argv = sys.argv[1:] if argv is None else argv
    command = argv[0] if argv else ""
    try:
        if stops.begin():          # a stop came while jaxlm loaded
            code = _interrupted(command)
        else:
            _one_jax_device_per_core()
            # Import only the subcommand that runs: some modules use JAX at import, and
            # `jaxlm merge --coordinator` must start jax.distributed before anything uses JAX.
            args = build_parser(command if command in SUBCOMMANDS else None).parse_args(argv)
            code = _run(args)
    except KeyboardInterrupt:
        code = _interrupted(command)
    finally:
        stops.finish(exiting)
    if exiting and stops.received:
        # An interrupted run has cleaned up; leave now. Python's own shutdown would run with
        # JAX/XLA and numba threads cut off mid-work (seen: exit -11 after the message).
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except OSError:
                pass
        os._exit(code)
    return code


def _make_tqdm_lock() -> None:
    """tqdm makes its write lock on first use (a bar or a progress line). A stop signal inside
    that leaves tqdm with none, and every later write, the stop message's included, fails
    (AttributeError: '_lock'): make it now, with the signals held back. Subclasses (tqdm.auto's)
    inherit it."""
    from tqdm import tqdm

    with held():
        tqdm.get_lock()


def _run(args: argparse.Namespace) -> int:
    """args.func(args) with every failure turned into one line and an exit code."""
    try:
        _make_tqdm_lock()
        code = int(args.func(args) or 0)
    except JaxlmError as e:
        print(f"jaxlm {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:   # a print that did not go through echo: the run did not finish
        _quiet_broken_pipe()
        if stops.received:
            return _interrupted(args.command)
        print(f"jaxlm {args.command}: error: the output pipe closed; the run stopped, no output written",
              file=sys.stderr)
        return 2
    except OSError as e:
        print(f"jaxlm {args.command}: error: {e.strerror or e}"
              + (f": {e.filename}" if e.filename else ""), file=sys.stderr)
        return 2
    return _interrupted(args.command) if stops.received else code


def _interrupted(command: str) -> int:
    """The message and exit code of a stopped run: 128 + the first stop signal."""
    written = committed()
    print(f"jaxlm {command}: interrupted; "
          + (f"after writing {', '.join(written)}" if written else "no output written"), file=sys.stderr)
    return stops.exit_code()


if __name__ == "__main__":
    sys.exit(main())
