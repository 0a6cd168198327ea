"""The interface every interaction strategy implements (``Strategy``), and ``Ceding``, what a
strategy that cedes the robot to the person adds."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Literal, NamedTuple, Protocol

import numpy as np

from lqrl import _compiled
from lqrl.errors import InputError
from lqrl.layouts import PARAMETER, RULE, SHARE, STEP_CLOCKS, InputProblem
from lqrl.trajectories import Lookahead, Trajectory, WristFamily


def input_problem(x, u_h, n: int) -> InputProblem:
    """Whether x is a state of 2n values and u_h a torque of n, all finite. Every tick checks
    its inputs before it changes anything."""
    if x.shape != (2 * n,) or u_h.shape != (n,):
        return InputProblem.WRONG_SIZE
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u_h))):
        return InputProblem.NOT_FINITE
    return InputProblem.NONE


class Ceding(Protocol):
    """A strategy that cedes the robot to the person (Share, Section 6.2): it declares
    ``cedes = True`` and says, after each step, whether the person has the robot now."""

    cedes: ClassVar[Literal[True]]

    @property
    def interacting(self) -> bool:
        """The gains are ceded (zero) after the last step: the person interacts."""
        ...


#: each equation of this module and its compiled kernel
KERNELS = {input_problem: _compiled.input_problem}


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a).view()
    a.setflags(write=False)
    return a


class KernelState(NamedTuple):
    """What ``lqrl._compiled.strategy_step`` needs of one strategy (``Strategy.kernel_state``):
    its kernel (``kind``) and its state as arrays. θ and ``clocks`` (``STEP_CLOCKS``) are
    copies the kernel moves on, handed back by ``Strategy.load_kernel_state``; ``share`` and
    ``buffer`` are the strategy's own arrays (moved in place). Arrays a kernel does not use are
    placeholders of the same type, so one compiled loop serves every kind."""

    kind: int
    theta: np.ndarray
    clocks: np.ndarray
    params: np.ndarray
    rule: np.ndarray
    share: np.ndarray
    buffer: np.ndarray
    H: np.ndarray
    mu: float
    step_dt: float
    theta0: np.ndarray

    @classmethod
    def of(cls, strategy: Strategy, kind: int, **arrays) -> KernelState:
        clocks = np.zeros(len(STEP_CLOCKS.names))
        clocks[0] = strategy.tau
        parts = {"params": np.zeros(strategy.family.n_params, PARAMETER),
                 "rule": np.zeros(1, RULE), "share": np.zeros(1, SHARE),
                 "buffer": np.zeros((1, 1)), "H": np.zeros(1), "mu": 0.0, "step_dt": 0.0} | arrays
        for name in ("params", "rule", "H"):
            parts[name] = _frozen(parts[name])
        return cls(int(kind), strategy.theta.copy(), clocks, theta0=strategy.theta0.copy(),
                   **parts)


class Strategy(ABC):
    """A controller that tracks a desired trajectory and reacts to the human torque u_h.

    ``step(t, x, u_h, dt)`` takes the time, the state x = [q; q̇] and the human torque, and returns
    the robot torque u_r (for the gravity-compensated robot, Eq. 1) and the desired state it
    tracked. ``theta`` is the current trajectory estimate. The strategy keeps its own trajectory
    clock τ, advanced by dt each step (and rescaled when a timing parameter changes).
    """

    name: str = "strategy"
    #: False for a strategy whose step can block for longer than a control period (Replan's
    #: re-solve): it is for simulations only, never for the robot's 1 kHz loop
    realtime: bool = True
    #: True for a strategy that cedes the robot to the person while they interact: it is then
    #: ``Ceding`` (its ``interacting`` says when; the controller marks those ticks CEDED)
    cedes: ClassVar[bool] = False

    def __init__(self, family: Trajectory, theta0, gain: np.ndarray):
        self.family = family
        self.theta0 = np.array(theta0, dtype=float)
        if self.theta0.shape != (family.n_params,):
            raise InputError(
                f"{self.name}: theta0 has {self.theta0.size} values, the trajectory family "
                f"needs {family.n_params}"
            )
        self.gain = np.asarray(gain, dtype=float)
        n = family.n_joints
        if self.gain.shape != (n, 2 * n):
            raise InputError(f"{self.name}: gain must be {n}x{2 * n}, got {self.gain.shape}")
        self.reset()

    def reset(self, t0: float = 0.0) -> None:
        """Start a new trial at time t0 with θ = θ0."""
        self.theta = self.theta0.copy()
        self.tau = t0
        self._path = None  # ξ(θ0) sampled ahead (``_fixed_state``), from the first step's dt

    @abstractmethod
    def step(self, t: float, x: np.ndarray, u_h: np.ndarray, dt: float):
        """One control tick.

        Parameters
        ----------
        t : float
            The trial's time, s.
        x : ndarray, shape (2n,)
            The robot's state [q; q̇], rad and rad/s.
        u_h : ndarray, shape (n,)
            The human torque, N·m (as measured: the estimator's, or a torque sensor's).
        dt : float
            The control period, s.

        Returns
        -------
        u_r : ndarray, shape (n,)
            The robot torque, N·m (for the gravity-compensated robot, Eq. 1).
        xi : ndarray, shape (2n,)
            The desired state the strategy tracked this tick.
        """

    def kernel_state(self) -> KernelState | None:
        """This strategy's kernel and state for a compiled loop
        (``hardware.control.compiled_tick``),
        or None: it has no kernel, the loop runs its ``step`` in Python."""
        return None

    def load_kernel_state(self, ks: KernelState) -> None:
        """Take back what a compiled loop moved on: θ and the trajectory clock τ."""
        self.theta = ks.theta.copy()
        self.tau = float(ks.clocks[0])
        self._path = None  # ξ(θ0) is sampled afresh from τ (the same numbers)

    def _on_wrist(self) -> bool:
        """Whether the compiled kernels know this strategy's family (the wrist family's ξ)."""
        return type(self.family) is WristFamily

    def trajectory(self, times) -> np.ndarray:
        """The joint positions the strategy would now follow at ``times`` if nobody pushed: its
        learned trajectory ξ(θ) (for Share, Deform and Impedance the initial one)."""
        return self.family.sample(self.theta, times)[:, : self.family.n_joints]

    def _check_inputs(self, x: np.ndarray, u_h: np.ndarray) -> None:
        """x must be the 2n state and u_h the n torques, all finite (``input_problem``)."""
        if _compiled.input_problem(x, u_h, self.family.n_joints):
            self._reject(x, u_h)

    def _reject(self, x: np.ndarray, u_h: np.ndarray):
        """Raise the InputError for inputs that ``input_problem`` refused."""
        n = self.family.n_joints
        if input_problem(np.asarray(x), np.asarray(u_h), n) is InputProblem.WRONG_SIZE:
            raise InputError(f"{self.name}: need a state of {2 * n} and a human torque of {n} "
                             f"values, got {len(x)} and {len(u_h)}")
        raise InputError(f"{self.name}: state or human torque is not finite (NaN or inf)")

    def _fixed_state(self, dt: float) -> np.ndarray:
        """ξ(θ0, τ) now, for a strategy that never changes θ (sampled ahead: ``Lookahead``)."""
        if self._path is None:
            self._path = Lookahead(self.family, self.theta0, self.tau, dt)
        return self._path.at(self.tau)

    def _track(self, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Eq. 12: u_r = −K (x − ξ) (``eq12``'s kernel)."""
        u_r = np.empty(self.gain.shape[0])
        _compiled.eq12(self.gain, xi, x, 1.0, u_r)
        return u_r


#: the strategies' steps and the kernel that runs each of them for a compiled loop (tested equal
#: step for step: tests/hardware/test_hw_compiled_tick.py)
KERNELS[Strategy.step] = _compiled.strategy_step
