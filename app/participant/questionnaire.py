"""The questionnaire after a strategy block, as one participant's modal (Table 1's 7-point items).

Each item is a row of buttons, one per point of its scale, with its anchors. An item nobody has
answered says so and has no button marked; one click on a number is the answer, and the chosen
button is then marked (a viser button group shows no selected state of its own,
docs/design.md §4, so the mark is in its label). The answers can be sent only once every item
has one, so no default is ever recorded as an answer; they are sent once.

Every protocol string (item text, anchors) is shown as text: escaped into HTML, never read as
Markdown or HTML.
"""

from __future__ import annotations

import html
import threading
from collections.abc import Callable

from lqrl.errors import InputError

CHOSEN = " ✓"  # appended to the label of the chosen point's button
UNANSWERED = "not answered yet"


def as_text(text: str) -> str:
    """A protocol string as HTML that shows exactly its characters (no markup of its own)."""
    return html.escape(str(text), quote=True)


def _state_html(value: int | None) -> str:
    if value is None:
        return f"<div style='font-size:0.8em;color:#b45309;padding:0 0.5em'>{UNANSWERED}</div>"
    return ("<div style='font-size:0.8em;color:#15803d;padding:0 0.5em'>"
            f"your answer: <b>{value}</b></div>")


class QuestionnaireModal:
    """One client's questionnaire for one block.

    ``submit(values)`` gets {item id: int} and stores them (it raises InputError if they cannot
    be stored, e.g. already answered); on success the modal closes and ``on_done`` runs.
    """

    def __init__(self, client, items, *, title: str,
                 submit: Callable[[dict[str, int]], None],
                 on_done: Callable[[], None] | None = None):
        self.client = client
        self.items = list(items)
        self._submit = submit
        self._on_done = on_done
        self._lock = threading.Lock()
        self._sent = False
        self._answers: dict[str, int] = {}
        gui = client.gui
        self.modal = gui.add_modal(title)
        self.groups, self._states = {}, {}
        with self.modal:
            gui.add_markdown(
                "Please rate how much you agree with each statement about the robot you just "
                "worked with. Click the number of your answer for every statement, then press "
                "**Send answers**."
            )
            for k, item in enumerate(self.items, start=1):
                lo, hi = item.scale
                gui.add_html(f"<div style='font-weight:600;padding:0.6em 0.5em 0.2em 0.5em'>"
                             f"{k}. {as_text(item.text)}</div>")
                group = gui.add_button_group(f"Item {k}", self._labels(item, None))
                gui.add_html(
                    "<div style='display:flex;justify-content:space-between;font-size:0.8em;"
                    f"color:#555;padding:0 0.5em'><span>{lo} = "
                    f"{as_text(item.anchors[0])}</span><span>{hi} = "
                    f"{as_text(item.anchors[1])}</span></div>"
                )
                self._states[item.id] = gui.add_html(_state_html(None))
                group.on_click(lambda e, item=item: self._choose(item, e.target.value))
                self.groups[item.id] = group
            self.note = gui.add_markdown("")
            self.button = gui.add_button("Send answers", color="green")
            self.button.on_click(lambda _e: self.send())

    @staticmethod
    def _labels(item, chosen: int | None) -> tuple[str, ...]:
        lo, hi = item.scale
        return tuple(str(v) + (CHOSEN if v == chosen else "") for v in range(lo, hi + 1))

    def _choose(self, item, label: str) -> None:
        """A click on one of ``item``'s numbers: that is its answer, marked as chosen."""
        value = int(label.removesuffix(CHOSEN))
        with self._lock:
            if self._sent:
                return
            self._answers[item.id] = value
        group = self.groups[item.id]
        group.options = self._labels(item, value)
        self._states[item.id].content = _state_html(value)

    def values(self) -> dict[str, int]:
        """The answers chosen so far, {item id: value}."""
        with self._lock:
            return dict(self._answers)

    def send(self) -> bool:
        """Send the answers once; False (with a note to the participant) if not all are given."""
        with self._lock:
            if self._sent:
                return False
            missing = [k for k, it in enumerate(self.items, 1) if it.id not in self._answers]
            if missing:
                self.note.content = (
                    "**Please choose an answer for every statement** (still to answer: "
                    + ", ".join(str(k) for k in missing) + ")."
                )
                return False
            self._sent = True
            answers = dict(self._answers)
            self.button.disabled = True
        try:
            self._submit(answers)
        except InputError as exc:
            self.note.content = f"**Could not store the answers:** {as_text(exc)}"
            with self._lock:
                self._sent = False
            self.button.disabled = False
            return False
        self.close()
        if self._on_done is not None:
            self._on_done()
        return True

    def close(self) -> None:
        with self._lock:
            if self.modal.closed:
                return
            self.modal.close()


class QuestionnaireDesk:
    """Shows the due questionnaire on every participant tab, and again after a reload.

    ``due()`` returns (strategy, items) while a questionnaire is due, else None; ``submit``
    stores the answers (the session manager refuses a second submission). ``sync()`` opens or
    closes the modals to match.
    """

    def __init__(self, server, due: Callable[[], tuple[str, list] | None],
                 submit: Callable[[dict[str, int]], None]):
        self.server = server
        self._due = due
        self._submit = submit
        self._lock = threading.Lock()
        self.modals: dict[int, QuestionnaireModal] = {}
        self._current = None
        server.on_client_connect(lambda client: self.sync())
        server.on_client_disconnect(self._gone)

    def _gone(self, client) -> None:
        with self._lock:
            self.modals.pop(client.client_id, None)

    def sync(self) -> None:
        due = self._due()
        with self._lock:
            if due is None or due[0] != self._current:
                for modal in self.modals.values():
                    modal.close()
                self.modals.clear()
                self._current = None if due is None else due[0]
            if due is None:
                return
            strategy, items = due
            for client_id, client in self.server.get_clients().items():
                if client_id not in self.modals:
                    self.modals[client_id] = QuestionnaireModal(
                        client, items, title="About the robot you just worked with",
                        submit=self._submit, on_done=self._done)

    def _done(self) -> None:
        threading.Thread(target=self.sync, daemon=True).start()
