"""The console's view model: what the experimenter's console shows of the session, as data.

``session_view()`` is the participant list, the next step in words, which buttons are live, the
plan table and the questionnaires' progress; ``trial_info()`` the trial on screen; the notices
are the one message the app has for the experimenter (a controller restarted, an e-stop, ...).
"""

from __future__ import annotations

import threading

from study.session import SessionState


class Notices:
    """The app's current message to the experimenter, and whether the console should refresh."""

    def __init__(self):
        self._lock = threading.Lock()
        self.text = ""
        self._changed = True

    def post(self, text: str) -> None:
        with self._lock:
            self.text = text
            self._changed = True

    def touch(self) -> None:
        """Something the console shows changed (not the notice)."""
        with self._lock:
            self._changed = True

    def take_changed(self) -> bool:
        with self._lock:
            changed, self._changed = self._changed, False
            return changed


class ConsoleModel:
    """The console's view of ``desk`` (app.console.desk.StudyDesk) and of ``notices``."""

    def __init__(self, desk, notices: Notices):
        self.desk = desk
        self.notices = notices
        self._trial: dict = {}

    def follow(self, progress: dict, spec) -> None:
        """The session moved (called by the recorder): the trial on screen is ``spec`` (or none)."""
        if progress["trial_id"] is not None and spec is not None:
            self._trial = {"label": spec.label, "duration": spec.duration,
                           "theta_star": spec.theta_star, "strategy": spec.strategy}
        else:
            self._trial = {}
        self.notices.touch()

    def trial_info(self) -> dict:
        return dict(self._trial)

    def session_changed(self) -> bool:
        return self.notices.take_changed()

    def session_view(self) -> dict:
        desk = self.desk
        with desk.lock:
            s = desk.session
            store = desk.store
            state = s.state
            notice = self.notices.text
            codes = [str(c) for c in store.participants()["participant"]]
            running = state is SessionState.RUNNING
            view = {"participants": codes, "participant": s.code, "plan": "",
                    "running": running, "questionnaires": "", "can_start": False,
                    "can_abort": running,
                    "can_redo": state in (SessionState.RUNNING, SessionState.FAMILIARISATION,
                                          SessionState.RECORDED) and self._has_attempt(),
                    "can_end": state is SessionState.DONE,
                    "start_label": "Start next trial", "next": ""}
            if s.code is None:
                view["next"] = notice or "Register or open a participant to begin."
                return view
            step = s.current_step
            n = len(s.steps)
            if state is SessionState.RUNNING:
                p = s.progress()
                view["next"] = (f"**Running:** step {p['step']}/{n} — {step.trial_kind} trial, "
                                f"{p['strategy']} / {p['task']} (attempt {p['attempt']})")
                view["start_label"] = "Trial running…"
            elif state in (SessionState.FAMILIARISATION, SessionState.RECORDED):
                kind = state.value
                attempts = store.step_attempts(s.participant_id).get(step.index, [])
                again = f" again (attempt {len(attempts) + 1})" if attempts else ""
                view["next"] = (f"**Next:** step {step.index + 1}/{n} — {kind} trial, "
                                f"{step.strategy} / {step.task}")
                view["start_label"] = f"Start {kind} trial{again}"
                view["can_start"] = True
            elif state is SessionState.QUESTIONNAIRE:
                view["next"] = (f"**Questionnaire** about {step.strategy}: waiting for the "
                                "participant to send it on their display.")
                view["start_label"] = "Waiting for the questionnaire"
            elif state is SessionState.BREAK:
                view["next"] = f"**Break** before the {step.strategy} block."
                view["start_label"] = "End the break"
                view["can_start"] = True
            elif state is SessionState.DONE:
                view["next"] = "**Session complete.** All trials and questionnaires are stored."
                view["start_label"] = "Session complete"
            if notice:
                view["next"] = f"{notice}\n\n{view['next']}"
            view["plan"] = self._plan_table()
            view["questionnaires"] = self._questionnaire_progress()
            return view

    def _has_attempt(self) -> bool:
        s = self.desk.session
        step = s.current_step
        if step is None or s.participant_id is None:
            return False
        return bool(self.desk.store.step_attempts(s.participant_id).get(step.index))

    def _plan_table(self) -> str:
        s = self.desk.session
        attempts = self.desk.store.step_attempts(s.participant_id)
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
        s = self.desk.session
        items = {it.id for it in self.desk.protocol.questionnaire}
        lines = []
        for step in s.steps:
            if step.kind != "questionnaire":
                continue
            got = self.desk.store.answered(s.participant_id, step.strategy)
            if items <= got:
                mark = "✓ answered"
            elif step.index == s.cursor:
                mark = "waiting for the participant"
            else:
                mark = "after its block"
            lines.append(f"- **{step.strategy}**: {mark}")
        return "\n".join(lines) or "no questionnaire in this protocol"
