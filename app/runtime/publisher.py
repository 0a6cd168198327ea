"""The app's publisher: a 60 Hz thread that drains the controller's new samples and feeds the views.

Never in the tick: the controller runs in its own process and hands samples over through its
ring (``drain``); this thread takes them, keeps a short trail and the newest sample, and calls
the display (every round); a second thread refreshes the console a few times a second from the
newest frame (the console reads the store, which must never hold up the display). It also keeps
the numbers the
display benchmark reports: publish rate and the age of the newest sample when it was published.
"""

from __future__ import annotations

import collections
import threading
import time
import traceback
from collections.abc import Callable

import numpy as np

from app.participant.display import Frame
from hardware.control.samples import INTERACTING, LATE
from hardware.realtime.status import ControllerStatus, State


class Publisher:
    """Calls ``pump()`` (new samples, possibly empty) at ``rate_hz``; fans frames out to sinks.

    ``status()`` is the controller's status (``ControllerStatus``). ``display(frame)`` runs every
    round that has a sample (and should hand its messages to the network before it returns);
    ``console(frame, status, stats)`` about ``console_hz`` times a second, in its own thread
    (frame may be None; stats: ``stats()``, the display's rate and delays).

    The delay of a round is the newest sample's age when the display update has left: the
    controller's clock at the pull (status ``t``, its latest tick) minus the sample's time, plus
    the time from the pull to the end of ``display``.
    """

    def __init__(self, pump: Callable[[], np.ndarray], status: Callable[[], ControllerStatus],
                 *, display: Callable[[Frame], None] | None = None,
                 console: Callable[[Frame | None, ControllerStatus, dict], None] | None = None,
                 rate_hz: float = 60.0, console_hz: float = 8.0, trail_points: int = 120):
        self.pump, self.status = pump, status
        self.display, self.console = display, console
        self.period = 1.0 / rate_hz
        self.console_period = 1.0 / console_hz
        self.status_now: ControllerStatus | None = None
        self.trail: collections.deque = collections.deque(maxlen=trail_points)
        self.last: np.void | None = None
        self.frame: Frame | None = None
        self.publish_times: collections.deque = collections.deque(maxlen=600)
        self.delays: collections.deque = collections.deque(maxlen=3000)
        self.waits: collections.deque = collections.deque(maxlen=3000)  # tick → pull share
        self.errors = 0
        self.trial_missed: int | None = None  # LATE ticks of the running (or last) trial
        self._idle_q = None
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._run, name="publisher", daemon=True)]
        if console is not None:
            self._threads.append(threading.Thread(target=self._run_console, name="console-feed",
                                                  daemon=True))

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            if thread.is_alive() and threading.current_thread() is not thread:
                thread.join(timeout=2.0)

    def _run_console(self) -> None:
        while not self._stop.wait(self.console_period):
            try:
                status = self.status_now if self.status_now is not None else self.status()
                self.console(self.frame, status, self.stats())
            except Exception:
                self.errors += 1
                if self.errors <= 3:
                    traceback.print_exc()

    def rate(self) -> float:
        """Display updates per second while samples flow (pauses between trials left out)."""
        gaps = np.diff(np.array(self.publish_times))
        gaps = gaps[gaps < 0.5]
        return float(len(gaps) / gaps.sum()) if len(gaps) and gaps.sum() > 0 else 0.0

    def stats(self) -> dict:
        """Display rate (Hz) and tick-to-send delay percentiles (ms) over the recent rounds;
        ``trial_missed``: the running (or last) trial's missed ticks (None before the first)."""
        d = np.array(self.delays) * 1e3
        out = {"rate_hz": self.rate(), "updates": len(d), "trial_missed": self.trial_missed}
        if len(d):
            w = np.array(self.waits) * 1e3
            out |= {"delay_p50_ms": float(np.percentile(d, 50)),
                    "delay_p99_ms": float(np.percentile(d, 99)), "delay_max_ms": float(d.max()),
                    "in_ring_p99_ms": float(np.percentile(w, 99))}
        return out

    def _frame(self, samples: np.ndarray, state: State) -> Frame | None:
        if len(samples):
            newest = samples[-1]
            if self.last is None or newest["t"] < self.last["t"]:
                self.trail.clear()  # a new trial: its clock starts again
                self.trial_missed = 0
            self.trial_missed += int(np.count_nonzero(samples["flags"].astype(int) & LATE))
            self.last = newest
            self.trail.append(np.array(newest["q"], dtype=float))
        if self.last is None:
            return None
        s = self.last
        return Frame(t=float(s["t"]), q=np.array(s["q"], float), xi_star=np.array(s["xi_star"]),
                     theta=np.array(s["theta"]), trail=np.array(self.trail), state=state,
                     interacting=bool(int(s["flags"]) & INTERACTING))

    def _idle_frame(self, status: ControllerStatus) -> Frame | None:
        if status.trial_running:
            return None  # a trial's samples are on their way
        q = np.asarray(status.q, dtype=float)
        if self._idle_q is not None and np.allclose(q, self._idle_q, atol=1e-5):
            return None  # nothing moved: nothing to send
        self._idle_q = q
        theta = np.array(self.last["theta"]) if self.last is not None else np.zeros(0)
        return Frame(t=status.t, q=q, xi_star=np.zeros(2 * len(q)), theta=theta,
                     trail=np.zeros((0, len(q))), state=status.state, interacting=False)

    def round(self, k: int = 0) -> None:
        """One publishing round (public for tests)."""
        samples = self.pump()
        if samples is None:
            samples = ()
        status = self.status()
        pulled = time.monotonic()
        frame = self._frame(samples, status.state)
        self.frame = frame
        if frame is not None and len(samples) and self.display is not None:
            self.display(frame)
            now = time.monotonic()
            self.publish_times.append(now)
            behind = max(0.0, status.t - frame.t)
            if behind > 1.0:  # the status clock is another trial's: not a delay
                behind = 0.0
            self.delays.append(behind + (now - pulled))
            self.waits.append(behind)
        elif not len(samples) and status.q is not None and self.display is not None:
            idle = self._idle_frame(status)  # between trials: the live pose from the status
            if idle is not None:
                frame = self.frame = idle
                self.display(idle)
        self.status_now = status

    def _run(self) -> None:
        k = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self.round(k)
            except Exception:  # a view error must not stop the feed (the robot keeps going)
                self.errors += 1
                if self.errors <= 3:
                    traceback.print_exc()
            k += 1
            next_t += self.period
            delay = next_t - time.monotonic()
            if delay < -self.period:  # fell behind: do not try to catch up in a burst
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(max(0.0, delay))
