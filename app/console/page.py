"""The experimenter console: one browser tab on 127.0.0.1 that runs the session.

A large e-stop on top, always in view (pinned to the top of the panel however far it is
scrolled, whatever is opened) and pressed by the Escape key too whenever the console's page has
the focus (``ESTOP_KEY``); under it the live status (loop rate, lateness, the trial's missed
ticks, the interaction indicator, faults in plain words) and tabs for the session (participant:
a new one's code and a choice for each of the protocol's demographics, ``NOT_ASKED`` until
set; plan and progress, start / abort / redo, questionnaire progress, end of session) and θ
against θ*. The console's scene shows what the participant sees.

The page never shows stale state silently: every status update carries a beat number, and a
script on the page (``page_script``) puts a red bar over the page when no beat came for
``STALE_PAGE_S`` (serve's terminal says so too: app.web.servers.SendWatch). Until the controls are
built the page says that it is connecting (on a busy machine that takes a while).

Only one console at a time (app.console.presence): a second tab is told so and gets no controls
(it takes over when the first one closes); the presence sends the controller's heartbeat while a
console is open.
"""

from __future__ import annotations

import contextlib
import html
import math
import threading

import numpy as np

from app.participant.display import Frame
from app.web import viser_adapter
from hardware.realtime.status import ControllerStatus, State
from lqrl.errors import Fault, InputError
from study.protocol import PREFER_NOT

THETA_NAMES = ("a", "b", "c", "d", "e", "f", "g")
#: a demographic field's choice before one is made: the field is not stored (not asked)
NOT_ASKED = "—"
#: the key that presses the e-stop while the console's page has the focus
ESTOP_KEY = "Escape"
#: the page shows that it is stale when no status update came for this long
STALE_PAGE_S = 2.0
CONNECTING = ("<div id='lqrl-connecting' style='padding:0.5em 0.3em;font-size:1.05em'><b>lqrl-study"
              " experimenter console</b><br>Connecting… building the console's controls (on a "
              "busy machine this can take a while).</div>")


def page_script(estop_id: str) -> str:
    """The console page's script (run once per page; the e-stop's element id is updated on
    every build): ``ESTOP_KEY`` presses the e-stop; the e-stop's row is pinned to the top of
    the panel's scrolling area; the review's charts cannot widen the panel; a red bar when
    the status's beat stopped for ``STALE_PAGE_S``."""
    return f"""(() => {{
  window.lqrlEstop = {estop_id!r};
  if (window.lqrlConsole) return;
  window.lqrlConsole = true;
  document.addEventListener("keydown", (e) => {{
    if (e.key !== {ESTOP_KEY!r} || e.repeat) return;
    const button = document.getElementById(window.lqrlEstop);
    if (button) {{ e.preventDefault(); e.stopPropagation(); button.click(); }}
  }}, true);
  const pin = () => {{  // the e-stop's row sticks to the top of the panel's scrolling area
    const button = document.getElementById(window.lqrlEstop);
    const row = button && button.parentElement;
    if (!row || row.style.position === "sticky") return;
    for (let el = row.parentElement; el; el = el.parentElement) {{
      const overflow = getComputedStyle(el).overflowY;
      if (overflow === "auto" || overflow === "scroll") break;  // the scrolling area
      if (overflow === "hidden") el.style.overflow = "clip";  // clips, but lets it stick
    }}
    // its background, spread 10 px past the row by a shadow, hides the status lines and
    // controls that scroll under it (the panel's content is wider than the button's row)
    Object.assign(row.style, {{position: "sticky", top: "0", zIndex: "20",
                              background: "var(--mantine-color-body, #fff)",
                              boxShadow: "0 0 0 10px var(--mantine-color-body, #fff)"}});
  }};
  // viser's uPlot charts size themselves to their container, which in the panel's scroll
  // area grew with them: the Review tab's plots widened the panel ~50 px a second, without
  // end. Their container's width no longer depends on what is inside it.
  const style = document.createElement("style");
  style.textContent = ".uplot-container {{ contain: inline-size; overflow: hidden; }}";
  document.head.appendChild(style);
  const bar = document.createElement("div");
  bar.id = "lqrl-stale";
  bar.setAttribute("role", "alert");
  bar.style.cssText = "position:fixed;top:0;left:0;right:0;z-index:100000;display:none;" +
    "background:#b91c1c;color:#fff;font:600 15px sans-serif;padding:8px 12px;text-align:center";
  document.body.appendChild(bar);
  let seen = null, at = performance.now();
  setInterval(() => {{
    pin();
    const el = document.querySelector("[data-lqrl-beat]");
    const beat = el ? el.getAttribute("data-lqrl-beat") : null;
    const now = performance.now();
    if (beat !== seen) {{ seen = beat; at = now; }}
    const stale = (now - at) / 1000;
    if (stale > {STALE_PAGE_S}) {{
      bar.textContent = "No update from serve for " + Math.round(stale) + " s: what the " +
        "console shows may be out of date. Reconnecting… (serve's terminal says why)";
      bar.style.display = "block";
    }} else {{
      bar.style.display = "none";
    }}
  }}, 250);
}})();"""


