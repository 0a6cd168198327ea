"""The 1 kHz loop of ``serve``, in the child process that
``hardware.realtime.process.ControllerProcess``
starts (docs/design.md §3): it owns the robot and runs
``hardware.control.controller.Controller.tick`` — the
one tick, compiled (``hardware.control.compiled_tick``) — every period.

- timing: hybrid wait in a trial — sleep until ``spin`` s before the deadline, then spin;
  between trials (holding a pose) sleep the whole wait: ticks ~0.1 ms later, a third of the
  CPU of an idle serve (docs/design.md §3); the tick gets the measured dt; a tick starting
  more than half a period late is LATE (a missed deadline) and counted, and when the loop
  falls a whole period behind it re-anchors instead of bursting;
- stalls: a gap between ticks longer than a physical robot allows (``Robot.stall_limit``,
  10 ms) is counted (``stalls``, ``stall_max``) and flags the next sample STALLED; on a
  simulated robot its time pauses over the gap — the twin and the trial clock advance one
  period, so the twin does not move while the loop does not run — and the supervisor trips
  only beyond the robot's own ``stall_limit`` (the twin's is longer; the OpenWrist's 10 ms);
- out: every trial tick's sample row into the shared-memory ring, the live state into the
  status block (``hardware.realtime.status``), each tick's timing (its start, lateness and
  work) into the timing ring;
- in: commands (start, abort, estop, reenable, stop) through a pipe polled once per tick
  (``_readable``); the heartbeat and the drag handle are plain values in the status block;
- a trial's life: start-up ramp (``spec.ramp``), the task, then the end — back to rest along a
  minimum-jerk path (``end="rest"``) or hold where it is (``end="hold"``); an abort or a safety
  trip ends it at once. Between trials the robot holds its pose.

The child ignores SIGINT (the terminal's Ctrl-C is its parent's to handle: the parent stops it
with "stop") and stops by itself when its parent is gone: its end of the command pipe then
reads end-of-file, seen on the first tick after the parent died (also if the parent died
during the child's start-up, before the loop ran), and, once a second, its parent process
(serve, or the fork server it was forked from, which ends with serve) is checked to be the one
it started under.
"""

from __future__ import annotations

import gc
import math
import os
import select
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from hardware.control.samples import LATE, STALLED, row_slices, row_width
from hardware.control.trial import build_family
from hardware.realtime.ring import Ring
from hardware.realtime.status import (
    N_JOINTS,
    N_PARAMS,
    TIMING,
    TIMING_CAPACITY,
    FaultKind,
    Life,
    Priority,
    State,
    Status,
)
from hardware.robots.robot import Robot, RobotState
from hardware.robots.sim import SimulatedRobot
from lqrl.errors import Fault, InputError, RobotFault


@dataclass
class LoopConfig:
    """What the child needs to build its robot, participant and loop (pickled to it)."""

    robot: str
    participant: str
    seed: int
    period: float
    spin: float
    end: str
    rest: tuple
    robot_options: dict = field(default_factory=dict)
    priority: bool = True
    safety_options: dict = field(default_factory=dict)


