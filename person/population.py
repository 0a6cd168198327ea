"""The population of simulated people: ``Traits`` (one person's characteristics) and
``POPULATION`` (each trait's median, spread between people and source), and ``population``,
the same with some traits changed for a sensitivity analysis. Every number carries its source
or its reason; what was calibrated to the paper is said to be calibrated (see
docs/notes/person-model-log.md for how the model was made).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lqrl.errors import InputError


@dataclass(frozen=True)
class Traits:
    """One simulated person's individual characteristics (SI units, per joint where arrays).

    delay: reaction delay (s) of the decisions to take hold and to let go: they decide on the
        error they saw ``delay`` s ago. The push itself aims at the displayed target now (a
        slow, predictable, displayed target is tracked without lag).
    predict: how far ahead (s) they extrapolate the error they see, from the target's and the
        robot's motion: they judge and push on e_p + predict·e_v (e = ξ* − x), the error they
        expect by the time they act. 0 judges position alone.
    kp, kv: how hard they push per rad of position error towards the displayed correct
        point, and per rad/s: towards its velocity (voluntary) and against the handle's (the
        hand's viscosity).
    strength: the most torque they apply at each joint in a correction (N·m).
    engage, release: they take hold once the error they expect (``predict``) exceeds
        ``engage`` (rad) and let go once it falls below ``release`` (hysteresis, release <
        engage).
    hold: the longest one correction lasts (s) before they let go and look again.
    pause: the shortest time (s) between letting go and taking hold again.
    muscle: time constant (s) of the first-order lag between intent and torque.
    noise, noise_rel: motor noise, σ = noise + noise_rel·|u| (N·m), low-passed with ``muscle``.
    """

    delay: float
    kp: np.ndarray
    kv: np.ndarray
    strength: np.ndarray
    engage: float
    release: float
    hold: float
    pause: float
    muscle: float
    noise: float
    noise_rel: float
    predict: float = 0.0

    @classmethod
    def sample(cls, seed: int, pop: dict | None = None) -> Traits:
        """A person from the population ``pop`` (default ``POPULATION``, which gives each
        median, spread and source; ``population`` makes a changed one): log-normal spreads
        around the median, the delay normal. The draws come in a fixed order, so a changed
        population holds the same people with the changed traits moved."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7EA175]))
        pop = POPULATION if pop is None else pop

        def draw(name, size=None):
            median, sigma, _ = pop[name]
            return np.asarray(median, dtype=float) * rng.lognormal(0.0, sigma, size)

        vigour = draw("kp")  # an overall vigour, then per joint (σ 0.15 across joints and
        kp = vigour * rng.lognormal(0.0, 0.15, 3)  # 0.1 for strength: assumptions)
        release = float(draw("release"))
        delay_mean, delay_sd, _ = pop["delay"]
        delay = float(np.clip(rng.normal(delay_mean, delay_sd), 0.15, 0.30))
        return cls(
            delay=delay,
            kp=kp,
            kv=kp * float(draw("kv_over_kp")),
            strength=draw("strength") * rng.lognormal(0.0, 0.1, 3),
            engage=release * float(draw("engage_over_release")),
            release=release,
            hold=float(draw("hold")),
            pause=float(draw("pause")),
            muscle=float(draw("muscle")),
            noise=float(draw("noise")),
            noise_rel=float(draw("noise_rel")),
            predict=delay * float(draw("predict_over_delay")),
        )


