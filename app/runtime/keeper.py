"""The controller's keeper: the one ControllerProcess serve drives, and the Tee that shares it.

The keeper starts the process, replaces one that died (or the twin, when the experimenter
restarts it) and stops it when serve stops. Its ``stopping`` flag is set first when serve stops:
from then on no controller is started again (docs/design.md §3, "the parent owns the controller
process's life").

The tee exists because the display and the store both need every new sample while the controller
has one ring with one reader: it drains the ring once and hands each batch to both.
"""

from __future__ import annotations

import threading
import traceback

import numpy as np

from hardware.realtime.status import ControllerStatus, State
from lqrl.errors import ControllerFault


def _concat(batches: list[np.ndarray]) -> np.ndarray | None:
    if not batches:
        return None
    return batches[0] if len(batches) == 1 else np.concatenate(batches)


class Tee:
    """The runner the session manager drives (``study.session.Runner``, paced): a
    ControllerProcess whose samples also go to the display. ``pull()`` is the display's copy,
    ``drain()`` the session's; both drain the ring.
    """

    paced = True

    def __init__(self, process):
        self.process = process
        self._lock = threading.Lock()
        self._display: list[np.ndarray] = []
        self._record: list[np.ndarray] = []
        self.recording = False

    def _take(self) -> None:
        try:
            s = self.process.drain()
        except Exception:  # a dead process has nothing more to give
            return
        if s is not None and len(s):
            self._display.append(s)
            if len(self._display) > 600:  # nobody is pulling: keep the newest only
                del self._display[:-60]
            if self.recording:
                self._record.append(s)

    def start_trial(self, spec) -> None:
        with self._lock:
            self._take()  # what came before the trial is not the trial's
            self._record.clear()
            self.recording = True
            self.process.start_trial(spec)

    def stop_recording(self) -> None:
        with self._lock:
            self.recording = False
            self._record.clear()

    def abort_trial(self) -> None:
        try:
            self.process.abort_trial()
        except Exception:
            if self.alive():
                raise

    def drain(self) -> np.ndarray | None:
        with self._lock:
            self._take()
            out, self._record = _concat(self._record), []
            return out

    def pull(self) -> np.ndarray | None:
        with self._lock:
            self._take()
            out, self._display = _concat(self._display), []
            return out

    def status(self) -> ControllerStatus:
        try:
            return self.process.status()
        except Exception as exc:
            return ControllerStatus(state=State.FAULT, alive=False,
                                    fault=f"the controller process does not answer ({exc})")

    def alive(self) -> bool:
        return self.status().alive

    def swap(self, process):
        """Put ``process`` in place of the current one; returns the old one."""
        with self._lock:
            old, self.process = self.process, process
            return old


class ControllerKeeper:
    """Starts, replaces and stops the controller process behind ``tee``.

    ``make_process()`` returns a new (not yet started) ControllerProcess; ``process`` is the
    first one if it is already made (serve makes and starts it before the study file is opened).
    """

    def __init__(self, make_process, *, process=None):
        self.make_process = make_process
        self.tee = Tee(process if process is not None else make_process())
        self.stopping = threading.Event()
        self.restarts = 0
        self.unrestartable: str | None = None  # why a dead controller could not be replaced

    def start(self) -> None:
        """Start the first controller (its Fault, or InputError, if it cannot)."""
        self.tee.process.start()

    def status(self) -> ControllerStatus:
        return self.tee.status()

    def replace(self) -> None:
        """A new controller in place of the current one; never while serve is stopping
        (ControllerFault), nor when the new one cannot start (its error: a Fault of the
        controller or the robot). Called under the study desk's lock."""
        if self.stopping.is_set():
            raise ControllerFault("serve is stopping: no new controller is started")
        self.tee.stop_recording()
        self.tee.process.stop()  # safe on a dead process, and more than once
        process = self.make_process()
        process.start()
        self.tee.swap(process)
        self.restarts += 1
        self.unrestartable = None

    def stop(self) -> None:
        """Stop the controller for good (robot safe); ``stopping`` is set first."""
        self.stopping.set()
        try:
            self.tee.process.stop()
        except Exception:
            traceback.print_exc()

    # -- commands the desk and the views send -------------------------------------------------
    def heartbeat(self) -> None:
        self.tee.process.heartbeat()  # a no-op once the process's memory is released

    def estop(self) -> None:
        self.tee.process.estop()

    def reenable(self) -> None:
        self.tee.process.reenable()

    def set_handle(self, q) -> None:
        """The participant's drag handle (rad), None when they let go (the twin's spring)."""
        try:
            self.tee.process.set_handle(q)
        except Exception:
            traceback.print_exc()
