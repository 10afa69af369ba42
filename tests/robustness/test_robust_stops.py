"""jaxlm.cli.stops in-process: which stop signals raise KeyboardInterrupt."""

import signal

import pytest

from jaxlm.cli import stops
from jaxlm.contracts.interrupts import STOP_SIGNALS, clear_interrupt, held


@pytest.fixture
def armed():
    handlers = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}
    stops.begin()
    yield
    stops.finish(exiting=False)
    stops.received.clear()
    clear_interrupt()
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


def test_a_stop_raises_keyboard_interrupt(armed):
    with pytest.raises(KeyboardInterrupt):
        stops._on_stop_signal(signal.SIGINT, None)
    assert stops.exit_code() == 130


def test_a_stop_while_the_run_unwinds_is_only_recorded(armed):
    """A second signal (or a redelivered one) inside the cleanup of the first stop must not
    raise again: it would skip the removal of a temporary (seen under load in CI)."""
    cleaned = []
    with pytest.raises(KeyboardInterrupt):
        try:
            stops._on_stop_signal(signal.SIGINT, None)
        finally:
            stops._on_stop_signal(signal.SIGTERM, None)   # returns: the cleanup goes on
            cleaned.append(True)
    assert cleaned and stops.received == [signal.SIGINT, signal.SIGTERM] and stops.exit_code() == 130


def test_a_stop_whose_handler_runs_inside_a_held_step_waits_for_its_end(armed):
    """Python runs a handler late: a signal that came just before held() blocked it can be
    handled inside the step, between a rename into place and its record (seen in CI: the
    output replaced, the run reporting 'no output written')."""
    steps = []
    with pytest.raises(KeyboardInterrupt):
        with held():
            stops._on_stop_signal(signal.SIGTERM, None)   # as if it had come before the block
            steps.append("renamed and recorded")
    assert steps == ["renamed and recorded"] and stops.exit_code() == 128 + signal.SIGTERM


def test_the_run_makes_tqdms_lock_first_with_the_signals_held(monkeypatch):
    """tqdm makes its write lock on first use; a Ctrl-C inside that left tqdm without one, and
    the 'interrupted' message then failed with a traceback (CI, `jaxlm bake` stopped at 0.1 s)."""
    import argparse

    from tqdm import std

    from jaxlm import cli

    masks = []
    make = std.TqdmDefaultWriteLock.__init__

    def recording(self):
        masks.append(signal.pthread_sigmask(signal.SIG_BLOCK, []))
        make(self)

    monkeypatch.delattr(std.tqdm, "_lock", raising=False)
    monkeypatch.setattr(std.TqdmDefaultWriteLock, "__init__", recording)
    seen = []
    args = argparse.Namespace(command="probe", func=lambda a: seen.append(hasattr(std.tqdm, "_lock")))
    assert cli._run(args) == 0
    assert seen == [True] and len(masks) == 1 and set(STOP_SIGNALS) <= masks[0]


def test_verify_keeps_its_verdict_when_stdout_closes(monkeypatch, tmp_path):
    """`jaxlm verify ... | head -c 1`: the reader left after the first byte; the verdict is the
    exit code, not a 'pipe closed' error (CI: unbuffered print wrote the newline after head left)."""
    import argparse
    import sys

    from jaxlm import cli
    from jaxlm.cli import verify

    class ClosedPipe:
        def __init__(self):
            self.file = open(tmp_path / "stdout", "w")

        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            pass

        def fileno(self):
            return self.file.fileno()

    monkeypatch.setattr(verify, "verify", lambda baked, out: [])
    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    args = argparse.Namespace(command="verify", func=verify.run, baked="baked.npz", out="out")
    assert cli._run(args) == 0


def test_a_stop_inside_a_callback_from_c_is_delivered_again_not_printed(monkeypatch, armed):
    """A Ctrl-C whose handler ran inside numba's LLVM ctypes callback was printed as
    'Exception ignored ... Traceback' and dropped (CI, `jaxlm bake` stopped at 1 s)."""
    import ctypes
    import time

    reported = []
    monkeypatch.setattr(stops, "_other_unraisablehook", reported.append)
    stops.install()

    compare_type = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))

    def compare(a, b):
        stops._on_stop_signal(signal.SIGINT, None)   # as if the signal came inside the callback
        return a[0] - b[0]

    values = (ctypes.c_int * 2)(2, 1)
    with pytest.raises(KeyboardInterrupt):
        ctypes.CDLL(None).qsort(values, 2, ctypes.sizeof(ctypes.c_int), compare_type(compare))
        time.sleep(10 * stops.REDELIVER_S)   # the signal comes again, outside the callback
        pytest.fail("the stop was not delivered again")
    assert reported == [] and stops.exit_code() == 130


def test_a_finalizer_failing_after_a_stop_is_not_reported(monkeypatch, armed):
    """A stop inside llvmlite's constructor of a compiler object left it half-built; its
    __del__ then failed at exit, 'Exception ignored in ... Traceback' after the run's
    'interrupted' line (seen under load, `jaxlm optimize` stopped while numba set up)."""
    import gc

    reported = []
    monkeypatch.setattr(stops, "_other_unraisablehook", reported.append)
    stops.install()

    class HalfBuilt:
        def __del__(self):
            raise AttributeError("no attribute '_as_parameter_'")

    HalfBuilt()
    gc.collect()
    assert len(reported) == 1                          # no stop yet: reported as ever
    with pytest.raises(KeyboardInterrupt):
        stops._on_stop_signal(signal.SIGINT, None)
    HalfBuilt()
    gc.collect()
    assert len(reported) == 1 and stops.exit_code() == 130
