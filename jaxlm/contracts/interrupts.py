"""The stop request: set by the CLI's signal handlers, read before any output is committed.

Kept apart from everything heavy (no numpy), so the handlers can be installed and can set it
in the first moments of a run, before the scientific stack has loaded.
"""

from __future__ import annotations

import threading

_requested = threading.Event()


def request_interrupt() -> None:
    """Note that the user asked to stop: no output is committed after it, even where the
    KeyboardInterrupt that came with it was swallowed (a garbage-collection callback, say)."""
    _requested.set()


def clear_interrupt() -> None:
    """Forget an earlier stop request (a new run starts)."""
    _requested.clear()


def check_not_interrupted() -> None:
    """Raise KeyboardInterrupt if a stop was requested."""
    if _requested.is_set():
        raise KeyboardInterrupt