class Loop:
    """The child's loop: one ``Controller.tick`` per period (see the module docstring)."""

    def __init__(self, cfg: LoopConfig, conn, status: Status, ring: Ring, timing: Ring):
        from hardware.robots.factory import make_robot
        from hardware.safety.supervisor import Supervisor
        from person.models import make_participant

        self.cfg, self.conn, self.status, self.ring, self.timing = cfg, conn, status, ring, timing
        self.period = cfg.period
        self.robot = make_robot(cfg.robot, seed=cfg.seed, dt=cfg.period,
                                options=cfg.robot_options)
        self.participant = make_participant(cfg.participant, seed=cfg.seed, dt=cfg.period)
        self.sup = Supervisor(self.robot, clock=time.monotonic, **cfg.safety_options)
        #: a simulated robot's time pauses over a stall (see the module docstring)
        self.simulated = isinstance(self.robot, SimulatedRobot)
        sl = row_slices(N_JOINTS, N_PARAMS)
        self.i_flags, self.i_late = sl["flags"].start, sl["late"].start
        self.s_q, self.s_qd, self.s_uh = sl["q"], sl["qd"], sl["u_h"]
        self.mode = "idle"  # idle | trial | done
        self.trial_end = math.inf
        self.hb_seen = 0.0
        self.handle_seq = -1.0
        self.stop = False
        gc.collect()
        gc.freeze()  # what exists now is never scanned again: short collections in the loop
        self.robot.enable()
        self.ctrl = None
        self.ctrl = self._hold(self._pose(), 0.0)
        self.t0 = time.monotonic()

    # -- controllers -----------------------------------------------------------------------
    def _pose(self) -> np.ndarray:
        q = self.robot.read().q
        return q if np.all(np.isfinite(q)) else np.zeros(N_JOINTS)

    def _hold(self, goal, duration):
        from hardware.control.controller import Controller
        from hardware.control.motion import GoTo

        start = self._pose()
        s = GoTo(start, goal, duration)
        c = Controller(self.robot, s, correct=s.family, theta_star=s._theta(goal),
                       participant=self.participant, supervisor=self.sup, dt=self.period)
        c.fresh = self.ctrl is None  # the world keeps moving across controllers
        return c

    def _end_trial(self, now: float, mode: str) -> None:
        if self.cfg.end == "rest":
            self.ctrl = self._hold(np.asarray(self.cfg.rest, dtype=float), 2.0)
        else:
            self.ctrl = self._hold(self._pose(), 0.0)
        self.ctrl_t0 = now
        self.mode = mode
        self.trial_end = math.inf
        # the state first: a reader never sees the trial over while the state says running
        self.status.f.state[0] = self._state(0.0)
        self.status.f.trial_running[0] = 0.0

    def _state(self, t: float) -> State:
        """The controller's state at trial time t."""
        if self.sup.safe:
            return State.FAULT if self.robot.state is RobotState.FAULT else State.SAFE
        if self.mode == "trial":
            return State.RAMP if t < self.ctrl.ramp else State.RUNNING
        return State.DONE if self.mode == "done" else State.IDLE

    # -- commands --------------------------------------------------------------------------
    def _command(self, msg, now: float) -> None:
        from hardware.control.controller import Controller

        kind = msg[0]
        if kind == "start":
            _, spec, strategy = msg
            if self.sup.safe:
                self.status.set_fault(
                    f"{self.sup.fault} — the trial was not started: re-enable first")
                return
            self.ctrl = Controller(
                self.robot, strategy, correct=build_family(spec), theta_star=spec.theta_star,
                participant=self.participant, supervisor=self.sup, ramp=spec.ramp,
                interaction_threshold=spec.interaction_threshold, dt=self.period)
            self.ctrl.fresh = False
            self.ctrl_t0 = now
            self.trial_end = spec.duration
            self.status.f.origin[0] = now  # a sample's tick is origin + t
            self.mode = "trial"
            self.status.f.trial_running[0] = 1.0
            self.status.f.trial_seq[0] += 1
        elif kind == "abort":
            if self.mode == "trial":
                self._end_trial(now, "idle")
        elif kind == "estop":
            self.sup.estop(now - self.t0)
        elif kind == "reenable":
            try:
                self.sup.reenable(self.robot.read())
            except (InputError, RobotFault) as exc:  # a cause persists, or the robot refuses
                self.status.set_fault(str(exc))
                return
            self.status.set_fault(None)
            # hold where it is, or bring a joint left beyond a soft limit back inside
            pose = self._pose()
            goal = np.clip(pose, self.sup.q_lo, self.sup.q_hi)
            self.ctrl = self._hold(goal, 2.0 if np.any(goal != pose) else 0.0)
            self.ctrl_t0 = now
            self.mode = "idle"
        elif kind == "stop":
            self.stop = True

    # -- the loop --------------------------------------------------------------------------
    def run(self) -> None:
        period, spin = self.period, self.cfg.spin
        f = self.status.f
        beat, ticks, missed_n, state, t_now, dt_now = (f.loop_beat, f.ticks, f.missed, f.state,
                                                      f.t, f.dt)
        live_q, live_qd, live_uh = f.q, f.qd, f.u_h
        conn, ring, timing = self.conn, self.ring, self.timing
        mono, sleep = time.monotonic, time.sleep
        pending = _readable(conn)
        parent = os.getppid()  # serve, or the fork server (see the module docstring)
        stall_gap, pause = Robot.stall_limit, self.simulated
        next_t = mono() + period
        prev = next_t - period
        self.ctrl_t0 = next_t
        fault_shown = ticked = None
        k = 0
        stat = np.zeros(len(TIMING.names))
        beat[0] = mono()
        f.life[0] = Life.TICKING
        while not self.stop:
            # -- hybrid wait in a trial: sleep most of the period, spin the rest; between
            # trials sleep all of it (a pose held ~0.1 ms late needs no busy core)
            remaining = next_t - mono()
            wake = spin if self.mode == "trial" else 0.0
            if remaining > wake:
                sleep(remaining - wake)
            while mono() < next_t:
                pass  # spin the last stretch: sleep() overshoots by more than a tick allows
            start = mono()
            late = start - next_t
            dt = start - prev
            prev = start
            stalled = dt > stall_gap
            if stalled:
                f.stalls[0] += 1
                f.stall_max[0] = max(f.stall_max[0], dt)
                if pause:  # the simulated world waits for the loop: one period passes
                    self.ctrl_t0 += dt - period
                    dt = period
                    if self.mode == "trial":
                        f.origin[0] = self.ctrl_t0
            # -- inputs that never block (the heartbeat first: a re-enable may follow it)
            hb = f.parent_hb[0]
            if hb != self.hb_seen:
                self.hb_seen = hb
                self.sup.heartbeat(hb)
            while not self.stop and pending():
                try:
                    command = conn.recv()
                except EOFError:  # serve's end of the pipe closed: serve is gone
                    print("lqrl-study controller: serve has gone (its command pipe closed); "
                          "disabling the robot and stopping", file=sys.stderr, flush=True)
                    self.stop = True
                    break
                self._command(command, start)
            if self.participant is not None and f.handle_seq[0] != self.handle_seq:
                self.handle_seq = f.handle_seq[0]
                handle = f.handle.copy() if f.handle_valid[0] else None
                if self.participant.follows_handle:
                    self.participant.set_handle(handle)
            # -- the trial's life
            t = start - self.ctrl_t0
            if self.mode == "trial" and t >= self.trial_end - 0.5 * period:
                self._end_trial(start, "done")
                t = 0.0
            row = self.ctrl.tick(t, dt)
            if self.ctrl is not ticked:  # a new controller: say which tick it runs
                ticked = self.ctrl
                f.compiled[0] = ticked.ticks_compiled
            missed = late > 0.5 * period
            if self.mode == "trial":
                row[self.i_late] = late
                if missed or stalled:
                    row[self.i_flags] = (int(row[self.i_flags]) | (LATE if missed else 0)
                                         | (STALLED if stalled else 0))
                ring.push(row)
            robot_fault = self.robot.state is RobotState.FAULT
            if robot_fault and not self.sup.safe:  # e.g. an amplifier fault line
                self.sup.trip(self.robot.fault or "the robot reports a fault", t)
            if self.sup.safe and self.mode == "trial":
                self._end_trial(start, "idle")
            # -- status
            if self.sup.safe:
                if self.sup.fault != fault_shown:
                    fault_shown = self.sup.fault
                    self.status.set_fault(fault_shown)
            else:
                fault_shown = None
            state[0] = self._state(t)
            t_now[0] = t
            live_q[:] = row[self.s_q]
            live_qd[:] = row[self.s_qd]
            live_uh[:] = row[self.s_uh]
            dt_now[0] = dt
            stat[0] = start - self.t0
            stat[1] = late
            stat[2] = mono() - start
            timing.push(stat)
            if missed:
                missed_n[0] += 1
            k += 1
            ticks[0] = k
            beat[0] = start
            # -- the next deadline; fell a whole period behind: re-anchor, never burst
            next_t += period
            now = mono()
            if now - next_t > period:
                skipped = int((now - next_t) / period)
                missed_n[0] += skipped
                next_t += skipped * period
            if k % 1000 == 0:
                if os.getppid() != parent:  # re-parented: serve or its fork server is gone
                    break
                gc.collect(0)


