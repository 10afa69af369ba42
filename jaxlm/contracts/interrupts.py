"""The stop request: set by the CLI's signal handlers, read before any output is committed.

Kept apart from everything heavy (no numpy), so the handlers can be installed and can set it
in the first moments of a run, before the scientific stack has loaded.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

_requested = threading.Event()
_committed: list[str] = []      # outputs renamed into place during this run
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def request_interrupt() -> None:
    """Note that the user asked to stop: no output is committed after it, even where the
    KeyboardInterrupt that came with it was swallowed (a garbage-collection callback, say)."""
    _requested.set()


def clear_interrupt() -> None:
    """Forget an earlier stop request (a new run starts)."""
    _requested.clear()


def forget_commits() -> None:
    """Forget the outputs committed so far (a new run starts)."""
    _committed.clear()


def committed() -> list[str]:
    """The outputs committed so far in this run (what an interrupt did not prevent)."""
    return list(_committed)


@contextlib.contextmanager
def held() -> Iterator[None]:
    """Hold the stop signals back during the body (delivered right after it): for steps that
    must not be cut in two, as a rename into place or the removal of a temporary."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def commit(path, record: bool = True) -> Iterator[None]:
    """The body renames `path` into place: unless a stop was requested, run it with the stop
    signals held back and (with `record`) note `path` as committed, so an interrupt is either
    before the output exists or reported as after it."""
    check_not_interrupted()
    with held():
        yield
        if record:
            _committed.append(str(path))


def check_not_interrupted() -> None:
    """Raise KeyboardInterrupt if a stop was requested."""
    if _requested.is_set():
        raise KeyboardInterrupt
