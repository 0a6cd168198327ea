"""The simulated OpenWrist: the wrist's rigid-body model (``hardware.robots.wrist_model``) with the
robot's motors, friction, hard stops and encoders.

    (M(q) + Jm/η²) q̈ + c(q, q̇) = τ_m + τ_ext + τ_g(q) − b q̇ − F_k tanh(10 q̇) + τ_stop(q, q̇)

- M, c, τ_g: ``hardware.robots.wrist_model`` (``model=``: the OpenWrist's by default, or a lab's
  ``WristModel`` or the path of its TOML file). ``gravity(q)`` = −τ_g(q) is the compensation
  the controller adds.
- viscous b and Coulomb F_k·tanh(10 q̇) friction (docs/design.md §4's values, from mahilab/OpenWrist
  ``OwParameters.hpp``; ``friction_scale=0.5`` gives the authors' simulator).
- hard stops at the joint limits: a spring-damper (``hard_stop`` = (N·m/rad, N·m·s/rad); by
  default 200 N·m/rad, stiffer than the authors' simulator's 50 so that a joint driven into
  its stop stays within 1.5° of it (tested), and their 0.5 N·m·s/rad).
- motors: joint torque = kt·i/η with the current saturated at the peak current and an i²t
  limit (2 s time constant, an assumption) that falls back to the continuous rating once the
  budget is used.
- reading: encoder quantisation (2000 counts per motor revolution → 1.7e-4 rad at PS) and a
  hardware velocity quantised to one count per second.

Integration (``control_period``): ``substeps`` steps per control period (default 1) of a
semi-implicit scheme: the velocity step takes the stiff velocity terms (damping, the tanh
friction's slope, the hard stop) implicitly by one linearisation, the position step the
trapezoid of old and new velocity. M, c and τ_g are evaluated once per period. Against a
tight-tolerance ODE solution of the same model the error is ~0.7 mrad after 2 s of tracking at
1 kHz (~0.2 mrad with 2 substeps, about one encoder count). The twin runs the compiled
``hardware._compiled.advance`` and ``read``, tested equal to ``control_period`` and
``encoder_reading`` here.

``sensor`` chooses what the reading reports as tau_h: "ideal" (the external torque that acted,
as a perfect force sensor would) or "current" (the OpenWrist's own signal: the motors' torque
from current sense, kt·i/η with seeded noise, minus the gravity compensation — estimated into
u_h by ``hardware.control.estimator.HumanTorqueEstimator`` as on the real robot).
"""

from __future__ import annotations

import math

import numpy as np

from hardware._compiled import TWIN_PARAMS, TWIN_READING, TWIN_VARS, gravity_torque
from hardware._compiled import advance as advance_kernel
from hardware._compiled import read as read_kernel
from hardware.robots import owparams as ow
from hardware.robots import wrist_model as wm
from hardware.robots.robot import Reading
from hardware.robots.sim import SimulatedRobot
from lqrl.errors import InputError
from lqrl.layouts import field_slices, flat_layout, named

_W = flat_layout(TWIN_VARS)
_READING_SIZE = flat_layout(TWIN_READING).size
_X, _G, _TAU_H = (field_slices(TWIN_READING)[f] for f in ("x", "g", "tau_h"))
I2T_TIME_CONSTANT = 2.0  # s, an assumption (a typical amplifier's i²t window)


# --- the equations of record ----------------------------------------------------------------


def encoder_reading(res: np.ndarray, w, model: wm.WristModel) -> dict:
    """What the twin's sensors report of its variables ``w`` (a ``TWIN_VARS`` record): q and
    q̇ rounded to whole counts of ``res`` (rad, and rad/s at one count per second), the
    compensation −τ_g at the read q, and the external torque that acted over the last step."""
    res6 = np.concatenate((res, res))
    x = np.floor(w["x"] / res6 + 0.5) * res6
    return {"x": x, "g": -wm.gravity_torque(model, x[:3]), "tau_h": w["acted"].copy()}