def _readable(conn):
    """Whether the command pipe has a command (or its end-of-file) to read, without waiting: one
    poll(2) on its descriptor, registered once (``Connection.poll`` builds a selector each call:
    ~8 µs of every tick); ``Connection.poll`` where the platform has no poll(2)."""
    if not hasattr(select, "poll"):
        return conn.poll
    poller = select.poll()
    poller.register(conn.fileno(), select.POLLIN)
    return lambda: bool(poller.poll(0))


def realtime_priority() -> Priority:
    """Ask the OS to run this process ahead of ordinary ones: SCHED_FIFO at a low real-time
    priority if allowed, else the highest nice level allowed. Returns what it got."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        return Priority.FIFO
    except (AttributeError, PermissionError, OSError):
        pass  # no real-time class here (not Linux, or not allowed): try a nice level
    for nice in (-20, -10, -5):
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
            return Priority.NICE
        except (AttributeError, PermissionError, OSError):
            continue
    return Priority.NORMAL


def _kind(exc: BaseException) -> FaultKind:
    """Whose the fault that ended the child is (the parent raises the error that says so)."""
    if isinstance(exc, InputError):
        return FaultKind.INPUT
    return FaultKind.ROBOT if isinstance(exc, RobotFault) else FaultKind.CONTROLLER


def child_main(cfg: LoopConfig, conn, status_name: str, ring_name: str, ring_capacity: int,
               timing_name: str, stdout: int, stderr: int) -> None:
    """The child process: write to the parent's ``stdout``/``stderr`` (descriptors it was
    given), attach to the shared memory, build the loop, run it, and on the way out —
    whatever ended it — say why and close (disable) the robot."""
    from multiprocessing import shared_memory

    # started with SIGINT blocked (``hardware.realtime.process``); ignored too, so nothing can
    # unblock it: the terminal's Ctrl-C is the parent's to handle, and the parent stops this
    # process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for fd, target in ((stdout, 1), (stderr, 2)):
        if fd != target:  # forked: a copy to put in place (spawned: it is already fd 1 / 2)
            os.dup2(fd, target)
            os.close(fd)
    shm = shared_memory.SharedMemory(name=status_name)
    status = Status(shm.buf)
    f = status.f
    ring = timing = loop = None
    try:
        ring = Ring.attach(ring_name, row_width(N_JOINTS, N_PARAMS), ring_capacity)
        timing = Ring.attach(timing_name, len(TIMING.names), TIMING_CAPACITY)
        loop = Loop(cfg, conn, status, ring, timing)
        if cfg.priority:
            f.priority[0] = realtime_priority()
        loop.run()
    except BaseException as exc:  # the loop is over: say why, leave the robot safe
        known = isinstance(exc, InputError | Fault)  # it says what is wrong, in one line
        message = str(exc) if known else f"controller crashed: {type(exc).__name__}: {exc}"
        status.set_fault(message, _kind(exc))
        f.state[0] = State.FAULT
        if f.life[0] == Life.BOOTING:
            f.life[0] = Life.FAILED
        if not known:
            traceback.print_exc()
    finally:
        if loop is not None:
            try:
                loop.robot.close()
                f.released[0] = 1.0  # the parent reports the robot safe on this
            except Exception:
                traceback.print_exc()
        f.trial_running[0] = 0.0
        if f.life[0] == Life.TICKING:
            f.life[0] = Life.ENDED
        for r in (ring, timing):
            if r is not None:
                r.close()
        status.release()
        del f
        try:
            shm.close()
        except BufferError:  # a traceback still holds a view; the process ends anyway
            pass