def _deg(v: float) -> str:
    return f"{math.degrees(v):7.1f}°"


def theta_table(theta, theta_star, rate_index: int | None = 6) -> str:
    """θ against θ* as a markdown table (angles in degrees, the rate in rad/s)."""
    rows = ["| | θ | θ* | θ − θ* |", "|---|---:|---:|---:|"]
    for k, (v, s) in enumerate(zip(theta, theta_star, strict=False)):
        name = THETA_NAMES[k] if k < len(THETA_NAMES) else f"θ{k}"
        if k == rate_index:
            rows.append(f"| {name} (rate) | {v:.3f}/s | {s:.3f}/s | {v - s:+.3f}/s |")
        else:
            rows.append(f"| {name} | {_deg(v)} | {_deg(s)} | {math.degrees(v - s):+.1f}° |")
    return "\n".join(rows)


def _box(lines: list[str], height_em: float) -> str:
    """A fixed-height block: text that changes never moves the buttons under it."""
    body = "<br>".join(lines)
    return (f"<div style='height:{height_em}em;overflow:hidden;font-size:0.875em;"
            f"line-height:1.4em;padding:0 0.2em'>{body}</div>")


#: the robot is at rest after a trial when it is this close to its rest pose and this still
AT_REST_RAD = math.radians(1.0)
STILL_RAD_S = math.radians(1.0)


def at_rest(status: ControllerStatus, rest=(0.0, 0.0, 0.0)) -> bool:
    """Whether the robot has come to rest (``rest``: the controller's rest pose, serve's
    default) — the end of the minimum-jerk return after a trial."""
    q, qd = status.q, status.qd
    if q is None or qd is None:
        return False
    return bool(np.max(np.abs(np.asarray(q, float) - rest)) < AT_REST_RAD
                and np.max(np.abs(np.asarray(qd, float))) < STILL_RAD_S)


def status_text(status: ControllerStatus, frame: Frame | None, duration: float | None,
                display: dict | None = None) -> str:
    """The live status block in plain words (HTML, always five lines high). The missed ticks
    are those of the running (or last) trial, from ``display["trial_missed"]`` (the
    publisher's count of its LATE samples): between trials the loop's own count keeps
    growing with every busy moment of the machine, and nothing depends on it."""
    state = status.state
    words = {
        State.IDLE: "idle — no trial running", State.RAMP: "trial starting (gains ramping up)",
        State.RUNNING: "trial running",
        State.DONE: ("trial finished, robot at rest" if at_rest(status)
                     else "trial finished, robot returning to rest"),
        State.SAFE: "ROBOT IN SAFE STATE", State.FAULT: "FAULT — robot stopped",
    }[state]
    if not status.alive:
        words = "CONTROLLER PROCESS NOT RUNNING"
    alarm = status.halted or not status.alive
    colour = "#b91c1c" if alarm else "#15803d" if status.moving else "#111"
    lines = [f"<b>Robot:</b> <b style='color:{colour}'>{words}</b>"]
    fault = status.fault
    lines.append(f"<span style='color:#b91c1c'><b>Fault:</b> {html.escape(fault)}</span>"
                 if fault else "&nbsp;")
    if frame is not None and status.moving:
        dur = f" / {duration:.0f}" if duration else ""
        push = ("<b style='color:#16a34a'>● participant pushing</b>" if frame.interacting
                else "○ no interaction")
        lines.append(f"<b>Trial time:</b> {frame.t:5.1f}{dur} s &nbsp; {push}")
    else:
        lines.append("&nbsp;")
    missed = (display or {}).get("trial_missed")
    which = "this trial" if status.trial_running else "last trial"
    lines.append(
        f"<b>Loop:</b> {status.rate_hz or 0:.0f} Hz · late p50 {status.late_p50_us or 0:.0f} µs"
        f" · p99 {status.late_p99_us or 0:.0f} µs · max {status.late_max_us or 0:.0f}"
        " µs · " + (f"missed ticks {which}: {missed}" if missed is not None
                    else "no trial yet")
        # the compiled tick is the norm; say when the Python tick of record runs instead
        + (" · Python tick" if status.compiled is False else ""))
    if display and display.get("updates"):
        lines.append(f"<b>Participant display:</b> {display['rate_hz']:.0f} Hz · tick→sent "
                     f"p50 {display['delay_p50_ms']:.1f} ms · p99 {display['delay_p99_ms']:.1f} ms")
    return _box(lines, 8.6)


