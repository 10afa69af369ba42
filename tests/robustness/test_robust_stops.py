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
