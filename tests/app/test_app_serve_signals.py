"""serve's Ctrl-C/SIGTERM handler never deadlocks: a signal that lands while the main thread
holds the stop event's lock (it waits in ``stop.wait``) still stops serve (seen once in a
whole-suite run: serve deaf to Ctrl-C for good)."""

import signal
import threading

from app.cli.serve import _on_signals


def test_a_signal_landing_while_the_stop_events_lock_is_held_still_sets_it():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    stop = threading.Event()
    try:
        got = _on_signals(stop)
        handler = signal.getsignal(signal.SIGINT)
        returned = threading.Event()

        def main_thread_in_stop_wait():
            with stop._cond:  # what stop.wait() holds for a moment on every call
                handler(signal.SIGINT, None)  # the handler runs right there
            returned.set()

        threading.Thread(target=main_thread_in_stop_wait, daemon=True).start()
        assert returned.wait(10), "the signal handler deadlocked on the stop event's lock"
        assert stop.wait(10) and got == {"signal": signal.SIGINT}
    finally:
        for s, h in before.items():
            signal.signal(s, h)