class Console:
    """The console on ``server`` (bound to 127.0.0.1 by the caller).

    Its buttons call ``desk`` (app.console.desk.StudyDesk); what it shows comes from ``model``
    (app.console.model.ConsoleModel); ``presence`` (app.console.presence.ConsolePresence) says
    which tab has the controls; ``show_learned(on)`` is the participant side's switch for the
    learned trajectory; ``review`` (app.console.review_view.ReviewView), when given, is the Review
    tab.
    """

    def __init__(self, server, *, desk, model, presence, show_learned, review=None,
                 twin: bool = True):
        self.server = server
        self.review = review
        self.desk = desk
        self.model = model
        self.presence = presence
        self.show_learned = show_learned
        self.twin = twin
        self._lock = threading.RLock()
        self.h: dict = {}  # the active client's handles
        self._client = None  # that client
        self._last_plan = None
        self._beat = 0
        server.gui.set_panel_label("lqrl-study — experimenter console")
        # first, for every page: what it shows until its own controls are built
        server.gui.add_html(CONNECTING)
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    # -- who has the console ----------------------------------------------------------------
    def _connect(self, client) -> None:
        client.gui.add_html("<style>#lqrl-connecting{display:none !important}</style>")
        if self.presence.connect(client):  # built outside any lock: the heartbeat never waits
            self._build(client)
            return
        client.gui.add_markdown(
            "## Console already open\nThe experimenter console is open in another tab or "
            "browser. Only one console can control the study; use that one (this tab takes "
            "over if it is closed)."
        )

    def _disconnect(self, client) -> None:
        active = self.presence.active
        was_active = active is not None and active.client_id == client.client_id
        promoted = self.presence.disconnect(client)
        if was_active:
            with self._lock:
                self.h, self._client = {}, None
            if self.review is not None:
                self.review.forget()
        if promoted is not None:
            promoted.gui.reset()
            self._build(promoted)

    @property
    def connected(self) -> bool:
        return self.presence.connected

    # -- building the controls --------------------------------------------------------------
    def _build(self, client) -> None:
        gui = client.gui
        h = {}
        h["estop"] = gui.add_button("EMERGENCY STOP", color="red", icon=None,
                                    hint="stop the robot now (safe state)")
        h["estop"].on_click(lambda _e: self._act(self.desk.estop))
        # make the e-stop large: viser buttons have one size, so style this one by its id
        estop_id = viser_adapter.element_id(h["estop"])
        gui.add_html(f"<style>[id='{estop_id}']{{height:4.2em !important;"
                     "font-size:1.35em !important;font-weight:700 !important}</style>")
        viser_adapter.run_javascript(client, page_script(estop_id))
        h["reenable"] = gui.add_button("Re-enable the robot", color="orange", disabled=True,
                                       hint="leave the safe state (when its cause is gone)")
        h["reenable"].on_click(lambda _e: self._act(self.desk.reenable))
        if self.twin:
            h["restart"] = gui.add_button(
                "Restart the simulated robot", disabled=True,
                hint="when the twin cannot be re-enabled (it fell outside its soft limits)")
            h["restart"].on_click(lambda _e: self._act(self.desk.restart_robot))
        h["status"] = gui.add_html(_box(["<b>Robot:</b> starting…"], 8.6) + self._beat_mark())
        h["message"] = gui.add_html(_box([], 4.3))
        tabs = gui.add_tab_group()
        with tabs.add_tab("Session"):
            h["who"] = gui.add_markdown("**Participant:** none selected")
            with gui.add_folder("Participant", expand_by_default=True):
                h["pick"] = gui.add_dropdown("Registered", ["—"], initial_value="—")
                h["open"] = gui.add_button("Open this participant")
                h["code"] = gui.add_text("New code", "", hint="pseudonymous code, no names")
                h["demographics"] = {
                    d.name: gui.add_dropdown(d.label, [NOT_ASKED, *d.choices, PREFER_NOT],
                                             initial_value=NOT_ASKED,
                                             hint="asked at registration: leave at "
                                                  f"{NOT_ASKED} when not asked")
                    for d in self.desk.protocol.demographics}
                h["register"] = gui.add_button("Register new participant")
            h["open"].on_click(lambda _e: self._act(self.desk.select, h["pick"].value))
            h["register"].on_click(lambda _e: self._act(self._register))
            with gui.add_folder("Trial", expand_by_default=True):
                h["next"] = gui.add_markdown("")
                h["start"] = gui.add_button("Start next trial", color="green", disabled=True)
                h["abort"] = gui.add_button("Abort trial", color="orange", disabled=True)
                h["redo"] = gui.add_button("Redo the last trial", disabled=True,
                                           hint="run the last trial again as a new attempt")
                h["learned"] = gui.add_checkbox(
                    "Show learned trajectory to participant", False,
                    hint="off by default, as in the paper")
            h["start"].on_click(lambda _e: self._act(self.desk.start_next))
            h["abort"].on_click(lambda _e: self._act(self.desk.abort))
            h["redo"].on_click(lambda _e: self._act(self.desk.redo))
            h["learned"].on_update(lambda _e: self.show_learned(h["learned"].value))
            with gui.add_folder("Questionnaires", expand_by_default=True):
                h["quest"] = gui.add_markdown("")
            with gui.add_folder("Plan", expand_by_default=False):
                h["plan"] = gui.add_markdown("")
            h["end"] = gui.add_button("End session", disabled=True)
            h["end"].on_click(lambda _e: self._act(self.desk.end_session))
        with tabs.add_tab("θ vs θ*"):
            h["theta"] = gui.add_markdown("no trial yet")
        if self.review is not None:
            with tabs.add_tab("Review"):
                self.review.build(gui)
        with self._lock:
            self.h, self._client = h, client
        self.refresh_session()

    def _beat_mark(self) -> str:
        """A new beat number for the page's staleness check (``page_script``)."""
        self._beat += 1
        return f"<span data-lqrl-beat='{self._beat}' hidden></span>"

    def _register(self) -> None:
        code = self.h["code"].value.strip()
        fields = self.h["demographics"]
        self.desk.register(code, {name: box.value for name, box in fields.items()
                                  if box.value != NOT_ASKED})
        self.h["code"].value = ""
        for box in fields.values():
            box.value = NOT_ASKED

    def _act(self, fn, *args) -> None:
        """Run a button's action; a person's mistake, or a fault of the controller or the robot,
        shows as a message, never a traceback."""
        try:
            fn(*args)
            self.say("")
        except (InputError, Fault) as exc:
            self.say(f"<span style='color:#b91c1c'><b>Cannot do that:</b> "
                     f"{html.escape(str(exc))}</span>")
        self.refresh_session()

    def say(self, text: str) -> None:
        with self._controls() as h:
            if "message" in h:
                h["message"].content = _box([text], 4.3)

    @contextlib.contextmanager
    def _controls(self):
        """The active page's handles (``{}`` when there is none), in a scope where a write that
        comes just after that page left is dropped quietly: an update racing the tab's close
        (``viser_adapter.writes_after_leaving``)."""
        with self._lock:
            h, client = self.h, self._client
        if not h:
            yield h
            return
        with viser_adapter.writes_after_leaving(client):
            yield h

    # -- updates ------------------------------------------------------------------------------
    def refresh_session(self) -> None:
        """Participant, plan, buttons, questionnaires: from the app's view of the session."""
        with self._controls() as h:
            if h:
                self._show_session(h)

    def _show_session(self, h: dict) -> None:
        view = self.model.session_view()
        codes = view["participants"] or ["—"]
        h["pick"].options = codes
        if view["participant"] in codes:
            h["pick"].value = view["participant"]
        h["who"].content = (f"**Participant:** {view['participant']}" if view["participant"]
                            else "**Participant:** none selected — register or open one")
        h["next"].content = view["next"]
        h["start"].disabled = not view["can_start"]
        h["start"].label = view["start_label"]
        h["abort"].disabled = not view["can_abort"]
        h["redo"].disabled = not view["can_redo"]
        h["end"].disabled = not view["can_end"]
        h["quest"].content = view["questionnaires"]
        if view["plan"] != self._last_plan:
            h["plan"].content = view["plan"]
            self._last_plan = view["plan"]
        if self.review is not None:
            self.review.set_busy(view["running"])
            self.review.set_participants(view["participants"], view["participant"])

    def update(self, frame: Frame | None, status: ControllerStatus, display_stats: dict) -> None:
        """Live status (from the publisher, a few times a second, with its own numbers)."""
        with self._controls() as h:
            if h:
                self._show_status(h, frame, status, display_stats)

    def _show_status(self, h: dict, frame: Frame | None, status: ControllerStatus,
                     display_stats: dict) -> None:
        trial = self.model.trial_info()
        h["status"].content = status_text(status, frame, trial.get("duration"),
                                          display_stats) + self._beat_mark()
        safe = status.halted and status.alive
        h["reenable"].disabled = not (safe and not status.trial_running)
        if "restart" in h:
            h["restart"].disabled = not status.halted or status.trial_running
        if frame is not None and trial.get("theta_star") is not None:
            h["theta"].content = (f"**{trial.get('label', '')}**\n\n"
                                  + theta_table(frame.theta, np.asarray(trial["theta_star"])))
        if self.model.session_changed():
            self.refresh_session()
