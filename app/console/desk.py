"""The study desk: the session as the console's buttons drive it.

Register or open a participant, start the next trial (or end the break), abort, redo, e-stop,
re-enable, restart the twin, end the session, store the questionnaire's answers. Every action
runs under the desk's ``lock``, which the recorder takes for its rounds too: one thing at a
time happens to the session. Person-caused refusals are InputError, failures of the controller
or the robot a Fault (the console shows both).
"""

from __future__ import annotations

import threading

from lqrl.errors import ControllerFault, InputError
from study.session import SessionState


class StudyDesk:
    """The session façade over ``store`` (an app.lab.listeners.StoreTap) and ``keeper``.

    ``session_cls(store, runner)`` makes a session manager (study.session.SessionManager);
    ``notices`` (app.console.model.Notices) takes the desk's messages to the experimenter,
    ``listeners`` (app.lab.listeners.Listeners) hears the session's start and end, e-stops and
    questionnaires (the store tap tells them about trials).
    """

    def __init__(self, store, keeper, session_cls, *, notices, listeners, log=print):
        self.store = store
        self.protocol = store.protocol()
        self.keeper = keeper
        self.session_cls = session_cls
        self.session = session_cls(store, keeper.tee)
        self.notices = notices
        self.listeners = listeners
        self.log = log
        self.lock = threading.RLock()
        self.spec = None  # the spec of the trial started last

    def running(self) -> bool:
        """Whether a trial runs now."""
        return self.session.state is SessionState.RUNNING

    def _who(self) -> dict:
        return {"participant": self.session.code}

    def abort_running(self, reason: str) -> bool:
        """Abort the running trial, if one runs (stored, marked with ``reason``)."""
        with self.lock:
            if self.session.state is not SessionState.RUNNING:
                return False
            try:
                self.session.abort_trial(reason)
            except InputError:
                return False
            return True

    # -- participants -------------------------------------------------------------------------
    def register(self, code: str, demographics: dict[str, str | None] | None = None) -> None:
        """Register a participant with their answers to the protocol's demographics (field ->
        choice or "prefer not to say"; a field left out was not asked)."""
        with self.lock:
            self.session.register(code, demographics=demographics)
            self.notices.post("")
            self.listeners.event("session_start", "registered", self._who())

    def select(self, code: str) -> None:
        if not code or code == "—":
            raise InputError("pick a registered participant first (or register a new one)")
        with self.lock:
            self.session.open(code)
            self.notices.post("")
            self.listeners.event("session_start", "opened", self._who())

    def end_session(self) -> None:
        with self.lock:
            if self.session.state not in (SessionState.DONE, SessionState.IDLE):
                raise InputError(f"the session is not finished (it is at '{self.session.state}')")
            who = self._who()
            self.session = self.session_cls(self.store, self.keeper.tee)
            self.notices.post("Session ended. Register or open the next participant.")
            if who["participant"] is not None:
                self.listeners.event("session_end", "ended by the experimenter", who)

    # -- trials -------------------------------------------------------------------------------
    def start_next(self) -> None:
        """The start button: the next trial, or end the break."""
        with self.lock:
            if self.session.state is SessionState.BREAK:
                self.session.end_break()
                return
            if self.keeper.status().halted:
                raise InputError("the robot is in its safe state: re-enable it first")
            self.spec = self.session.start_trial()
            self.notices.post("")

    def abort(self) -> None:
        with self.lock:
            self.session.abort_trial("aborted by the experimenter")
            self.notices.post("Trial aborted: the attempt is kept and marked; start it again "
                              "to redo.")

    def redo(self) -> None:
        """Redo the current step: abort it if it is running, then start a new attempt."""
        with self.lock:
            self.abort_running("aborted by the experimenter to redo")
            self.start_next()

    def submit_answers(self, values: dict[str, int]) -> None:
        with self.lock:
            strategy = getattr(self.session.current_step, "strategy", None)
            self.session.submit_answers(values)
            self.listeners.event("questionnaire", str(strategy), self._who())
            self.notices.touch()

    # -- the robot ----------------------------------------------------------------------------
    def estop(self) -> None:
        self.keeper.estop()
        with self.lock:
            self.abort_running("emergency stop")
            self.store.add_event("estop", "from the console",
                                 participant_id=self.session.participant_id)
            self.listeners.event("estop", "from the console", self._who())
            self.notices.post("EMERGENCY STOP: robot in its safe state. Re-enable it to go on.")

    def reenable(self) -> None:
        self.keeper.reenable()
        self.notices.post("")

    def restart_robot(self) -> None:
        """The console's "restart the twin": a fresh simulated robot at rest (between trials).

        For when the twin cannot be re-enabled: in its safe state nobody holds the simulated
        wrist, gravity takes it to a stop outside the soft limits, and re-enabling is refused.
        """
        with self.lock:
            if self.session.state is SessionState.RUNNING:
                raise InputError("a trial is running: abort it first")
            self.keeper.replace()
            self.store.add_event("controller_restart", "the experimenter restarted the twin",
                                 participant_id=self.session.participant_id)
            self.notices.post("The simulated robot was restarted at rest.")

    def console_lost(self) -> None:
        """The last console tab closed: stop any trial and put the robot in its safe state."""
        with self.lock:
            self.abort_running("the experimenter console was closed")
            try:
                self.keeper.estop()
            except ControllerFault as exc:  # no process to tell: its exit disabled the robot
                self.log(f"lqrl-study: console closed; e-stop not sent ({exc})")
            self.notices.post("The console was closed: the robot was put in its safe state"
                              " (any running trial is kept, marked aborted).")
        self.log("lqrl-study: console closed: robot in its safe state")
