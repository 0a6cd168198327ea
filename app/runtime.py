"""What ``serve`` runs: the controller process, the session manager, and the threads between them.

Threads (none of them is the 1 kHz tick, which has its own process):

- the publisher (60 Hz): takes the controller's new samples through the ``Tee`` and moves the
  participant display; a few times a second it refreshes the console;
- the recorder (20 Hz): ``SessionManager.poll()`` — the tee hands it the same samples, which it
  commits to the store and finishes the trial when the controller is done;
- the console's heartbeat (20 Hz, only while a console tab is open).

The tee exists because the display and the store both need every new sample while the controller
has one ring with one reader: it drains the ring once and hands each batch to both.
"""

from __future__ import annotations

import threading
import time
import traceback

import numpy as np

from hardware.trial import build_family
from lqrl.errors import InputError

RECORD_HZ = 20.0


def _concat(batches: list[np.ndarray]) -> np.ndarray | None:
    if not batches:
        return None
    return batches[0] if len(batches) == 1 else np.concatenate(batches)


class Tee:
    """The runner the session manager drives: a ControllerProcess whose samples also go to the
    display. ``pull()`` is the display's copy, ``drain()`` the session's; both drain the ring.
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

    def status(self) -> dict:
        try:
            return dict(self.process.status())
        except Exception as exc:
            return {"state": "fault", "alive": False, "trial_running": False,
                    "fault": f"the controller process does not answer ({exc})"}

    def alive(self) -> bool:
        return bool(self.status().get("alive", True))


class StudyApp:
    """The running study behind the console and the display.

    ``make_process()`` returns a new (not yet started) ControllerProcess; ``start()`` starts it
    (after the servers are up, so their start-up does not compete with the loop's first ticks).
    It is called again to replace a controller whose process died (the trial is marked aborted,
    the study goes on) or, on the twin, when the experimenter restarts the simulated robot.
    """

    def __init__(self, store, make_process, session_cls, *, process=None, log=print):
        self.store = store
        self.protocol = store.protocol()
        self.make_process = make_process
        self.tee = Tee(process if process is not None else make_process())
        self.session = session_cls(store, self.tee)
        self.log = log
        self.display = None  # the participant display (app.display.ParticipantDisplay)
        self.mirror = None  # the console's copy of it (shows the learned trajectory always)
        self.console = None  # app.console.Console
        self.questionnaires = None  # app.cmd_serve's participant-side questionnaire manager
        self._lock = threading.RLock()
        self._trial: dict = {}
        self._spec = None  # the spec of the trial started last
        self._shown_family = None
        self._seen = None
        self._changed = True
        self._notice = ""
        self._stop = threading.Event()
        self._recorder = threading.Thread(target=self._record_loop, name="recorder", daemon=True)
        self.restarts = 0
        self._unrestartable: str | None = None  # why a dead controller could not be replaced
        self.publisher = None  # app.live.Publisher, set by serve

    # -- life cycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Start the controller process (InputError if it cannot) and the recorder."""
        self.tee.process.start()
        self._recorder.start()

    def shutdown(self, reason: str) -> None:
        """Stop: abort a running trial (stored, marked with ``reason``), stop the controller
        (robot safe). The stop flag is set first: from then on the recorder never takes the
        stopping controller for a crashed one and no controller is started again; the
        controller is stopped under the app's lock, after any recorder round in progress."""
        self._stop.set()
        if self._recorder.is_alive() and self._recorder is not threading.current_thread():
            self._recorder.join(timeout=2.0)
        with self._lock:
            if self.session.state == "running":
                try:
                    self.session.abort_trial(reason)
                except InputError:
                    pass
            try:
                self.tee.process.stop()
            except Exception:
                traceback.print_exc()

    # -- the recorder ---------------------------------------------------------------------------
    def _record_loop(self) -> None:
        while not self._stop.wait(1.0 / RECORD_HZ):
            try:
                self.record_round()
            except Exception:
                traceback.print_exc()

    def record_round(self) -> None:
        """Store new samples, finish the trial when it is done, notice a dead controller."""
        if self.console is not None:
            self.console.beat()
        with self._lock:
            if self._stop.is_set():  # shutting down: the controller is stopped on purpose
                return
            status = self.tee.status()
            if not status.get("alive", True):
                if self._unrestartable is None:  # else the console says so: no retry loop
                    self._controller_died(status)
                return
            if self.session.state == "running":
                self.session.poll()
            if self.session.state != "running" and self.tee.recording:
                self.tee.stop_recording()
            self._follow_session()

    def _controller_died(self, status: dict) -> None:
        was_running = self.session.state == "running"
        if was_running:
            self.session.abort_trial("the controller process stopped unexpectedly")
        try:
            self._replace_process()
        except InputError as exc:  # e.g. the robot cannot be opened, or serve is stopping
            self._unrestartable = str(exc)
            self._notice = (f"The controller process stopped and could not be started again "
                            f"({exc}). The robot is not driven; restart serve.")
            self.log(f"lqrl-study: {self._notice}")
            self._changed = True
            return
        self._notice = ("The controller process stopped unexpectedly"
                        + (" during the trial; that attempt is kept and marked aborted" if
                           was_running else "")
                        + ". A new controller was started: the robot is safe and the study can "
                          "go on.")
        self.store.add_event("controller_restart", self._notice,
                             participant_id=self.session.participant_id)
        self.log(f"lqrl-study: {self._notice}")
        self._changed = True
        self._follow_session()

    def _replace_process(self) -> None:
        """A new controller in place of the current one (under the app's lock); never while
        serve is shutting down."""
        if self._stop.is_set():
            raise InputError("serve is stopping: no new controller is started")
        self.tee.stop_recording()
        with self.tee._lock:
            old = self.tee.process
        try:
            old.stop()
        except Exception:
            pass
        process = self.make_process()
        process.start()
        self.tee.process = process
        self.restarts += 1
        self._unrestartable = None

    def restart_robot(self) -> None:
        """The console's "restart the twin": a fresh simulated robot at rest (between trials).

        For when the twin cannot be re-enabled: in its safe state nobody holds the simulated
        wrist, gravity takes it to a stop outside the soft limits, and re-enabling is refused.
        """
        with self._lock:
            if self.session.state == "running":
                raise InputError("a trial is running: abort it first")
            self._replace_process()
            self.store.add_event("controller_restart", "the experimenter restarted the twin",
                                 participant_id=self.session.participant_id)
            self._notice = "The simulated robot was restarted at rest."
            self._changed = True

    def _follow_session(self) -> None:
        """Keep the display in step with the session (trial drawn, questionnaire shown)."""
        s = self.session
        progress = s.progress()
        key = (progress["participant"], progress["state"], progress["step"],
               progress["trial_id"])
        if key == self._seen:
            return
        self._seen = key
        self._changed = True
        spec = self._spec
        if progress["trial_id"] is not None and spec is not None:
            self._trial = {"label": spec.label, "duration": spec.duration,
                           "theta_star": spec.theta_star, "strategy": spec.strategy}
            for view in (self.display, self.mirror):
                if view is not None:
                    view.set_trial(build_family(spec), np.asarray(spec.theta_star))
        else:
            self._trial = {}
            for view in (self.display, self.mirror):
                if view is not None:
                    view.set_trial(None, None)
        if self.questionnaires is not None:
            self.questionnaires.sync()

    # -- what the console and display call ------------------------------------------------------
    def heartbeat(self) -> None:
        try:
            self.tee.process.heartbeat()
        except Exception:
            pass

    def console_lost(self) -> None:
        """The last console tab closed: stop any trial and put the robot in its safe state."""
        with self._lock:
            if self.session.state == "running":
                self.session.abort_trial("the experimenter console was closed")
            try:
                self.tee.process.estop()
            except Exception:
                pass
            self._notice = ("The console was closed: the robot was put in its safe state"
                            " (any running trial is kept, marked aborted).")
            self._changed = True
        self.log("lqrl-study: console closed: robot in its safe state")

    def estop(self) -> None:
        self.tee.process.estop()
        with self._lock:
            if self.session.state == "running":
                self.session.abort_trial("emergency stop")
            self.store.add_event("estop", "from the console",
                                 participant_id=self.session.participant_id)
            self._notice = "EMERGENCY STOP: robot in its safe state. Re-enable it to go on."
            self._changed = True

    def reenable(self) -> None:
        self.tee.process.reenable()
        self._notice = ""
        self._changed = True

    def register(self, code: str) -> None:
        with self._lock:
            self.session.register(code)
            self._notice = ""
            self._follow_session()

    def select(self, code: str) -> None:
        if not code or code == "—":
            raise InputError("pick a registered participant first (or register a new one)")
        with self._lock:
            self.session.open(code)
            self._notice = ""
            self._follow_session()

    def start_next(self) -> None:
        """The start button: the next trial, or end the break."""
        with self._lock:
            state = self.session.state
            if state == "break":
                self.session.end_break()
            else:
                status = self.tee.status()
                if status.get("state") in ("safe", "fault"):
                    raise InputError("the robot is in its safe state: re-enable it first")
                self._spec = self.session.start_trial()
                self._notice = ""
            self._follow_session()

    def abort(self) -> None:
        with self._lock:
            self.session.abort_trial("aborted by the experimenter")
            self._notice = "Trial aborted: the attempt is kept and marked; start it again to redo."
            self._follow_session()

    def redo(self) -> None:
        """Redo the current step: abort it if it is running, then start a new attempt."""
        with self._lock:
            if self.session.state == "running":
                self.session.abort_trial("aborted by the experimenter to redo")
            self.start_next()

    def end_session(self) -> None:
        with self._lock:
            if self.session.state not in ("done", "idle"):
                raise InputError(f"the session is not finished (it is at {self.session.state!r})")
            self.session = type(self.session)(self.store, self.tee)
            self._notice = "Session ended. Register or open the next participant."
            self._follow_session()

    def submit_answers(self, values: dict[str, int]) -> None:
        with self._lock:
            self.session.submit_answers(values)
            self._follow_session()

    def due_questionnaire(self):
        """(strategy, items) while the participant's questionnaire is due, else None."""
        with self._lock:
            s = self.session
            if s.state != "questionnaire":
                return None
            return s.current_step.strategy, list(self.protocol.questionnaire)

    def set_handle(self, q) -> None:
        """The participant's drag handle (rad), None when they let go (the twin's spring)."""
        try:
            self.tee.process.set_handle(q)
        except Exception:
            traceback.print_exc()

    def participant_message(self, controller_state: str) -> str | None:
        """What the participant display says now (None: the controller's state decides)."""
        state = self.session.state
        if state == "questionnaire":
            return "Please answer the questions about the robot."
        if state == "break":
            return "Break: relax your hand. The experimenter will continue."
        if state == "done":
            return "The session is complete. Thank you!"
        return None

    def show_learned(self, on: bool) -> None:
        if self.display is not None:
            self.display.show_learned(on)

    def display_stats(self) -> dict:
        publisher = getattr(self, "publisher", None)
        return publisher.stats() if publisher is not None else {}

    def trial_info(self) -> dict:
        return dict(self._trial)

    def session_changed(self) -> bool:
        changed, self._changed = self._changed, False
        return changed

    # -- the console's view of the session --------------------------------------------------------
    def session_view(self) -> dict:
        with self._lock:
            s = self.session
            state = s.state
            codes = [str(c) for c in self.store.participants()["participant"]]
            view = {"participants": codes, "participant": s.code, "plan": "",
                    "questionnaires": "", "can_start": False, "can_abort": state == "running",
                    "can_redo": state in ("running", "familiarisation", "recorded")
                    and self._has_attempt(), "can_end": state == "done",
                    "start_label": "Start next trial", "next": ""}
            if s.code is None:
                view["next"] = self._notice or "Register or open a participant to begin."
                return view
            step = s.current_step
            n = len(s.steps)
            if state == "running":
                p = s.progress()
                view["next"] = (f"**Running:** step {p['step']}/{n} — {step.trial_kind} trial, "
                                f"{p['strategy']} / {p['task']} (attempt {p['attempt']})")
                view["start_label"] = "Trial running…"
            elif state in ("familiarisation", "recorded"):
                kind = "familiarisation" if state == "familiarisation" else "recorded"
                attempts = self.store.step_attempts(s.participant_id).get(step.index, [])
                again = f" again (attempt {len(attempts) + 1})" if attempts else ""
                view["next"] = (f"**Next:** step {step.index + 1}/{n} — {kind} trial, "
                                f"{step.strategy} / {step.task}")
                view["start_label"] = f"Start {kind} trial{again}"
                view["can_start"] = True
            elif state == "questionnaire":
                view["next"] = (f"**Questionnaire** about {step.strategy}: waiting for the "
                                "participant to send it on their display.")
                view["start_label"] = "Waiting for the questionnaire"
            elif state == "break":
                view["next"] = f"**Break** before the {step.strategy} block."
                view["start_label"] = "End the break"
                view["can_start"] = True
            elif state == "done":
                view["next"] = "**Session complete.** All trials and questionnaires are stored."
                view["start_label"] = "Session complete"
            if self._notice:
                view["next"] = f"{self._notice}\n\n{view['next']}"
            view["plan"] = self._plan_table()
            view["questionnaires"] = self._questionnaire_progress()
            return view

    def _has_attempt(self) -> bool:
        s = self.session
        step = s.current_step
        if step is None or s.participant_id is None:
            return False
        return bool(self.store.step_attempts(s.participant_id).get(step.index))

    def _plan_table(self) -> str:
        s = self.session
        attempts = self.store.step_attempts(s.participant_id)
        rows = ["| # | step | status |", "|---:|---|---|"]
        for step in s.steps:
            if step.kind == "trial":
                what = f"{step.trial_kind} · {step.strategy} / {step.task}"
                tries = attempts.get(step.index, [])
                if any(st == "complete" for _, _, st in tries):
                    status = "✓ done" + (f" ({len(tries)} attempts)" if len(tries) > 1 else "")
                elif tries:
                    status = f"{len(tries)} attempt(s), none complete"
                else:
                    status = ""
            elif step.kind == "questionnaire":
                what = f"questionnaire · {step.strategy}"
                status = "✓ answered" if step.index < s.cursor else ""
            else:
                what = "break"
                status = "✓" if step.index < s.cursor else ""
            mark = "▶ " if step.index == s.cursor else ""
            rows.append(f"| {step.index + 1} | {mark}{what} | {status} |")
        return "\n".join(rows)

    def _questionnaire_progress(self) -> str:
        s = self.session
        items = {it.id for it in self.protocol.questionnaire}
        lines = []
        for step in s.steps:
            if step.kind != "questionnaire":
                continue
            got = self.store.answered(s.participant_id, step.strategy)
            if items <= got:
                mark = "✓ answered"
            elif step.index == s.cursor:
                mark = "waiting for the participant"
            else:
                mark = "after its block"
            lines.append(f"- **{step.strategy}**: {mark}")
        return "\n".join(lines) or "no questionnaire in this protocol"


def wait_for(predicate, timeout: float, interval: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()
