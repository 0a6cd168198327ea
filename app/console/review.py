"""One stored trial as the console's review shows it: frames to scrub, plots, and its measures.

Read through the store's public API only (``trials``, ``samples``, ``protocol``), never through
the recorder. The measures are analysis's own (``analysis.metrics.trial_measures``, the call
``lqrl-study analyze`` makes for each trial): the cost of Eqs. 2-3, the interaction time and the
SPARC smoothness (Section 7.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis import metrics
from app.participant.display import Frame
from hardware.control.samples import INTERACTING, RAMP
from hardware.control.trial import build_family
from hardware.realtime.status import State
from lqrl.errors import InputError

THETA_NAMES = ("a", "b", "c", "d", "e", "f", "g")
JOINTS = ("PS", "FE", "RU")


def trial_label(row) -> str:
    """A stored trial's line in the review's list (unique: it ends with the trial id)."""
    return (f"step {int(row['step']) + 1} · {row['kind']} {row['strategy']}/{row['task']} · "
            f"attempt {int(row['attempt'])} · {row['status']} (#{int(row['trial_id'])})")


def trial_choices(store, code: str) -> dict[str, int]:
    """label → trial id of every stored trial of participant ``code`` (any status), in order."""
    trials = store.trials()
    mine = trials[trials["participant"] == code]
    return {trial_label(row): int(row["trial_id"]) for _, row in mine.iterrows()}


def _every(n: int, at_most: int) -> np.ndarray:
    """At most ``at_most`` sample indices spread over 0 … n-1, first and last included."""
    return np.unique(np.linspace(0, n - 1, min(n, at_most)).round().astype(int))


@dataclass
class TrialReview:
    """A stored trial: ``row`` (its line of ``Store.trials()``), samples, family, θ0 and θ*."""

    row: dict
    samples: np.ndarray
    family: object
    theta0: np.ndarray
    theta_star: np.ndarray
    measures: dict | None
    why_no_measures: str = ""

    @property
    def label(self) -> str:
        return trial_label(self.row)

    @property
    def duration(self) -> float:
        return float(self.samples["t"][-1]) if len(self.samples) else 0.0

    def index_at(self, t: float) -> int:
        """The last sample at or before trial time ``t``."""
        k = int(np.searchsorted(self.samples["t"], t, side="right")) - 1
        return min(max(k, 0), len(self.samples) - 1)

    def frame(self, t: float, trail_points: int) -> Frame:
        """What the participant's display showed at trial time ``t``, with the robot's whole
        path so far as its trail (at most ``trail_points`` points)."""
        s = self.samples
        k = self.index_at(t)
        trail = s["q"][:k + 1][_every(k + 1, trail_points)]
        flags = int(s["flags"][k])
        return Frame(t=float(s["t"][k]), q=np.array(s["q"][k], float),
                     xi_star=np.array(s["xi_star"][k], float),
                     theta=np.array(s["theta"][k], float), trail=np.array(trail, float),
                     state=State.RAMP if flags & RAMP else State.RUNNING,
                     interacting=bool(flags & INTERACTING))

    def learned_parameters(self) -> list[int]:
        """The θ components the task asks to learn (θ0 ≠ θ*), else every one."""
        moved = [k for k in range(len(self.theta_star))
                 if not np.isclose(self.theta0[k], self.theta_star[k])]
        return moved or list(range(len(self.theta_star)))

    def theta_plot(self, points: int = 600) -> tuple[tuple[np.ndarray, ...], list[str]]:
        """θ(t) of the learned components and their θ* (flat): (t, θ_k…, θ*_k…), labels."""
        s = self.samples
        idx = _every(len(s), points)
        ks = self.learned_parameters()
        names = [THETA_NAMES[k] if k < len(THETA_NAMES) else f"θ{k}" for k in ks]
        data = [np.asarray(s["t"][idx], float)]
        data += [np.asarray(s["theta"][idx, k], float) for k in ks]
        data += [np.full(len(idx), float(self.theta_star[k])) for k in ks]
        return tuple(data), names + [f"{n}*" for n in names]

    def u_h_plot(self, points: int = 600) -> tuple[tuple[np.ndarray, ...], list[str]]:
        """The participant's torque u_h(t) per joint (N·m): (t, u_PS, u_FE, u_RU), labels."""
        s = self.samples
        idx = _every(len(s), points)
        u = np.asarray(s["u_h"][idx], float)
        names = list(JOINTS[:u.shape[1]]) if u.shape[1] <= len(JOINTS) else [
            f"joint {j}" for j in range(u.shape[1])]
        return (np.asarray(s["t"][idx], float), *u.T), names

    def measures_text(self) -> str:
        """The trial's measures as analyze computes them (markdown)."""
        r = self.row
        head = (f"**{r['participant']}** — {r['kind']} trial, {r['strategy']} / {r['task']}, "
                f"attempt {int(r['attempt'])}, **{r['status']}**, {len(self.samples)} samples "
                f"({self.duration:.1f} s)")
        if self.measures is None:
            return f"{head}\n\nNo measures: {self.why_no_measures}"
        m = self.measures
        return (f"{head}\n\n| measure | value |\n|---|---:|\n"
                f"| cost (Eqs. 2-3) | {m['cost']:.4g} |\n"
                f"| interaction time | {m['interaction_time']:.2f} s |\n"
                f"| smoothness (SPARC) | {m['smoothness']:.3f} |\n"
                f"| final ‖θ − θ*‖ | {m['final_parameter_error']:.4f} |")


def load_review(store, trial_id: int) -> TrialReview:
    """One stored trial for review (InputError if it is not there or has no samples)."""
    trials = store.trials()
    rows = trials[trials["trial_id"] == int(trial_id)]
    if not len(rows):
        raise InputError(f"no trial #{trial_id} in {store.path.name}")
    row = rows.iloc[0].to_dict()
    samples = store.samples(int(trial_id))
    if not len(samples):
        raise InputError(f"trial #{trial_id} has no stored samples: nothing to review")
    protocol = store.protocol()
    spec = protocol.trial_spec(row["strategy"], row["task"])
    theta_star = np.asarray(spec.theta_star, float)
    try:
        measures, why = metrics.trial_measures(
            samples, Q=protocol.Q, R=protocol.R, threshold=protocol.interaction_threshold,
            theta_star=theta_star), ""
    except ValueError as exc:  # e.g. a trial aborted after a sample or two
        measures, why = None, str(exc)
    return TrialReview(row=row, samples=samples, family=build_family(spec),
                       theta0=np.asarray(spec.theta0, float), theta_star=theta_star,
                       measures=measures,
                       why_no_measures=why)
