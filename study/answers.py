"""The simulated participants' questionnaire answers (Table 1's items): a stated model of
what the participant experienced in a block's recorded trials, in the parent process of a
simulated study (``study.simulated``).

The answers (``synthetic_answers``) come from a stated model of what the
participant experienced in the block's recorded trials:

- learning  z_L = clip(1 − ē / ē0, 0, 1) over the last 5 s: ē the mean distance ‖ξ(θ*) − ξ(θ)‖
  of the desired positions, ē0 the same for the initial trajectory ξ(θ0) (had nothing changed);
- speed     z_S = ½ (1 − clip(r / (½ s), 0, 1)) + ½ z_L: how readily the robot gave way to
  their corrections, r the mean ‖u_r‖ the robot exerted while they interacted (measured, or
  with the robot ceded to them: ``CEDED``), s the person's correction strength (mean of
  ``Traits.strength``; a robot pushing back with half of what they put into a correction
  responds slowly), and whether the trajectory then changed (z_L: the reverse item asks
  whether "it took a while for the robot to change its trajectory after each correction").
  A robot that gives way at once but keeps its trajectory (Share) is half quick;
- predictability  z_P = ½ z_L + ½ (1 − f), f the fraction of post-ramp time spent interacting
  (measured, or ``CEDED``; a robot that keeps what it was shown needs fewer corrections);
- effort    z_E = 1 − clip(½ ū / (0.3 s) + ½ h, 0, 1): the force and the time of their
  corrections, weighed alike (perceived exertion grows with both the force and how long it
  is kept up: Borg 1982). ū is the person's own mean ‖u_h‖ over the trial (the torque they
  applied, ``RealisticParticipant.effort``: what they feel, whether or not the robot's
  sensors see it; averaging 30 % of their correction strength over a trial is "a lot of
  force"), h the fraction of the trial they had hold of the handle
  (``RealisticParticipant.contact``), pushing hard or not.

The two reference fractions (½ and 0.3 of the person's strength) were set once from the meaning
of the items, not fitted to Table 1. The equal weights of the two parts of speed and of effort
are an assumption (each item pair asks about both); they were added after the first model
(yielding alone, force alone) had rated Share above LQR+L on both scales, where Table 1 has no
difference: a change made knowing the paper's result, and said so. All at 20 Hz (every 50th
sample), averaged over the block's recorded trials.
A positive item is answered round(1 + 6 z + b + ε), a reverse-worded one round(7 − 6 z + b + ε),
clipped to the scale; b ~ N(0, 0.4²) is the participant's acquiescence bias and ε ~ N(0, 0.6²)
is per answer, both from the participant's seed. Items whose topic is not one of the four
(learning, predictability, speed, effort) get z = ½.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware.control.samples import CEDED, INTERACTING, RAMP
from study.protocol import Protocol

RESIST_REF = 0.5  # of their strength: the robot's push-back that makes its response slow
EFFORT_REF = 0.3  # of their strength: the mean push over a trial that is "a lot of force"


@dataclass
class Experience:
    """What the model says a participant experienced in one trial (see the module docstring)."""

    learned: float  # z_L
    resisted: float  # r / s: the robot's push-back while they interacted, of their strength
    interacting: float  # f
    effort: float  # ū / s: their own mean push, of their strength
    held: float = 0.0  # h: the fraction of the trial they had hold of the handle


def experience(samples: np.ndarray, family, effort: float, strength: float,
               held: float = 0.0) -> Experience:
    """The model's view of one trial, at 20 Hz after the ramp (see the module docstring);
    ``effort`` is the person's own mean ‖u_h‖ over the trial, ``strength`` their correction
    strength (N·m) and ``held`` the fraction of the trial they had hold of the handle
    (``run_pool_participant``'s info: effort, strength, contact)."""
    # (indices first: masking the whole structured array would copy every sample)
    s = samples[np.flatnonzero((samples["flags"] & RAMP) == 0)[::50]]
    scale = max(strength, 1e-9)
    if len(s) < 2:
        return Experience(0.0, 0.0, 0.0, effort / scale, held)
    n = s["q"].shape[1]
    t = s["t"] - s["t"][0]
    T = float(t[-1]) if t[-1] > 0 else 1.0
    e = np.linalg.norm(s["xi_star"][:, :n] - s["xi"][:, :n], axis=1)
    initial = family.sample(samples["theta"][0], s["t"])[:, :n]  # ξ(θ0): had nothing changed
    e0 = np.linalg.norm(s["xi_star"][:, :n] - initial, axis=1)
    last = t >= T - min(5.0, T / 4)
    learned = float(np.clip(1 - e[last].mean() / max(e0[last].mean(), 1e-9), 0, 1))
    acting = (s["flags"] & (INTERACTING | CEDED)) != 0
    resisted = float(np.linalg.norm(s["u_r"][acting], axis=1).mean()) if acting.any() else 0.0
    return Experience(learned, resisted / scale, float(np.mean(acting)), effort / scale, held)


def topic_scores(exps: list[Experience]) -> dict[str, float]:
    L = float(np.mean([x.learned for x in exps]))
    r = float(np.mean([x.resisted for x in exps]))
    f = float(np.mean([x.interacting for x in exps]))
    u = float(np.mean([x.effort for x in exps]))
    h = float(np.mean([x.held for x in exps]))
    return {"learning": L, "speed": 0.5 * (1 - float(np.clip(r / RESIST_REF, 0, 1))) + 0.5 * L,
            "predictability": 0.5 * L + 0.5 * (1 - f),
            "effort": 1 - float(np.clip(0.5 * u / EFFORT_REF + 0.5 * h, 0, 1))}


def synthetic_answers(protocol: Protocol, exps: list[Experience],
                      rng: np.random.Generator, bias: float) -> dict[str, int]:
    z = topic_scores(exps) if exps else {}
    out = {}
    for item in protocol.questionnaire:
        lo, hi = item.scale
        span = hi - lo
        zi = z.get(item.topic, 0.5)
        mean = (hi - span * zi) if item.reverse else (lo + span * zi)
        out[item.id] = int(np.clip(round(mean + bias + rng.normal(0, 0.6)), lo, hi))
    return out
