"""The console's trial review: a stored trial played back or scrubbed in the participant's view.

The review has a scene of its own on the console's server (``/review``, beside the live mirror's
``/live``): while a trial is reviewed the live mirror is hidden — it keeps being updated — and
"Back to live" shows it again. Under the Review tab: pick a participant and one of their stored
trials (any status), load it, scrub the time slider or play it at its own speed; θ(t) against
θ* and u_h(t) as uPlot charts, its measures beside them (app.console.review).

Review never disturbs a running trial: while one runs the review is off (controls disabled,
playback stopped, the live view shown), and it reads the store only between trials.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np

from app.console.review import TrialReview, load_review, trial_choices
from app.participant.display import BLUE, GREEN, ORANGE, ParticipantDisplay
from lqrl.errors import InputError
from study.codebook import plot_label

TRAIL_POINTS = 400
PLAY_HZ = 20.0
NONE = "—"
PALETTE = ((37, 99, 235), (234, 88, 12), (22, 163, 74), (147, 51, 234), (219, 39, 119),
           (8, 145, 178), (161, 98, 7))


def _rgb(c, alpha: float = 1.0) -> str:
    return f"rgba({c[0]},{c[1]},{c[2]},{alpha})"


def slider_end(duration: float) -> float:
    """The time slider's end: the trial's duration up to the slider's 0.01 s step (a trial's
    last sample is at 34.999 s of a 35 s trial; the slider reads 35)."""
    return max(math.ceil(round(duration * 100, 6)) / 100, 0.01)


def theta_chart(review: TrialReview):
    """θ(t) and θ* of the learned components as a uPlot chart's data, series and axes: the
    angles in degrees, the rate (θ_g) in rad/s on its own axis at the right; each θ* a wide
    pale band of its θ's colour under that θ's thin line, so a θ that reached θ* is seen
    inside its band instead of hiding it."""
    data, names = review.theta_plot()
    half = len(names) // 2
    ks = review.learned_parameters()
    rate = review.family.rate_index
    t, values = data[0], data[1:]
    series: list[dict] = [{"label": "t (s)"}]
    out = [t]
    for target in (True, False):
        for j, k in enumerate(ks):
            y = values[half + j] if target else values[j]
            is_rate = k == rate
            unit = "rad/s" if is_rate else "°"
            colour = PALETTE[j % len(PALETTE)]
            name = names[half + j] if target else names[j]
            series.append({"label": f"{name} ({unit})", "scale": "rate" if is_rate else "deg",
                           "stroke": _rgb(colour, 0.3 if target else 1.0),
                           "width": 6.0 if target else 1.5})
            out.append(np.asarray(y, float) if is_rate else np.degrees(y))
    axes = [{"label": "t (s)"}, {"scale": "deg", "label": "θ (°)"}]
    if rate in ks:
        axes.append({"scale": "rate", "side": 1, "label": "θ_g (rad/s)", "grid": {"show": False}})
    return tuple(out), tuple(series), tuple(axes)


class ReviewView:
    """The review on the console ``server``: its scene, its playback and the Review tab's panel.

    ``store`` is the study file (read only here), ``live`` the console's live mirror (an
    app.participant.display.ParticipantDisplay with a root frame), ``busy()`` True while a trial
    runs.
    """

    def __init__(self, server, store, *, live: ParticipantDisplay, busy: Callable[[], bool],
                 limits=None):
        self.store = store
        self.live = live
        self.busy = busy
        self.scene = ParticipantDisplay(server, limits=limits, on_handle=None, panel=False,
                                        root="/review", learned_hz=None, visible=False,
                                        trail_points=TRAIL_POINTS)
        self.scene.show_learned(True)
        self._lock = threading.RLock()
        self.review: TrialReview | None = None
        self.h: dict = {}
        self._gui = None  # the console client's GUI the panel is on
        self._was_busy = False
        self._play_stop = threading.Event()
        self._player: threading.Thread | None = None

    # -- the panel ------------------------------------------------------------------------------
    def build(self, gui) -> None:
        """The Review tab's controls, for the client that has the console (call in the tab)."""
        h = {}
        h["note"] = gui.add_markdown("Pick a participant and one of their stored trials.")
        h["who"] = gui.add_dropdown("Review participant", [NONE], initial_value=NONE)
        h["trial"] = gui.add_dropdown("Stored trial", [NONE], initial_value=NONE)
        h["load"] = gui.add_button("Review this trial")
        h["time"] = gui.add_slider("Trial time (s)", min=0.0, max=1.0, step=0.01,
                                   initial_value=0.0, disabled=True)
        h["play"] = gui.add_button("Play", disabled=True)
        h["pause"] = gui.add_button("Pause", disabled=True)
        h["live"] = gui.add_button("Back to live", disabled=True)
        h["measures"] = gui.add_markdown("")
        h["plots"] = gui.add_folder("Plots", expand_by_default=True)
        h["charts"] = []
        h["who"].on_update(lambda _e: self._list_trials())
        h["load"].on_click(lambda _e: self._act(self._load))
        h["time"].on_update(lambda _e: self.show(h["time"].value))
        h["play"].on_click(lambda _e: self._act(self.play))
        h["pause"].on_click(lambda _e: self.pause())
        h["live"].on_click(lambda _e: self.back_to_live())
        with self._lock:
            self.h = h
            self._gui = gui
        self.set_busy(self.busy())

    def forget(self) -> None:
        """The console's client went: its handles are gone."""
        self.pause()
        with self._lock:
            self.h = {}

    def set_participants(self, codes: list[str], current: str | None = None) -> None:
        """The registered participants (and their trials, which may have changed); ``current``
        (the console's) is picked when the list had no valid choice yet."""
        with self._lock:
            h = self.h
        if not h:
            return
        options = list(codes) or [NONE]
        if list(h["who"].options) != options:
            chosen = h["who"].value
            h["who"].options = options
            if chosen not in options:
                chosen = current if current in options else options[-1]
            h["who"].value = chosen
        self._list_trials()

    def _list_trials(self) -> None:
        """The chosen participant's stored trials; when new ones came, the newest is picked
        (what the experimenter just saw run)."""
        with self._lock:
            h = self.h
        if not h or self.busy():
            return
        code = h["who"].value
        labels = list(trial_choices(self.store, code)) if code != NONE else []
        options = labels or [NONE]
        if list(h["trial"].options) != options:
            h["trial"].options = options
            h["trial"].value = options[-1]

    def _act(self, fn) -> None:
        try:
            fn()
        except InputError as exc:
            self._say(f"**Cannot do that:** {exc}")

    def _say(self, text: str) -> None:
        h = self.h
        if h:
            h["note"].content = text

    # -- loading, showing, playing ----------------------------------------------------------------
    def _load(self) -> None:
        if self.busy():
            raise InputError("a trial is running: review it after it ends")
        h = self.h
        choices = trial_choices(self.store, h["who"].value) if h["who"].value != NONE else {}
        if h["trial"].value not in choices:
            raise InputError("pick a participant and one of their stored trials first")
        self.load(choices[h["trial"].value])

    def load(self, trial_id: int) -> TrialReview:
        """Load a stored trial, draw it at its start and show the review (not while a trial
        runs: InputError)."""
        if self.busy():
            raise InputError("a trial is running: review it after it ends")
        self.pause()
        review = load_review(self.store, trial_id)
        with self._lock:
            self.review = review
            h = self.h
        self.scene.set_trial(review.family, review.theta_star)
        self.live.visible = False
        self.scene.visible = True
        if h:
            h["measures"].content = review.measures_text()
            self._charts(review)
            h["time"].max = slider_end(review.duration)
            h["time"].disabled = h["play"].disabled = h["live"].disabled = False
            h["pause"].disabled = True
            h["note"].content = f"Reviewing **{review.label}**."
            if h["time"].value != 0.0:
                h["time"].value = 0.0  # its update shows the start
                return review
        self.show(0.0)
        return review

    def _charts(self, review: TrialReview) -> None:
        h = self.h
        for chart in h["charts"]:
            chart.remove()
        theta, theta_series, theta_axes = theta_chart(review)
        u, u_names = review.u_h_plot()
        u_series = [{"label": "t (s)"}] + [
            {"label": plot_label(f"u_h_{n}"), "stroke": _rgb(c), "width": 1.2}
            for n, c in zip(u_names, (BLUE, ORANGE, GREEN), strict=False)]
        scales = {"x": {"time": False}}
        with h["plots"]:
            h["charts"] = [
                self._gui.add_uplot(theta, theta_series,
                                    title="θ(t) against θ* (the wide pale lines)",
                                    scales=scales, axes=theta_axes, aspect=1.6),
                self._gui.add_uplot(u, tuple(u_series), title="u_h(t), the participant's torque",
                                    scales=scales, axes=({"label": "t (s)"},
                                                         {"label": "u_h (N·m)"}), aspect=1.6),
            ]

    def show(self, t: float) -> None:
        """Draw the reviewed trial at trial time ``t`` (s)."""
        with self._lock:
            review = self.review
        if review is None or self.busy():
            return
        self.scene.update(review.frame(float(t), TRAIL_POINTS))

    def play(self) -> None:
        """Play the reviewed trial at its own speed from the slider's time (to its end)."""
        with self._lock:
            h, review = self.h, self.review
            if review is None or not h:
                raise InputError("load a trial to review first")
            if self._player is not None and self._player.is_alive():
                return
            self._play_stop.clear()
            self._player = threading.Thread(target=self._play, args=(h, review),
                                            name="review-player", daemon=True)
        h["play"].disabled, h["pause"].disabled = True, False
        self._player.start()

    def _play(self, h: dict, review: TrialReview) -> None:
        start_t = h["time"].value if h["time"].value < review.duration else 0.0
        t0 = time.monotonic() - start_t
        while not self._play_stop.wait(1.0 / PLAY_HZ):
            t = min(time.monotonic() - t0, review.duration)
            h["time"].value = round(t, 2)  # its update draws the frame
            if t >= review.duration:
                break
        h["play"].disabled, h["pause"].disabled = self.busy(), True

    def pause(self) -> None:
        self._play_stop.set()
        player = self._player
        if player is not None and player.is_alive() and player is not threading.current_thread():
            player.join(timeout=2.0)

    def back_to_live(self) -> None:
        """Hide the review's scene and show the live mirror again."""
        self.pause()
        self.scene.visible = False
        self.live.visible = True
        h = self.h
        if h:
            h["live"].disabled = True

    def set_busy(self, running: bool) -> None:
        """A trial started (review off: the live view is shown) or ended (review on again)."""
        with self._lock:
            h = self.h
            changed = running != self._was_busy
            self._was_busy = running
        if running and changed:
            self.back_to_live()
        if not h:
            return
        loaded = self.review is not None
        for key in ("who", "trial", "load"):
            h[key].disabled = running
        h["time"].disabled = running or not loaded
        h["play"].disabled = running or not loaded
        if running:
            h["note"].content = ("A trial is running: the review is off until it ends (it never "
                                 "touches the recording).")
        elif changed:
            h["note"].content = "Pick a participant and one of their stored trials."
