"""The recorder: the 20 Hz thread that stores a running trial and notices what happened.

Each round, under the study desk's lock: ``SessionManager.poll()`` commits the samples the tee
hands it and finishes the trial when the controller is done; a controller process that died is
replaced (its trial kept, marked aborted) unless serve is stopping; the controller entering its
safe or fault state is told to the listeners; and when the session moved (a trial started or
ended, a questionnaire came due) the followers — the console's view model, the participant
side — are told, with the trial's spec.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable, Sequence

from hardware.realtime.status import HALTED, ControllerStatus, State
from lqrl.errors import Fault, InputError
from study.session import SessionState

RECORD_HZ = 20.0


class Recorder:
    """Records for ``desk`` (app.console.desk.StudyDesk) from ``keeper``'s controller.

    ``followers`` are called as ``follower(progress, spec)`` when the session moved (spec None:
    no trial); ``beat()`` runs first in every round (the console's heartbeat, so that one
    starved thread cannot stop the robot on a busy machine).
    """

    def __init__(self, desk, keeper, *, listeners, notices,
                 followers: Sequence[Callable] = (), beat: Callable[[], None] | None = None,
                 log: Callable[[str], None] = print, rate_hz: float = RECORD_HZ):
        self.desk = desk
        self.keeper = keeper
        self.listeners = listeners
        self.notices = notices
        self.followers = tuple(followers)
        self.beat = beat
        self.log = log
        self.period = 1.0 / rate_hz
        self._seen = None
        self._state = None  # the controller's state in the last round
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def join(self, timeout: float = 2.0) -> None:
        """Wait for the thread to end (it ends once the keeper is stopping)."""
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout)

    def _run(self) -> None:
        while not self.keeper.stopping.wait(self.period):
            try:
                self.round()
            except Exception:
                traceback.print_exc()

    def round(self) -> None:
        """Store new samples, finish the trial when it is done, notice a dead controller."""
        if self.beat is not None:
            self.beat()
        desk = self.desk
        with desk.lock:
            if self.keeper.stopping.is_set():  # shutting down: the controller stops on purpose
                return
            status = self.keeper.status()
            self._watch_state(status)
            if not status.alive:
                if self.keeper.unrestartable is None:  # else the console says so: no retry loop
                    self._controller_died()
                return
            if desk.session.state is SessionState.RUNNING:
                desk.session.poll()
            if desk.session.state is not SessionState.RUNNING and self.keeper.tee.recording:
                self.keeper.tee.stop_recording()
            self.follow()

    def _watch_state(self, status: ControllerStatus) -> None:
        state = State.FAULT if not status.alive else status.state
        if state in HALTED and self._state not in HALTED:
            s = self.desk.session
            self.listeners.event("fault", status.fault or f"the robot is {state.label}",
                                 {"participant": s.code,
                                  "trial_id": s.progress()["trial_id"]})
        self._state = state

    def _controller_died(self) -> None:
        desk = self.desk
        was_running = desk.abort_running("the controller process stopped unexpectedly")
        try:
            self.keeper.replace()
        except (Fault, InputError) as exc:  # e.g. the robot cannot be opened, serve is stopping
            self.keeper.unrestartable = str(exc)
            self.notices.post(f"The controller process stopped and could not be started again "
                              f"({exc}). The robot is not driven; restart serve.")
            self.log(f"lqrl-study: {self.notices.text}")
            return
        notice = ("The controller process stopped unexpectedly"
                  + (" during the trial; that attempt is kept and marked aborted" if
                     was_running else "")
                  + ". A new controller was started: the robot is safe and the study can "
                    "go on.")
        self.notices.post(notice)
        desk.store.add_event("controller_restart", notice,
                             participant_id=desk.session.participant_id)
        self.log(f"lqrl-study: {notice}")
        self.follow()

    def follow(self) -> None:
        """Tell the followers when the session moved (under the desk's lock)."""
        progress = self.desk.session.progress()
        key = (progress["participant"], progress["state"], progress["step"],
               progress["trial_id"])
        if key == self._seen:
            return
        self._seen = key
        spec = self.desk.spec if progress["trial_id"] is not None else None
        for follower in self.followers:
            follower(progress, spec)
