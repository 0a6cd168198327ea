"""The learning rule for physical corrections (Eq. 9) with its variants (Section 4.3, 5.2).

θ̇ = α (∂ξ/∂θ)ᵀ [λ1 I; λ2 I] u_h, integrated once per controller tick. For linear regression the
Jacobian is Φ(t) (Eq. 10); for a DMP it is the integrated forcing term times Kᵀ (Eq. 11), which
the DMP family returns as its Jacobian, so this one rule covers every family.

``eq9`` is the equation of record, in NumPy; ``lqrl._compiled.eq9`` is its kernel (``KERNELS``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lqrl import _compiled
from lqrl.errors import InputError
from lqrl.layouts import PARAMETER, RULE
from lqrl.trajectories import Trajectory


def keep_largest(grad: np.ndarray, keep: int) -> np.ndarray:
    """Section 4.3's sparse update: ``grad`` with all but its ``keep`` largest |entries| zeroed
    (0 keeps all). Ties go to the later index, as a stable sort of |grad| orders them."""
    if 0 < keep < grad.size:
        grad = grad.copy()
        grad[np.argsort(np.abs(grad), kind="stable")[: grad.size - keep]] = 0.0
    return grad


def timing_rule(g: float, dg: float, rule: np.void, tau: float) -> tuple[float, float]:
    """The authors' rule for the rate parameter g: instead of Eq. 9's step dg, g moves by a fixed
    step in its sign and stays in [g_lo, g_hi]; the phase g·τ stays continuous, τ ← τ·g/(g + Δg).

    Returns (Δg, τ).
    """
    g_new = g if dg == 0.0 else g + np.copysign(rule["g_step"], dg)
    g_new = min(max(g_new, rule["g_lo"]), rule["g_hi"])
    return g_new - g, (tau * g / g_new if g_new != g else tau)


def eq9(J, u_h, theta, tau, dt, params, rule, out) -> float:
    """Eq. 9, one tick: θ ← θ + dt·θ̇,  θ̇ = α (∂ξ/∂θ)ᵀ [λ1 I; λ2 I] u_h, into ``out``.

    Then the options: only the largest entries (``keep_largest``, Section 4.3), the timing
    rule for the timed parameter (``timing_rule``), the bounds on θ.

    Parameters
    ----------
    J : ndarray, shape (2n, m)
        ∂ξ/∂θ at (θ, τ): n position rows (rad per unit of θ), then n velocity rows.
    u_h : ndarray, shape (n,)
        The human torque, N·m.
    theta : ndarray, shape (m,)
        The trajectory parameters θ now.
    tau : float
        The trajectory clock τ, s.
    dt : float
        The control period, s.
    params : ndarray of ``PARAMETER``, shape (m,)
        Per θ_i: its rate α_i, bounds (±inf where none), whether the timing rule moves it.
    rule : ndarray of ``RULE``, shape (1,)
        λ1, λ2 (Eq. 5's weights), ``sparse`` (how many θ_i one tick may move, 0 = all), the
        timing rule's step and bounds on g.
    out : ndarray, shape (m,)
        Receives θ after the tick.

    Returns
    -------
    float
        The trajectory clock τ, rescaled if the timing rule moved g, s.
    """
    rule = rule[0]
    n = u_h.shape[0]
    grad = rule["lambda1"] * (u_h @ J[:n]) + rule["lambda2"] * (u_h @ J[n:])
    step = params["alpha"] * keep_largest(grad, int(rule["sparse"])) * dt
    for r in np.flatnonzero(params["timed"]):
        step[r], tau = timing_rule(theta[r], step[r], rule, tau)
    out[:] = np.clip(theta + step, params["lower"], params["upper"])
    return tau


#: each equation of this module and its compiled kernel
KERNELS = {eq9: _compiled.eq9}


def _read_only(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class TimingRule:
    """How the rate parameter g is learned (the authors' study program; ``timing_rule``).

    g moves by ``step`` per tick in the sign of its Eq. 9 update and stays in ``bounds``; the
    phase g·τ is kept continuous by rescaling the trajectory clock τ ← τ·g/(g + Δg).
    """

    step: float = 0.002
    bounds: tuple[float, float] = (0.1, 2.0)


@dataclass(frozen=True, eq=False)
class LearningRule:
    """Eq. 9, discretised as θ ← θ + dt·θ̇, with the options of Section 4.3 and bounds on θ.

    alpha: scalar or one rate per parameter (0 freezes a parameter).
    lambda1, lambda2: the observation model's weights on position and velocity error (Eq. 5).
    sparse: if set, update only that many parameters per tick, those with the largest normalised
        |θ̇_i| (normalised by α_i, i.e. ranked by the size of the gradient itself).
    lower, upper: bounds on θ (Section 5.2 needs θ bounded); None means unbounded.
    timing: the rule for the family's rate parameter, or None to learn it by Eq. 9 like the rest.

    Frozen: alpha, lower and upper are kept as read-only arrays, and ``options`` (the ``RULE``
    record ``eq9`` reads) is built here, once.
    """

    alpha: float | np.ndarray = 1.0
    lambda1: float = 1.0
    lambda2: float = 0.0
    sparse: int | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    timing: TimingRule | None = None
    options: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        if self.lambda1 < 0 or self.lambda2 < 0:
            raise InputError("learning rule: lambda1 and lambda2 must be >= 0")
        if self.sparse is not None and self.sparse < 1:
            raise InputError("learning rule: sparse must be a positive number of parameters")
        alpha = _read_only(self.alpha)
        if np.any(alpha < 0):
            raise InputError("learning rule: alpha must be >= 0 for every parameter")
        bounds = [_read_only(np.inf * sign if b is None else b)
                  for b, sign in ((self.lower, -1.0), (self.upper, 1.0))]
        timing = self.timing or TimingRule(step=0.0, bounds=(0.0, 0.0))
        options = np.array([(self.lambda1, self.lambda2, self.sparse or 0, timing.step,
                             *timing.bounds)], dtype=RULE)
        options.setflags(write=False)
        for name, value in zip(("alpha", "lower", "upper", "options"), (alpha, *bounds, options),
                               strict=True):
            object.__setattr__(self, name, value)

    def _per_parameter(self, name: str, n_params: int) -> np.ndarray:
        value = getattr(self, name)
        if value.ndim > 1 or value.size not in (1, n_params):
            raise InputError(f"learning rule: {name} has {value.size} values, the trajectory "
                             f"family has {n_params} parameters")
        return np.broadcast_to(value.reshape(-1), (n_params,))

    def rates(self, n_params: int) -> np.ndarray:
        """α as a vector of length ``n_params``."""
        return self._per_parameter("alpha", n_params).copy()

    def parameters(self, family: Trajectory) -> np.ndarray:
        """``eq9``'s ``PARAMETER`` array for ``family`` (read-only): α_i, bounds, and ``timed``
        for the family's rate parameter when this rule has a timing rule."""
        params = np.zeros(family.n_params, dtype=PARAMETER)
        for name in ("alpha", "lower", "upper"):
            params[name] = self._per_parameter(name, family.n_params)
        if self.timing is not None and family.rate_index is not None:
            params["timed"][family.rate_index] = True
        params.setflags(write=False)
        return params

    def update(
        self, family: Trajectory, theta: np.ndarray, tau: float, u_h: np.ndarray, dt: float,
    ) -> tuple[np.ndarray, float]:
        """One tick of learning (``eq9`` at the family's Jacobian): the new θ and clock τ."""
        theta = np.asarray(theta, dtype=float)
        new = np.empty(family.n_params)
        tau = eq9(family.jacobian(theta, tau), np.asarray(u_h, dtype=float), theta, float(tau),
                  float(dt), self.parameters(family), self.options, new)
        return new, tau


def normalised_rates(family: Trajectory, theta, times, gain: float = 1.0) -> np.ndarray:
    """Per-parameter rates α_i = gain / max_t ‖∂q/∂θ_i(t)‖² over ``times`` for Eq. 9.

    A diagonal scaling for families whose parameters have very different Jacobians (DMP
    weights, the spurious t term): with a person of stiffness k_p (N·m/rad) pushing by the
    position error, each parameter's error decays no faster than e^(−gain·k_p·t), and one
    tick of Eq. 9 is stable while dt·gain·k_p < 2.
    """
    n = family.n_joints
    theta = np.asarray(theta, dtype=float)
    peak = np.max(
        [np.sum(family.jacobian(theta, float(t))[:n] ** 2, axis=0) for t in np.asarray(times)],
        axis=0,
    )
    return gain / np.maximum(peak, 1e-12)
