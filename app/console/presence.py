"""Who has the experimenter console, and the controller's heartbeat that follows from it.

Only one console at a time: the first tab has the controls, later ones wait (one takes over when
it closes). While a console is open the heartbeat goes to the controller; when the last console
tab closes (and none comes back within ``GRACE_S``, e.g. a reload) it stops and ``lost()`` runs
(the desk aborts any trial and puts the robot in its safe state).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

HEARTBEAT_HZ = 20.0
#: a console that reconnects within this time (a reload, a network blip) keeps the robot going
GRACE_S = 1.0


class ConsolePresence:
    """``heartbeat()`` while a console is open, ``lost()`` once after the last one went."""

    def __init__(self, heartbeat: Callable[[], None], lost: Callable[[], None]):
        self._heartbeat_fn = heartbeat
        self._lost_fn = lost
        self._lock = threading.RLock()
        self.active = None  # the client that has the controls
        self.waiting: list = []
        self._lost_at: float | None = None  # when the last console tab went away
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="heartbeat", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()

    def connect(self, client) -> bool:
        """A console tab opened: True if it has the controls, False if it waits."""
        with self._lock:
            if self.active is None:
                self.active = client
                self._lost_at = None
                return True
            self.waiting.append(client)
            return False

    def disconnect(self, client):
        """A console tab closed; returns the waiting client that takes over (or None)."""
        with self._lock:
            if client in self.waiting:
                self.waiting.remove(client)
                return None
            if self.active is None or client.client_id != self.active.client_id:
                return None
            self.active = self.waiting.pop(0) if self.waiting else None
            if self.active is None:
                self._lost_at = time.monotonic()
            return self.active

    @property
    def connected(self) -> bool:
        with self._lock:
            return self.active is not None

    def beat(self) -> None:
        """Send the controller's heartbeat if a console is open (or within the grace time);
        after the grace, the console is lost. Called by the heartbeat thread and, so that one
        starved thread cannot stop the robot on a busy machine, by the app's other threads."""
        lost = self._lost_at  # plain reads: never wait for a lock to send the heartbeat
        gone = lost is not None and time.monotonic() - lost > GRACE_S
        beat = self.active is not None or (lost is not None and not gone)
        if gone:
            with self._lock:
                if self._lost_at is not lost or self.active is not None:
                    gone = False  # a console came back meanwhile
                else:
                    self._lost_at = None
        if beat:
            self._heartbeat_fn()
        elif gone:
            self._lost_fn()

    def _run(self) -> None:
        while not self._stop.wait(1.0 / HEARTBEAT_HZ):
            self.beat()
