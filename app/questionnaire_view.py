"""The questionnaire after a strategy block, as one participant's modal (Table 1's 7-point items).

Each item is a slider 1..7 with its anchors (a slider shows the choice; a button group shows no
selected state, docs/design.md §4). Every slider must be moved before the answers can be sent,
so an untouched default is never recorded as an answer; the answers are sent once.
"""

from __future__ import annotations

import html
import threading
from collections.abc import Callable

from lqrl.errors import InputError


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
        self._touched: set[str] = set()
        gui = client.gui
        self.modal = gui.add_modal(title)
        self.sliders = {}
        with self.modal:
            gui.add_markdown(
                "Please rate how much you agree with each statement about the robot you just "
                "worked with. Move every slider to your answer, then press **Send answers**."
            )
            for k, item in enumerate(self.items, start=1):
                lo, hi = item.scale
                gui.add_markdown(f"**{k}. {item.text}**")
                slider = gui.add_slider(f"Item {k}", min=lo, max=hi, step=1,
                                        initial_value=(lo + hi) // 2,
                                        marks=tuple((v, str(v)) for v in range(lo, hi + 1)))
                gui.add_html(
                    "<div style='display:flex;justify-content:space-between;font-size:0.8em;"
                    f"color:#555;padding:0 0.5em 0.6em 0.5em'><span>{lo} = "
                    f"{html.escape(item.anchors[0])}</span><span>{hi} = "
                    f"{html.escape(item.anchors[1])}</span></div>"
                )
                slider.on_update(lambda _e, item_id=item.id: self._touch(item_id))
                self.sliders[item.id] = slider
            self.note = gui.add_markdown("")
            self.button = gui.add_button("Send answers", color="green")
            self.button.on_click(lambda _e: self.send())

    def _touch(self, item_id: str) -> None:
        with self._lock:
            self._touched.add(item_id)

    def values(self) -> dict[str, int]:
        return {item_id: int(round(s.value)) for item_id, s in self.sliders.items()}

    def send(self) -> bool:
        """Send the answers once; False (with a note to the participant) if not all are given."""
        with self._lock:
            if self._sent:
                return False
            missing = [k for k, it in enumerate(self.items, 1) if it.id not in self._touched]
            if missing:
                self.note.content = (
                    "**Please move the slider of every statement** (still to answer: "
                    + ", ".join(str(k) for k in missing) + ")."
                )
                return False
            self._sent = True
            self.button.disabled = True
        try:
            self._submit(self.values())
        except InputError as exc:
            self.note.content = f"**Could not store the answers:** {exc}"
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