def control_period(model: wm.WristModel, p, w, dt: float, nominal_dt: float, substeps: int,
                   i2t_tc: float = I2T_TIME_CONSTANT) -> dict:
    """One control period from the twin's variables ``w`` (a ``TWIN_VARS`` record) with its
    constants ``p`` (``TWIN_PARAMS``): the new variables, as a dict of fields.

    Motors: the command saturated at the peak torque, or at the continuous one once the i²t
    budget is used; the budget low-passes (τ/τ_cont)² with time constant ``i2t_tc``. Then n
    steps of h = dt/n (n = ``substeps``, times ceil(dt/nominal_dt) for a late, long period):

        F = τ_m + τ_ext + τ_g(q0) − c(q0, q̇0) − b v − F_k tanh(10 v) + τ_stop(q, v)
        (M(q0) + h D) a = F,   D = −∂F/∂v = b + 10 F_k (1 − tanh²(10 v)) + ∂τ_stop
        q ← q + h (v + h a / 2),   v ← v + h a

    with τ_stop = k_s (lim − q − h v) − b_s v beyond a limit (its position term taken at the
    step's end), M and the bias evaluated once at the period's start (q0, q̇0).
    """
    lim = np.where(w["i2t"] >= 1.0, p["cont"], p["peak"])
    tau_m = np.clip(w["cmd"], -lim, lim)
    i2t = w["i2t"] + dt / i2t_tc * ((tau_m / p["cont"]) ** 2 - w["i2t"])
    q, v = w["x"][:3].copy(), w["x"][3:].copy()
    M = wm.mass_matrix(model, q)
    d = tau_m + w["ext"] + wm.bias(model, q, v)
    steps = substeps if dt <= nominal_dt * 1.001 else substeps * math.ceil(dt / nominal_dt - 1e-9)
    h = dt / steps
    for _ in range(steps):
        t = np.tanh(10.0 * v)
        F = d - p["b"] * v - p["fk"] * t
        D = p["b"] + p["slope"] * (1.0 - t * t)
        out = (q < p["lo"]) | (q > p["hi"])
        stop = np.where(q < p["lo"], p["lo"], p["hi"])
        F = F + np.where(out, p["k_stop"] * (stop - q - h * v) - p["b_stop"] * v, 0.0)
        D = D + np.where(out, p["b_stop"] + h * p["k_stop"], 0.0)
        a = np.linalg.solve(M + h * np.diag(D), F)
        q = q + h * (v + 0.5 * h * a)
        v = v + h * a
    return {"x": np.concatenate((q, v)), "i2t": i2t, "tau_m": tau_m, "acted": w["ext"].copy(),
            "cmd": w["cmd"].copy(), "ext": w["ext"].copy()}


# --- the robot ------------------------------------------------------------------------------


