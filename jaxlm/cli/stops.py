"""SIGINT, SIGTERM and SIGHUP end a `jaxlm` run with 128 + the signal and no output.

`install()` runs as the CLI is imported, before numpy or JAX load, so no moment of a run
sees Python's default Ctrl-C (a traceback) or JAX's. A signal that lands where a
KeyboardInterrupt would do harm (a garbage-collection callback or a __del__, which would
swallow it; an import, which it would leave half-initialised) is delivered again 50 ms later,
as is one that raised inside a callback from C (a ctypes callback of numba's LLVM, which
Python can only report as "Exception ignored" with a traceback, and drop);
and the stop request it records keeps any output from being committed in the meantime. A
signal that lands while the run already unwinds from a stop (a redelivery, a second Ctrl-C,
inside the removal of a temporary or the message) is only recorded; one whose handler runs
inside a step that holds the signals back (jaxlm.contracts.interrupts.held) waits for its end.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import threading

from jaxlm.contracts.interrupts import STOP_SIGNALS, clear_interrupt, forget_commits, request_interrupt

received: list[int] = []   # the stop signals of this run, in order
REDELIVER_S = 0.05
_armed = False             # False while jaxlm loads: a signal is recorded, main ends the run


def _cannot_raise_here(frame) -> bool:
    """Whether a signal arrived where a KeyboardInterrupt would do harm: inside a garbage-
    collection callback or a __del__ (it would be swallowed, "Exception ignored"), or inside
    an import (a C extension cut off mid-initialisation breaks every later import of it)."""
    callbacks = {getattr(cb, "__code__", None) for cb in gc.callbacks}
    while frame is not None:
        code = frame.f_code
        if code.co_name == "__del__" or code in callbacks or code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _on_stop_signal(signum, frame) -> None:
    """Stop the run: no output is committed from now on, and KeyboardInterrupt unwinds it."""
    request_interrupt()
    if signum not in received:
        received.append(signum)
    if not _armed:
        return
    if isinstance(sys.exc_info()[1], KeyboardInterrupt):
        return   # the run already unwinds from a stop: raising again would cut its cleanup short
    if signum in signal.pthread_sigmask(signal.SIG_BLOCK, []):
        # inside a held() step (a rename into place and its record): the signal came just
        # before the block, and Python runs its handler late. Pending again on this (the main)
        # thread, it is delivered when the step ends; sent to the process instead, another
        # thread (JAX's, numba's) could take it at any later moment.
        signal.pthread_kill(threading.get_ident(), signum)
        return
    if _cannot_raise_here(frame):
        _deliver_again(signum)
        return
    raise KeyboardInterrupt


def _deliver_again(signum: int) -> None:
    threading.Timer(REDELIVER_S, os.kill, (os.getpid(), signum)).start()


def _on_unraisable(unraisable) -> None:
    """sys.unraisablehook: a stop raised where Python cannot pass the exception on (a callback
    from C; frames cannot tell one apart) is delivered again instead of printed and lost. After
    a stop, what Python can only report is dropped: the finalizer of an object the stop cut
    short in its constructor fails (llvmlite's, numba's compiler: "Exception ignored in
    ObjectRef.__del__ ... AttributeError"), and the run has already said it was interrupted."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt) and _armed:
        _deliver_again(received[0] if received else signal.SIGINT)
        return
    if received:
        return
    _other_unraisablehook(unraisable)


_other_unraisablehook = sys.unraisablehook


def install() -> None:
    """Handle the stop signals (from the main thread only); until `begin`, a signal is only
    recorded, so one that comes while the CLI's modules load raises nowhere."""
    global _other_unraisablehook
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            signal.signal(sig, _on_stop_signal)
    if sys.unraisablehook is not _on_unraisable:
        _other_unraisablehook, sys.unraisablehook = sys.unraisablehook, _on_unraisable


def begin() -> bool:
    """Arm the handlers for a run of main; True when a stop signal came while jaxlm loaded
    (the run must end at once). A later run in the same process starts with none pending."""
    global _armed
    if _armed:
        received.clear()
        clear_interrupt()
    forget_commits()
    _armed = True
    install()
    return bool(received)


def finish(exiting: bool) -> None:
    """The run is over: a signal still on its way (a redelivery, a second Ctrl-C) is only
    recorded; and when the process is about to exit, ignored, since Python's shutdown puts
    the default handlers back (a late Ctrl-C would then kill it with a traceback-free -2)."""
    global _armed
    _armed = False
    if exiting and threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def exit_code() -> int:
    """128 + the first stop signal of the run (Ctrl-C: 130)."""
    return 128 + (received[0] if received else signal.SIGINT)
