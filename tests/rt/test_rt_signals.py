"""stop_on_signals: SIGTERM/SIGINT set the stop Event inside the block; the old handlers return."""

import os
import signal

from brahma.rt.signals import stop_on_signals


def test_a_signal_sets_the_event_and_the_handlers_come_back():
    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        assert not stop.is_set()
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(5)
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before
