"""The paper's objective measures of one trial (Section 7.2), from its recorded samples.

Every function takes the structured sample array of ``hardware.control.samples.sample_dtype(n, m)``
(fields t, q, qd, u_h, u_r, xi, xi_star, theta, flags, late) as the store returns it. The cost
(Eqs. 2-3) has its own module, ``analysis.cost``.
"""

from __future__ import annotations

import math

import numpy as np

from analysis.cost import require_samples, total_cost
from analysis.smoothness import sparc
from hardware.control.samples import CEDED
from lqrl.trajectories import Trajectory

#: the per-trial measures, in the order of trials.csv
MEASURES = ("cost", "interaction_time", "smoothness", "final_parameter_error")


def _norm(a: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row."""
    a = np.ascontiguousarray(a)
    return np.sqrt(np.einsum("ni,ni->n", a, a))


def _durations(t: np.ndarray) -> np.ndarray:
    """The time each sample stands for: the step to the next sample (the last gets the median)."""
    dt = np.diff(t)
    return np.append(dt, np.median(dt))


def interaction_time(samples: np.ndarray, threshold: float) -> float:
    """How long the participant interacted (Section 7.5's interaction time).

    Parameters
    ----------
    samples : ndarray of ``hardware.control.samples.sample_dtype``, shape (N,)
        One trial's samples: t (s), u_h (N·m), flags.
    threshold : float
        The torque ‖u_h‖ above which a tick counts as interacting, N·m (the protocol's).

    Returns
    -------
    float
        Time, s, during which ‖u_h‖ exceeded ``threshold`` or the strategy had ceded the
        robot to them (``CEDED``: Share with its gains off after a push, when the motors are
        idle and the current sense measures no torque of theirs).
    """
    require_samples(samples)
    above = (_norm(samples["u_h"]) > threshold) | ((samples["flags"] & CEDED) != 0)
    return float(_durations(samples["t"])[above].sum())


def speed(samples: np.ndarray) -> np.ndarray:
    """The robot's joint-space speed ‖q̇‖ (rad/s) per sample."""
    return _norm(samples["qd"])


def sample_rate(samples: np.ndarray) -> float:
    """The recording rate (Hz) from the median sample interval."""
    require_samples(samples)
    dt = float(np.median(np.diff(samples["t"])))
    if not dt > 0:
        raise ValueError("sample times do not increase")
    return 1.0 / dt


def smoothness(samples: np.ndarray) -> float:
    """SPARC of the robot's speed profile over the trial (Section 7.2; more negative = jerkier)."""
    return sparc(speed(samples), sample_rate(samples))


def final_theta(samples: np.ndarray) -> np.ndarray:
    """θ at the end of the trial."""
    require_samples(samples, need=1)
    return np.array(samples["theta"][-1], dtype=float)


def final_parameter_error(samples: np.ndarray, theta_star) -> float:
    """‖θ_final − θ*‖ (Euclidean, in the family's mixed units)."""
    return float(np.linalg.norm(final_theta(samples) - np.asarray(theta_star, dtype=float)))


def learned_trajectory(family: Trajectory, samples: np.ndarray, times) -> np.ndarray:
    """The trajectory the robot ends the trial with, ξ(θ_final, t) at ``times``: shape (T, 2n).

    For a strategy that does not learn θ (Share, Deform) this is the initial trajectory.
    """
    return family.sample(final_theta(samples), np.asarray(times, dtype=float))


def trial_measures(samples: np.ndarray, *, Q, R, threshold: float, theta_star) -> dict:
    """All per-trial measures of ``MEASURES`` as a dict of floats."""
    return {
        "cost": total_cost(samples, Q, R),
        "interaction_time": interaction_time(samples, threshold),
        "smoothness": smoothness(samples),
        "final_parameter_error": final_parameter_error(samples, theta_star),
    }


def period(family: Trajectory, theta) -> float:
    """One period of a periodic family at θ (for plotting), 2π/rate; NaN without a rate."""
    if family.rate_index is None:
        return math.nan
    rate = abs(float(np.asarray(theta, dtype=float)[family.rate_index]))
    return 2 * math.pi / rate if rate > 0 else math.nan


def corrections(samples: np.ndarray, threshold: float) -> int:
    """How many separate corrections: onsets of ‖u_h‖ > ``threshold`` (N·m) (Section 6.3)."""
    require_samples(samples, need=1)
    above = np.linalg.norm(samples["u_h"], axis=1) > threshold
    return int(above[0]) + int(np.count_nonzero(above[1:] & ~above[:-1]))


def human_effort(samples: np.ndarray) -> float:
    """The person's effort ∫‖u_h‖ dt (N·m·s) over the trial (Section 6.1)."""
    require_samples(samples)
    return float(np.trapezoid(np.linalg.norm(samples["u_h"], axis=1), samples["t"]))