class OpenWristTwin(SimulatedRobot):
    """The simulated OpenWrist (the module docstring gives the model)."""

    #: s; its time pauses over a shorter stall of the real-time loop (hardware.realtime.process), so
    #: only a loop stopped this long trips it: the project's choice (issue 11), not a physical
    #: limit (a headless browser on 2 cores stalls the loop 10-20 ms)
    stall_limit = 0.250

    def __init__(
        self,
        seed: int = 0,
        dt: float = 1e-3,
        *,
        model: wm.WristModel | str | None = None,
        substeps: int = 1,
        friction_scale: float = 1.0,
        hard_stop: tuple[float, float] = (200.0, 0.5),
        sensor: str = "ideal",
        current_noise: float = 0.01,
        q0=None,
    ):
        self._w = np.zeros(_W.size)  # the twin's variables (``TWIN_VARS``)
        self._vars = named(self._w, TWIN_VARS)
        self._s = self._vars["x"]  # q, q̇ (rad, rad/s)
        super().__init__(3, ow.LIMITS, dt)
        # the command and the external torque the base class keeps live in ``_w`` too
        self.tau_cmd, self.tau_ext = self._vars["cmd"], self._vars["ext"]
        if int(substeps) < 1:
            raise InputError(f"twin substeps must be >= 1, got {substeps}")
        if sensor not in ("ideal", "current"):
            raise InputError(f"twin sensor must be 'ideal' or 'current', got {sensor!r}")
        if friction_scale < 0:
            raise InputError(f"twin friction_scale must be >= 0, got {friction_scale}")
        self.model = wm.WristModel.of(model)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.substeps = int(substeps)
        self.sensor = sensor
        self.current_noise = float(current_noise)  # A, standard deviation of current sense
        self.i2t_time_constant = I2T_TIME_CONSTANT
        # the constants of a period (``TWIN_PARAMS``): the model's, then the robot's
        self._p = np.zeros(flat_layout(TWIN_PARAMS).size)
        p = self.params = named(self._p, TWIN_PARAMS)
        n = self.model.params().size
        self._p[:n] = self.model.params()
        p["b"] = ow.DAMPING * friction_scale
        p["fk"] = ow.FRICTION_KINETIC * friction_scale
        p["slope"] = 10.0 * p["fk"]
        p["lo"], p["hi"] = ow.Q_MIN, ow.Q_MAX
        p["k_stop"], p["b_stop"] = (float(v) for v in hard_stop)
        p["peak"], p["cont"] = ow.TAU_PEAK, ow.TAU_CONT
        p["res"] = ow.RAD_PER_COUNT
        self._read_q = self._read_g = None  # the last reading's q and the compensation there
        self._reading = None  # the reading the last advance left (None: read the state now)
        if q0 is not None:
            self.set_state(q0)

    # -- model -----------------------------------------------------------------------------
    def gravity(self, q) -> np.ndarray:
        """The compensation torque −τ_g(q) that holds the robot still at q (for the last
        reading's q, the one ``read`` computed with it: do not modify it)."""
        if q is self._read_q:
            return self._read_g
        return -np.array(gravity_torque(self._p, float(q[0]), float(q[1]), float(q[2])))

    def passive(self, q, v) -> np.ndarray:
        """Friction, damping and hard-stop torques at (q, q̇): the terms of ``control_period``'s
        F beyond the motors, the person and the rigid body."""
        p, q, v = self.params, np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        f = -p["b"] * v - p["fk"] * np.tanh(10.0 * v)
        stop = np.clip(q, p["lo"], p["hi"])
        return f + np.where(stop != q, p["k_stop"] * (stop - q) - p["b_stop"] * v, 0.0)

    def acceleration(self, q, qd, tau) -> np.ndarray:
        """q̈ of the continuous model for a total applied torque (motor + external): the ODE the
        integrator approximates, everything evaluated at (q, q̇)."""
        b = np.asarray(tau, dtype=float) + wm.bias(self.model, q, qd) + self.passive(q, qd)
        return np.linalg.solve(wm.mass_matrix(self.model, q), b)

    # -- simulation ------------------------------------------------------------------------
    # the state lives in one array that the compiled integrator updates; q and qd are copies
    @property
    def q(self) -> np.ndarray:
        return self._s[:3].copy()

    @q.setter
    def q(self, value) -> None:
        self._s[:3] = value
        self._reading = None

    @property
    def qd(self) -> np.ndarray:
        return self._s[3:].copy()

    @qd.setter
    def qd(self, value) -> None:
        self._s[3:] = value
        self._reading = None

    def set_state(self, q, qd=None) -> None:
        self.q = q
        self.qd = 0.0 if qd is None else qd
        self._vars["i2t"] = 0.0

    def advance(self, dt: float | None = None) -> None:
        dt = self.dt if dt is None else float(dt)
        self._reading = np.empty(_READING_SIZE)
        advance_kernel(self._w, self._p, self._reading, dt, self.dt, self.substeps,
                       self.i2t_time_constant)
        self.t += dt

    @property
    def tau_motor(self) -> np.ndarray:
        """The torque the motors produced over the last step (N·m)."""
        return self._vars["tau_m"].copy()

    def read(self) -> Reading:
        buf = self._reading
        if buf is None:  # nothing advanced since the state was set
            buf = self._reading = np.empty(_READING_SIZE)
            read_kernel(self._w, self._p, buf)
        x, g = buf[_X], buf[_G]
        if self.sensor == "ideal":
            tau_h = buf[_TAU_H]
        else:
            amps = self.tau_motor / ow.TORQUE_PER_AMP + self.rng.normal(0.0, self.current_noise, 3)
            tau_h = amps * ow.TORQUE_PER_AMP - g
        r = Reading.of_state(self.t, x, tau_h)
        self._read_q, self._read_g = r.q, g
        return r if self.reading_fault is None else self.reading_fault(r)

    def make_estimator(self):
        """The current-sense estimator when the twin reports current (else None)."""
        if self.sensor != "current":
            return None
        from hardware.control.estimator import HumanTorqueEstimator

        return HumanTorqueEstimator(dt=self.dt)
