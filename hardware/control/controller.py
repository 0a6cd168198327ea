"""THE controller tick: one piece of code for the OpenWrist, its twin, the Section 6 simulations
and the simulated studies (docs/design.md §3).

Every tick:  (simulations: advance the world over the dt since the last tick) → read robot →
safety check → human torque u_h (the robot's measurement, through the estimator if any) →
strategy.step → gravity compensation → safety clamp → write torque → record. The supervisor is
attached to every run, paced or not (docs/design.md §3: a simulated session is a session).

``Controller.run`` ticks unpaced, in-process (simulations, tests); ``hardware.realtime.loop`` paces
the same ``tick`` at 1 kHz in its own process. ``python_tick`` is the tick of record, in Python;
``tick`` runs its compiled twin (``hardware.control.compiled_tick``: the same samples bit for
bit) wherever that knows the robot, the person, the estimator and the strategy, else it.
"""

from __future__ import annotations

import math

import numpy as np

from hardware.control import compiled_tick
from hardware.control.samples import (
    CEDED,
    RAMP,
    SAFE,
    SATURATED,
    from_rows,
    record,
    row_width,
    sample_dtype,
)
from hardware.control.trial import TrialSpec, build_family, build_strategy
from hardware.robots.robot import Robot, RobotState
from hardware.safety.supervisor import Supervisor
from lqrl.errors import InputError
from lqrl.strategies import Strategy
from lqrl.strategies.base import Ceding
from lqrl.trajectories import Trajectory
from person.models import Participant


