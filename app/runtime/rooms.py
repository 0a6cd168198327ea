"""What ``serve`` runs between the controller process and the two browser UIs: the app's rooms.

- the controller's keeper (app.runtime.keeper): the ControllerProcess and the Tee that shares
  its samples between the display and the store;
- the study desk (app.console.desk): the session as the console's buttons drive it;
- the recorder (app.console.recorder): the 20 Hz thread that stores a running trial, notices a dead
or
  faulted controller and tells the followers when the session moved;
- the console's view model (app.console.model) and who has the console (app.console.presence:
  the controller's heartbeat);
- the participant side (app.participant.side): the display's messages, the questionnaire due.

Threads (none of them is the 1 kHz tick, which has its own process): the recorder, the console's
heartbeat (20 Hz, beating only while a console tab is open) and, in serve, the publisher
(app.runtime.publisher). ``StudyApp`` builds the rooms in order, each with its collaborators, and
starts and
stops them together; listeners (app.lab.listeners) hear what is stored.
"""

from __future__ import annotations

from app.console.desk import StudyDesk
from app.console.model import ConsoleModel, Notices
from app.console.presence import ConsolePresence
from app.console.recorder import Recorder
from app.lab.listeners import Listeners, StoreTap
from app.participant.side import ParticipantSide


class StudyApp:
    """The running study behind the console and the display.

    ``keeper`` (app.runtime.keeper.ControllerKeeper) holds the controller process, not yet
    started: ``start()`` starts it (after the servers are up, so their start-up does not compete
    with the loop's first ticks) and the recorder. ``display`` and ``mirror`` are the
    participant display and the console's copy of it (app.participant.display.ParticipantDisplay),
    ``participant_server`` the display's server (for the questionnaire); ``listeners`` see
    app.lab.listeners.
    """

    def __init__(self, store, keeper, session_cls, *, log=print, listeners=(), display=None,
                 mirror=None, participant_server=None):
        self.store = store
        self.keeper = keeper
        self.listeners = Listeners(listeners, log)
        notices = Notices()
        self.desk = StudyDesk(StoreTap(store, self.listeners), keeper, session_cls,
                              notices=notices, listeners=self.listeners, log=log)
        self.model = ConsoleModel(self.desk, notices)
        self.participant = ParticipantSide(self.desk, display=display, mirror=mirror,
                                           server=participant_server)
        self.presence = ConsolePresence(keeper.heartbeat, self.desk.console_lost)
        self.recorder = Recorder(self.desk, keeper, listeners=self.listeners, notices=notices,
                                 followers=(self.model.follow, self.participant.follow),
                                 beat=self.presence.beat, log=log)

    def start(self) -> None:
        """Start the controller process (its Fault if it cannot), the recorder, the heartbeat."""
        self.keeper.start()
        self.recorder.start()
        self.presence.start()

    def shutdown(self, reason: str) -> None:
        """Stop: abort a running trial (stored, marked with ``reason``), stop the controller
        (robot safe). The stop flag is set first: from then on the recorder never takes the
        stopping controller for a crashed one and no controller is started again; the
        controller is stopped under the desk's lock, after any recorder round in progress."""
        self.keeper.stopping.set()
        self.presence.stop()
        self.recorder.join()
        with self.desk.lock:
            self.desk.abort_running(reason)
            self.keeper.stop()