#: The population of simulated people: trait → (median, log-normal σ between people, source).
#: ``delay`` is normal: (mean, standard deviation, source), clipped to [0.15, 0.30] s. The
#: between-person σ of 0.2-0.3 (a coefficient of variation of ~20-30 %) is an assumption of the
#: usual size of individual differences in these quantities, not a measured value.
#: Calibrated to the paper's study (Section 7.5) are ``kp`` and ``engage_over_release``, and
#: only those: the rest are set from the literature or the task, independently of the results.
POPULATION: dict[str, tuple[float | tuple, float, str]] = {
    "delay": (0.20, 0.025, "simple visual reaction time ~0.2 s (Luce 1986, Response Times; "
              "Welford 1980): the decision to take hold or let go"),
    "kp": (15.0, 0.3, "CALIBRATED (pilots of 4-6 people on seeds 0-1; 6, 10, 15, 25 tried): "
           "15 N·m/rad, above the wrist's measured stiffness (passive FE ~1-2 N·m/rad, several "
           "times that with co-contraction: Formica et al. 2012, J Neurophysiol; Milner & "
           "Cloutier 1998): a correction is a voluntary push, not only the limb's impedance; "
           "2-3 times the robot's own Kp (5-6.25)"),
    "kv_over_kp": (0.1, 0.2, "damping/stiffness of the limb ~0.05-0.15 s (Perreault et al. "
                   "2004, J Neurophysiol; Milner & Cloutier 1998), set before any result; "
                   "times kp (a voluntary push gain) it is ~1.5 N·m·s/rad, acting at once, far "
                   "above the wrist's own viscosity (found negligible in 'Identification of a "
                   "wrist movement model'), so it stands for the hand going along with the "
                   "target's motion while holding, kv (ξ*_v − q̇), as much as for the limb. "
                   "LOAD-BEARING: at the wrist's own scale (0.0055, ~0.08 N·m·s/rad) more people "
                   "lose Task 3's phase and LQR+L's Task 3 cost rises above Share's (README)"),
    "strength": (2.0, 0.25, "~15-25 % of maximum voluntary wrist torques (flexion 12, "
                 "extension 7, radial 11, ulnar 9 N·m: Delp, Grierson & Buchanan 1996, "
                 "J Biomech): a correction, not a maximal effort"),
    "predict_over_delay": (1.0, 0.0, "they extrapolate the error over their own reaction "
                           "delay, the time until they can act on it: the human operator's "
                           "predictor that compensates their delay (Kleinman, Baron & Levison "
                           "1970, IEEE Trans Man-Mach Syst; the cerebellar Smith predictor, "
                           "Miall, Weir, Wolpert & Stein 1993, J Motor Behav) and the lead "
                           "operators generate in tracking (McRuer & Jex 1967); one horizon "
                           "per person, no spread of its own"),
    "release": (0.025, 0.25, "they let go at ~1.5°, about the precision of reading a "
                "displayed point at arm's length (an assumption)"),
    "engage_over_release": (2.0, 0.2, "CALIBRATED (2 and 3 tried on seed 1): they take hold "
                            "at ~3° (2 × release)"),
    "hold": (1.0, 0.3, "one correction lasts ≲ 1 s: intermittent control's open-loop intervals "
             "and sub-movements of 0.2-1 s (Gawthrop, Loram, Lakie & Gollee 2011, Biol Cybern; "
             "Loram et al. 2011)"),
    "pause": (0.3, 0.25, "psychological refractory period ~0.3 s between corrections (Welford "
              "1952; Pashler 1994)"),
    "muscle": (0.04, 0.25, "muscle activation/deactivation ~10-50 ms (Zajac 1989, Crit Rev "
               "Biomed Eng)"),
    "noise": (0.01, 0.3, "a floor of force noise ~0.01 N·m (an assumption, below the deadband)"),
    "noise_rel": (0.05, 0.3, "signal-dependent motor noise, σ ∝ force, ~5 % (Harris & Wolpert "
                  "1998, Nature; Jones, Hamilton & Wolpert 2002, J Neurophysiol)"),
}

#: where a changed median still makes a person: (low, high, low itself allowed); others > 0
_MEDIAN_RANGE = {"delay": (0.15, 0.30, True), "predict_over_delay": (0.0, math.inf, True),
                 "engage_over_release": (1.0, math.inf, False)}


def population(changes: dict[str, tuple[float, float]] | None = None) -> dict:
    """``POPULATION`` with some traits' (median, σ) replaced — for ``delay`` (mean, sd) — each
    change's source saying it was changed: the person model's sensitivity analysis
    (``simulate study --person``, ``power --simulate --person``). An unknown trait, a negative
    σ, or a median that makes no person is an InputError: ``delay`` must lie in its clip range
    [0.15, 0.30] s, ``predict_over_delay`` be >= 0 (0: judging position alone),
    ``engage_over_release`` > 1 (they take hold farther out than they let go), the rest > 0."""
    pop = dict(POPULATION)
    for name, (median, sigma) in (changes or {}).items():
        if name not in POPULATION:
            raise InputError(f"person: no trait {name!r}; one of {', '.join(POPULATION)}")
        low, high, low_ok = _MEDIAN_RANGE.get(name, (0.0, math.inf, False))
        inside = (median >= low if low_ok else median > low) and median <= high
        if not (math.isfinite(median) and math.isfinite(sigma) and inside and sigma >= 0):
            needs = f"in [{low:g}, {high:g}]" if high < math.inf else (
                f"{'>=' if low_ok else '>'} {low:g}")
            raise InputError(f"person: {name} needs a median {needs} and a spread >= 0, got "
                             f"{median:g},{sigma:g}")
        pop[name] = (float(median), float(sigma), f"CHANGED for this run (the model's: "
                     f"{POPULATION[name][0]}, σ {POPULATION[name][1]})")
    return pop