class Controller:
    """Runs a strategy on a robot, one tick at a time, and records a sample per tick.

    robot: any ``Robot``; simulated ones also take the participant's torque
        (``apply_external_torque``) and move on ``advance(dt)``.
    strategy: a fresh ``Strategy`` (reset to t = 0 by ``start``).
    correct, theta_star: the correct trajectory ξ(θ*, t), shown to the participant and recorded.
    participant: a simulated person; its torque is applied to the robot as an external torque
        from the end of the ramp on (during the ramp the person waits).
    estimator: turns the robot's raw ``Reading.tau_h`` into u_h (``update(raw) -> u_h``);
        default: the robot's own (``robot.make_estimator()``, e.g. current sense on the
        OpenWrist), None where tau_h already is the human torque.
    supervisor: the safety layer below the strategy (``hardware.safety.supervisor.Supervisor``). By
        default every run has one: ``Supervisor(robot)``, on the robot's limits, without a
        clock (an unpaced run has no wall time to stall on and no app to beat its heart: those
        checks are off), with the torque clamps, the soft joint limits, the velocity limit and
        the reading checks of a real session. ``safety=False`` runs without (tests of the
        bare tick only).
    ramp: start-up ramp (s): the strategy's torque is scaled by t/ramp, it sees u_h = 0 (no
        learning, no interaction) and the RAMP flag is set.
    interaction_threshold: ‖u_h‖ (N·m) above which the tick counts as interaction.

    The strategy sees the human torque the robot measured. On a simulated robot that is the
    participant's torque of the previous tick (a sensor samples what acted over the last step).
    """

    def __init__(
        self,
        robot: Robot,
        strategy: Strategy,
        *,
        correct: Trajectory,
        theta_star,
        participant: Participant | None = None,
        estimator=None,
        supervisor: Supervisor | None = None,
        safety: bool = True,
        ramp: float = 0.0,
        interaction_threshold: float = 0.01,
        dt: float = 1e-3,
    ):
        if not dt > 0:
            raise InputError(f"controller period dt must be > 0 s, got {dt}")
        if ramp < 0:
            raise InputError(f"ramp must be >= 0 s, got {ramp}")
        n = robot.n_joints
        if strategy.family.n_joints != n or correct.n_joints != n:
            raise InputError(
                f"the robot has {n} joints but the strategy's trajectory has "
                f"{strategy.family.n_joints} and the correct one {correct.n_joints}"
            )
        self.theta_star = np.array(theta_star, dtype=float)
        if self.theta_star.shape != (correct.n_params,):
            raise InputError(
                f"theta_star has {self.theta_star.size} values, the correct trajectory's family "
                f"needs {correct.n_params}"
            )
        self.robot = robot
        self.strategy = strategy
        self.correct = correct
        self.participant = participant
        self.estimator = estimator if estimator is not None else robot.make_estimator()
        if supervisor is None and safety:
            supervisor = Supervisor(robot)
        self.supervisor = supervisor
        self.ramp = float(ramp)
        self._push = float(interaction_threshold) ** 2  # ‖u_h‖² that counts as interaction
        # a strategy that cedes the robot to the person declares it (``Ceding``, e.g. Share):
        # the ticks it has ceded are CEDED
        self._ceding: Ceding | None = strategy if strategy.cedes else None
        self.dt = float(dt)
        self.n = n
        self.m = strategy.family.n_params
        self.dtype = sample_dtype(n, self.m)
        self.width = row_width(n, self.m)
        self.row = np.zeros(self.width)  # the last tick's record, as a flat row
        self.reading = None  # the last tick's reading (compiled ticks: after ``sync``)
        self._zeros = np.zeros(n)
        #: the compiled tick (``compiled_tick.CompiledTick``), False where it cannot run this
        #: controller's ticks, None until the first tick decides
        self._compiled = None
        self.start()

    def start(self) -> None:
        """Begin a trial at t = 0: strategy, participant and estimator start afresh."""
        self.strategy.reset(0.0)
        if self.participant is not None:
            self.participant.reset()
        if self.estimator is not None:
            self.estimator.reset()
        if self.supervisor is not None:
            self.supervisor.restart()
        s = self.strategy
        self.xi = s.family.state(s.theta, s.tau)  # what the participant sees before tick 0
        #: True until the first tick: that tick reads the robot as it is, later ones first let a
        #: simulated world move over their dt (set False to continue another controller's run)
        self.fresh = True
        if self._compiled:  # it takes the fresh state at its next tick
            self._compiled.loaded = False

    def tick(self, t: float, dt: float | None = None, out=None, xi_star=None):
        """One control tick at trial time t (s); dt (default: the nominal period) is the time
        since the previous tick, over which a simulated robot moves before it is read.

        Writes the tick's record as a flat row (``hardware.control.samples.row_slices``) into
        ``out`` or ``self.row`` and returns it; ``sample`` gives it as a structured record.
        xi_star: ξ(θ*, t) when the caller has it already (``run`` samples a whole trial at
        once); else it is evaluated here.

        The compiled tick (``compiled_tick.CompiledTick``) runs it where ``live_for`` accepts
        this controller at its first tick, else ``python_tick``; the compiled tick keeps the
        strategy's θ, ξ and the last reading in its arrays until ``sync``. A twin given a
        reading fault hook later goes on in Python.
        """
        compiled = self._compiled
        if compiled is None:
            compiled = self._compiled = (compiled_tick.CompiledTick(self)
                                         if compiled_tick.live_for(self) else False)
        if compiled and getattr(self.robot, "reading_fault", None) is not None:
            self.sync()  # a fault hook is the Python tick's: hand the state over for good
            compiled = self._compiled = False
        if not compiled:
            return self.python_tick(t, dt, out, xi_star)
        row = self.row if out is None else out
        if xi_star is None:
            xi_star = self.correct.state(self.theta_star, t)
        compiled.tick(t, self.dt if dt is None else dt, row, xi_star)
        return row

    @property
    def ticks_compiled(self) -> bool:
        """Whether its ticks so far ran the compiled tick (False before the first)."""
        return bool(self._compiled)

    def sync(self) -> None:
        """Hand what the compiled tick holds back to the objects (the strategy's θ and clock,
        ξ, the last reading, the person's effort): before Python reads them after compiled
        ticks (a no-op after Python ticks)."""
        if self._compiled:
            self._compiled.store()

    def python_tick(self, t: float, dt: float | None = None, out=None, xi_star=None):
        """``tick`` in Python: the tick of record (see the module docstring), which the compiled
        tick is tested equal to."""
        dt = self.dt if dt is None else dt
        robot, sup = self.robot, self.supervisor
        row = self.row if out is None else out
        if self.fresh:
            self.fresh = False
        else:
            robot.advance(dt)
        r = self.reading = robot.read()
        x = r.x
        flags = 0
        push = math.inf  # ‖u_h‖² above which the tick counts as interaction (none if not ok)
        ok = True if sup is None else sup.check(t, r)
        ramping = t < self.ramp
        if xi_star is None:
            xi_star = self.correct.state(self.theta_star, t)

        pushed = None
        if self.participant is not None:
            if ok and not ramping:
                pushed = self.participant.torque(t, x, self.xi, xi_star)
            else:
                pushed = self._zeros
            robot.apply_external_torque(pushed)

        raw = r.tau_h if r.tau_h is not None else pushed
        if raw is None or not ok:
            u_h = self._zeros
        else:
            u_h = raw if self.estimator is None else self.estimator.update(raw)

        if ok:
            gravity = robot.gravity(r.q)
            if ramping:
                u_r, xi = self.strategy.step(t, x, self._zeros, dt)
                u_r = u_r * (t / self.ramp)
                flags |= RAMP
            else:
                u_r, xi = self.strategy.step(t, x, u_h, dt)
                push = self._push
                if self._ceding is not None and self._ceding.interacting:
                    flags |= CEDED
            self.xi = xi
            tau = u_r + gravity
            if sup is not None:
                tau, saturated = sup.limit(t, r, tau)
                if saturated:
                    flags |= SATURATED
                if sup.safe:  # limit() tripped it this tick
                    tau = sup.safe_torque(r)
                    gravity = self._zeros
        else:
            gravity = self._zeros
            tau = sup.safe_torque(r)
        if sup is not None and sup.safe:
            flags |= SAFE

        robot.write(tau)

        record(row, t, x, u_h, tau, gravity, self.xi, xi_star, self.strategy.theta, flags, push)
        return row

    @property
    def sample(self):
        """The last tick's record as a ``sample_dtype`` record."""
        return from_rows(self.row, self.n, self.m)[0]

    def run(self, duration: float) -> np.ndarray:
        """Tick unpaced from t = 0 for ``duration`` s; the structured samples, one per tick.

        Where ``hardware.control.compiled_tick.compiled_for`` accepts this controller the trial runs
        as one compiled loop of the same tick (``CompiledTick.run``, tested equal to
        ``python_tick`` sample for sample); else ``tick`` runs here, once per tick."""
        if not duration > 0:
            raise InputError(f"trial duration must be > 0 s, got {duration}")
        steps = int(round(duration / self.dt))
        if compiled_tick.compiled_for(self):  # the same ticks, in one compiled loop
            return from_rows(compiled_tick.CompiledTick(self, steps).run(), self.n, self.m)
        rows = np.zeros((steps, self.width))
        dt = self.dt
        xi_star = self.correct.sample(self.theta_star, np.arange(steps) * dt)  # at each k·dt
        for k in range(steps):
            self.tick(k * dt, dt, rows[k], xi_star[k])
        self.sync()
        return from_rows(rows, self.n, self.m)


def run_trial(robot: Robot, spec: TrialSpec, participant: Participant | None = None, **kw):
    """Run one trial of ``spec`` unpaced on ``robot`` (enabled if it is not) and return its
    samples. Keyword arguments go to ``Controller`` (estimator, supervisor, ...)."""
    strategy = build_strategy(spec)
    kw.setdefault("ramp", spec.ramp)
    kw.setdefault("interaction_threshold", spec.interaction_threshold)
    kw.setdefault("dt", spec.dt)
    controller = Controller(
        robot, strategy, correct=build_family(spec), theta_star=spec.theta_star,
        participant=participant, **kw,
    )
    if robot.state is not RobotState.ENABLED:
        robot.enable()
    return controller.run(spec.duration)
