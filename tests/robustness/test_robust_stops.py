"""jaxlm.cli.stops in-process: which stop signals raise KeyboardInterrupt."""

import signal

import pytest

from jaxlm.cli import stops
from jaxlm.contracts.interrupts import clear_interrupt


@pytest.fixture
def armed():
    stops.begin()
    yield
    stops.finish(exiting=False)
    stops.received.clear()
    clear_interrupt()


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
