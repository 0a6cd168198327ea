"""The participant's side of the running study: what their display says and shows, and when
their questionnaire is due (app.participant.questionnaire shows it)."""

from __future__ import annotations

import numpy as np

from app.participant.questionnaire import QuestionnaireDesk
from hardware.control.trial import build_family
from study.session import SessionState

MESSAGES = {
    SessionState.QUESTIONNAIRE: "Please answer the questions about the robot.",
    SessionState.BREAK: "Break: relax your hand. The experimenter will continue.",
    SessionState.DONE: "The session is complete. Thank you!",
}


class ParticipantSide:
    """The participant display (and the console's mirror of it) kept in step with ``desk``.

    ``server``, when given, is the participant display's viser server: the questionnaire is
    shown there when due and stored through the desk.
    """

    def __init__(self, desk, *, display=None, mirror=None, server=None):
        self.desk = desk
        self.display = display
        self.mirror = mirror  # the console's copy of the display (shows the learned trajectory)
        self.questionnaires = (QuestionnaireDesk(server, self.due_questionnaire,
                                                 desk.submit_answers)
                               if server is not None else None)

    def follow(self, progress: dict, spec) -> None:
        """The session moved (called by the recorder): draw the trial, show what is due."""
        views = [v for v in (self.display, self.mirror) if v is not None]
        if spec is not None:
            family, theta_star = build_family(spec), np.asarray(spec.theta_star)
            for view in views:
                view.set_trial(family, theta_star)
        else:
            for view in views:
                view.set_trial(None, None)
        if self.questionnaires is not None:
            self.questionnaires.sync()

    def due_questionnaire(self):
        """(strategy, items) while the participant's questionnaire is due, else None."""
        with self.desk.lock:
            s = self.desk.session
            if s.state is not SessionState.QUESTIONNAIRE:
                return None
            return s.current_step.strategy, list(self.desk.protocol.questionnaire)

    def message(self) -> str | None:
        """What the participant display says now (None: the controller's state decides)."""
        return MESSAGES.get(self.desk.session.state)

    def show_learned(self, on: bool) -> None:
        if self.display is not None:
            self.display.show_learned(on)
