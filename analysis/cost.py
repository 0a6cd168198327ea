"""The paper's cost of a recorded run: the loss of Eq. 3 per sample and its integral, Eq. 2.

    L(t) = ‖x(t) − ξ(θ*, t)‖²_Q + ‖u_r(t)‖²_R                 (Eq. 3)
    J(θ*) = ∫ L(t) dt, from the first sample to the last        (Eq. 2)

with x = [q; q̇] the robot's state, ξ(θ*, t) the correct trajectory's state and u_r the robot's
torque, all as recorded (``hardware.control.samples.sample_dtype``: fields q, qd, xi_star, u_r, t).
The
integral is trapezoidal in the recorded sample times, so a late tick counts for its real length.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_trapezoid


def state(samples: np.ndarray) -> np.ndarray:
    """The robot's state x = [q; q̇] per sample, shape (N, 2n)."""
    return np.concatenate([samples["q"], samples["qd"]], axis=1)


def weighted_square(v: np.ndarray, W: np.ndarray) -> np.ndarray:
    """‖v‖²_W = vᵀ W v for each row v, shape (N,).

    A diagonal W (the protocols' Q and R) takes the elementwise form Σ_i W_ii v_i²: the same
    number without a matrix product per row.
    """
    v = np.ascontiguousarray(v, dtype=float)
    W = np.asarray(W, dtype=float)
    if np.array_equal(W, np.diag(np.diag(W))):
        return np.einsum("ni,ni,i->n", v, v, np.diag(W))
    return np.einsum("ni,ij,nj->n", v, W, v)


def loss(samples: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Eq. 3 per sample: ‖x − ξ(θ*)‖²_Q + ‖u_r‖²_R, shape (N,)."""
    error = state(samples) - samples["xi_star"]
    return weighted_square(error, Q) + weighted_square(samples["u_r"], R)


def total_cost(samples: np.ndarray, Q: np.ndarray, R: np.ndarray) -> float:
    """Eq. 2: J(θ*) = ∫ L dt over the whole run (trapezoidal in the recorded sample times),
    L the loss of Eq. 3 (``loss``).

    Parameters
    ----------
    samples : ndarray of ``hardware.control.samples.sample_dtype``, shape (N,)
        One trial's samples (N ≥ 2): t (s), q (rad), qd (rad/s), xi_star (rad, rad/s), u_r
        (N·m).
    Q : ndarray, shape (2n, 2n)
        The state weight of Eq. 3 (the protocol's ``cost.Q``).
    R : ndarray, shape (n, n)
        The torque weight of Eq. 3 (the protocol's ``cost.R``).

    Returns
    -------
    float
        The trial's cost (rad²·s for the state part, (N·m)²·s for the torque part, each
        weighted).
    """
    require_samples(samples)
    return float(np.trapezoid(loss(samples, Q, R), samples["t"]))


def cumulative_cost(samples: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Eq. 2 up to each sample, ∫_{t0}^{t_k} L dt, shape (N,): 0 at the first sample and
    ``total_cost`` at the last (the same trapezoids)."""
    require_samples(samples)
    return cumulative_trapezoid(loss(samples, Q, R), samples["t"], initial=0.0)


def require_samples(samples: np.ndarray, need: int = 2) -> None:
    """Refuse what is not a recorded run of at least ``need`` samples (ValueError)."""
    if samples.dtype.names is None or "t" not in samples.dtype.names:
        raise ValueError("expected a structured sample array "
                         "(hardware.control.samples.sample_dtype)")
    if samples.shape[0] < need:
        raise ValueError(f"a trial needs at least {need} samples, got {samples.shape[0]}")
