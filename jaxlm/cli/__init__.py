"""The `jaxlm` command: a thin layer over the library.

Each subcommand lives in its own module in this package with two functions:
`register(subparsers)` adds its parser and sets `func`, and the func takes the parsed
arguments and returns an exit code. Before any work each command checks its outputs with
the one output policy (jaxlm.contracts.files.check_output). Library errors (JaxlmError)
and failed writes (OSError: disk full, ...) become one line on stderr and exit 2. SIGINT,
SIGTERM and SIGHUP end the run with 128 + the signal (Ctrl-C: 130) and no output: the
handlers are installed before JAX starts, and an interrupt that lands where Python cannot
raise it (a garbage-collection callback, a __del__) is delivered again a moment later.
Outputs are written atomically by the library, so none of this leaves a partial file.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import signal
import sys
import threading

from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import clear_interrupt, request_interrupt

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_received: list[int] = []   # the stop signals received, in order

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


def _cannot_raise_here(frame) -> bool:
    """Whether a signal arrived where a raised exception would be swallowed and printed
    ("Exception ignored"): inside a garbage-collection callback or a __del__."""
    callbacks = {getattr(cb, "__code__", None) for cb in gc.callbacks}
    while frame is not None:
        if frame.f_code.co_name == "__del__" or frame.f_code in callbacks:
            return True
        frame = frame.f_back
    return False


def _on_stop_signal(signum, frame) -> None:
    """Stop the run: no output is committed from now on, and KeyboardInterrupt unwinds it."""
    request_interrupt()
    if signum not in _received:
        _received.append(signum)
    if _cannot_raise_here(frame):
        threading.Timer(0.05, os.kill, (os.getpid(), signum)).start()
        return
    raise KeyboardInterrupt


def _install_stop_handlers() -> None:
    """SIGINT, SIGTERM, SIGHUP -> _on_stop_signal (from the main thread only), with no stop
    pending (main may run several times in one process, as in the tests)."""
    _received.clear()
    clear_interrupt()
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            signal.signal(sig, _on_stop_signal)


def echo(line: str) -> None:
    """print for the commands' progress lines: a closed stdout (`| head -1`) does not stop
    the run, whose output still gets written."""
    try:
        print(line, flush=True)
    except BrokenPipeError:
        _quiet_broken_pipe()


def _quiet_broken_pipe() -> None:
    """`jaxlm bake ... | head -1`: once the reader is gone, further output goes nowhere
    instead of failing the run."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def main(argv: list[str] | None = None) -> int:
    _install_stop_handlers()        # before JAX starts: it must never see a bare Ctrl-C
    _one_jax_device_per_core()
    argv = sys.argv[1:] if argv is None else argv
    # Import only the subcommand that runs: some modules use JAX at import, and
    # `jaxlm merge --coordinator` must start jax.distributed before anything uses JAX.
    try:
        args = build_parser(argv[0] if argv and argv[0] in SUBCOMMANDS else None).parse_args(argv)
        return _run(args)
    except KeyboardInterrupt:
        return _interrupted(argv[0] if argv else "")


def _run(args: argparse.Namespace) -> int:
    """args.func(args) with every failure turned into one line and an exit code."""
    try:
        code = int(args.func(args) or 0)
    except JaxlmError as e:
        print(f"jaxlm {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        _quiet_broken_pipe()
        return 0 if not _received else _interrupted(args.command)
    except OSError as e:
        print(f"jaxlm {args.command}: error: {e.strerror or e}"
              + (f": {e.filename}" if e.filename else ""), file=sys.stderr)
        return 2
    return _interrupted(args.command) if _received else code


def _interrupted(command: str) -> int:
    """The message and exit code of a stopped run: 128 + the first stop signal."""
    print(f"jaxlm {command}: interrupted; no output written", file=sys.stderr)
    return 128 + (_received[0] if _received else signal.SIGINT)


if __name__ == "__main__":
    sys.exit(main())
