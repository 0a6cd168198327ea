"""The session manager: walks one participant through their counterbalanced plan.

States (``SessionManager.state``)::

    idle ── register/open ──► familiarisation | recorded   (a trial is next: start_trial())
                               │ start_trial()
                               ▼
                             running ── feed(samples) … ── finish_trial() ──► next step
                               └───────── abort_trial() ──► same step again (a new attempt)
    questionnaire ── submit_answers() ──► next step        (after each strategy block)
    break ── end_break() ──► next step                     (between strategy blocks)
    done

Everything is in the store as it happens, so reopening the study after a crash (``open(code)``)
resumes at the first step not yet done, with the same plan. An aborted attempt is kept and
marked; the redo is a new attempt of the same step.

A *runner* runs the trials (``Runner``: ``start_trial(spec)``, ``abort_trial()``, ``drain()``,
``status()`` and whether it is ``paced``) — ``hardware.realtime.process.ControllerProcess`` for
``serve``, or ``InProcessRunner`` (the unpaced ``hardware.control.controller.run_trial``) for
simulated studies and tests. With a runner attached, ``start_trial`` starts it and ``poll()``
(call it every ≤ 100 ms, never from the tick) drains the new samples into the store and
finishes the trial when the runner is done.
Without a runner the caller runs the spec and calls ``feed`` / ``finish_trial`` itself. Each
trial is stored with the robot it ran on, ``robot`` ("twin" or "openwrist" for ``serve``,
"twin" or "linear" for a simulated study; None: not known).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import threading
import typing

import numpy as np

from hardware.control.samples import INTERACTING, LATE, SAFE, STALLED
from hardware.control.trial import TrialSpec, build_family
from hardware.realtime.status import ControllerStatus, State
from lqrl.errors import InputError
from study.counterbalance import Step, format_plan, make_plan, orders
from study.protocol import Protocol
from study.store import Store


class SessionState(enum.StrEnum):
    """Where a participant's session is (``SessionManager.state``); equal to its word."""

    IDLE = "idle"  # no participant
    FAMILIARISATION = "familiarisation"  # next: a familiarisation trial
    RECORDED = "recorded"  # next: a recorded trial
    RUNNING = "running"  # a trial is running
    QUESTIONNAIRE = "questionnaire"  # the strategy's questionnaire is due
    BREAK = "break"  # a break between strategy blocks
    DONE = "done"  # every step done


_EDGES = ((INTERACTING, "interacting", "interaction_start", "interaction_end"),
          (SAFE, "safe", "safe_state", "safe_state_end"))


class _Active:
    """Book-keeping of the trial in progress (timing stats and interaction events)."""

    def __init__(self, trial_id, attempt, step, spec):
        self.trial_id, self.attempt, self.step, self.spec = trial_id, attempt, step, spec
        self.n = 0
        self.interacting = False
        self.safe = False
        self.events: list[tuple[float, str, str]] = []
        self.late: list[np.ndarray] = []
        self.missed = 0
        self.stalls, self.stall_late = 0, 0.0  # STALLED ticks, the latest start of one (s)
        self.t_first = self.t_last = None
        self.seen_running = False
        self.trials_started = None  # the runner's trial counter before this one, if it has one

    def observe(self, samples: np.ndarray) -> None:
        if len(samples) == 0:
            return
        t = samples["t"]
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        self.n += len(samples)
        flags = samples["flags"]
        self.missed += int(np.count_nonzero(flags & LATE))
        stalled = (flags & STALLED) != 0
        if stalled.any():
            self.stalls += int(np.count_nonzero(stalled))
            self.stall_late = max(self.stall_late, float(samples["late"][stalled].max()))
        self.late.append(np.asarray(samples["late"], dtype=np.float32))
        for bit, attr, on, off in _EDGES:
            now = (flags & bit) != 0
            prev = np.concatenate(([getattr(self, attr)], now[:-1]))
            for k in np.flatnonzero(now != prev):
                self.events.append((float(t[k]), on if now[k] else off, ""))
            setattr(self, attr, bool(now[-1]))

    def stats(self, paced: bool) -> dict:
        if not paced:  # an unpaced (simulated) run has no loop timing to report
            return {}
        late = np.concatenate(self.late) if self.late else np.zeros(0, np.float32)
        out = {"missed": self.missed}
        if late.size:
            p50, p99 = np.percentile(late, [50, 99])
            out |= {"late_p50_us": float(p50) * 1e6, "late_p99_us": float(p99) * 1e6,
                    "late_max_us": float(late.max()) * 1e6}
        if self.n > 1 and self.t_last > self.t_first:
            out["rate_hz"] = (self.n - 1) / (self.t_last - self.t_first)
        return out


class Runner(typing.Protocol):
    """What ``SessionManager`` drives: a controller that runs one trial at a time."""

    #: True: a real-time loop, whose trial is done only once it was seen running and whose
    #: timing a trial stores; False: an unpaced run (done as soon as it started, no timing)
    paced: bool

    def start_trial(self, spec: TrialSpec) -> None:
        """Start ``spec``'s trial (or run it whole, unpaced)."""
        ...

    def abort_trial(self) -> None:
        """Stop the running trial, if one runs."""
        ...

    def drain(self) -> np.ndarray | None:
        """The trial's samples since the last drain (``sample_dtype``), None or empty if none."""
        ...

    def status(self) -> ControllerStatus:
        """The controller's state now (read every poll, never from the tick)."""
        ...


class InProcessRunner:
    """Runs a trial with the unpaced in-process controller
    (``hardware.control.controller.run_trial``): a ``Runner``, not paced.

    ``robot_factory()`` makes a fresh robot per trial; ``participant`` is the simulated person
    (reset with ``seed_for(spec)`` if given). ``start_trial`` runs the whole trial at once.
    """

    paced = False

    def __init__(self, robot_factory, participant=None, seed_for=None, **controller_options):
        self.robot_factory = robot_factory
        self.participant = participant
        self.seed_for = seed_for
        self.options = controller_options
        self._pending = None
        self._state = State.IDLE

    def start_trial(self, spec: TrialSpec) -> None:
        from hardware.control.controller import run_trial

        if self.participant is not None:
            self.participant.reset(self.seed_for(spec) if self.seed_for else None)
        robot = self.robot_factory()
        try:
            self._pending = run_trial(robot, spec, self.participant, **self.options)
        finally:
            robot.close()
        self._state = State.DONE

    def abort_trial(self) -> None:
        self._state = State.IDLE

    def drain(self) -> np.ndarray | None:
        out, self._pending = self._pending, None
        return out

    def status(self) -> ControllerStatus:
        return ControllerStatus(state=self._state)


class SessionManager:
    """One participant's session in one study file. Thread-safe (the UI calls from threads)."""

    def __init__(self, store: Store, runner: Runner | None = None, *, synthetic: bool = False,
                 robot: str | None = None):
        self.store = store
        self.protocol: Protocol = store.protocol()
        self.runner = runner
        self.synthetic = synthetic
        self.robot = robot
        self._lock = threading.RLock()
        self.code: str | None = None
        self.number: int | None = None
        self.participant_id: int | None = None
        self.session_id: int | None = None
        self.steps: list[Step] = []
        self.cursor = 0
        self._active: _Active | None = None

    # --- participants ---------------------------------------------------------------------
    @staticmethod
    def unfinished(store: Store) -> list[str]:
        """Codes of the participants whose sessions are not done (to resume after a crash)."""
        sessions = store.sessions()
        return sessions.loc[sessions["status"] != "done", "participant"].tolist()

    def register(self, code: str, *, number: int | None = None, seed: int | None = None,
                 demographics: dict[str, str | None] | None = None) -> str:
        """Register a new participant (pseudonymous code) with their answers to the protocol's
        demographics (``Store.add_participant``), create their session, open it."""
        with self._lock:
            self._refuse_while_running()
            pid = self.store.add_participant(code, number, synthetic=self.synthetic, seed=seed,
                                             demographics=demographics)
            info = self.store.participant_info(code)
            self.store.add_event("registered", f"number {info['number']}", participant_id=pid)
            self.open(code)  # creates the session with the participant's plan
            return code

    def open(self, code: str) -> Step | None:
        """Open (or resume) a participant's session at their first step not yet done."""
        with self._lock:
            self._refuse_while_running()
            info = self.store.participant_info(code)
            steps = make_plan(self.protocol, info["number"])
            s_order, t_order = orders(self.protocol.strategies, self.protocol.recorded_tasks,
                                      info["number"])
            session = self.store.session_of(info["participant_id"])
            if session is None:  # registered, then a crash before the session was stored
                self.store.add_session(info["participant_id"], s_order, t_order, len(steps))
                session = self.store.session_of(info["participant_id"])
            if (session["strategy_order"] != s_order or session["task_order"] != t_order
                    or session["n_steps"] != len(steps)):
                raise InputError(
                    f"participant {code!r}: the stored plan does not match this protocol's plan")
            self.code, self.number = code, info["number"]
            self.participant_id, self.session_id = info["participant_id"], session["session_id"]
            self.steps = steps
            self.cursor = self._first_open_step()
            if self.cursor > 0 or self.store.step_attempts(self.participant_id):
                self.store.add_event("resumed", f"at step {self.cursor + 1} of {len(steps)}",
                                     participant_id=self.participant_id)
            if self.cursor >= len(steps) and session["status"] != "done":
                self.store.finish_session(self.session_id)
            return self.current_step

    def _first_open_step(self) -> int:
        attempts = self.store.step_attempts(self.participant_id)
        breaks = set(self.store.events_of(self.participant_id, "break_end"))
        items = {it.id for it in self.protocol.questionnaire}
        for step in self.steps:
            if step.kind == "trial":
                done = any(status == "complete" for _, _, status in attempts.get(step.index, []))
            elif step.kind == "questionnaire":
                done = items <= self.store.answered(self.participant_id, step.strategy)
            else:
                done = str(step.index) in breaks
            if not done:
                return step.index
        return len(self.steps)

    # --- where we are ---------------------------------------------------------------------
    @property
    def current_step(self) -> Step | None:
        return self.steps[self.cursor] if self.code and self.cursor < len(self.steps) else None

    @property
    def state(self) -> SessionState:
        with self._lock:
            if self.code is None:
                return SessionState.IDLE
            if self._active is not None:
                return SessionState.RUNNING
            step = self.current_step
            if step is None:
                return SessionState.DONE
            if step.kind == "trial":
                return (SessionState.RECORDED if step.trial_kind == "recorded"
                        else SessionState.FAMILIARISATION)
            return SessionState(step.kind)

    def plan(self) -> list[Step]:
        self._need_participant()
        return list(self.steps)

    def plan_text(self) -> str:
        self._need_participant()
        return format_plan(self.protocol, self.number, self.code)

    def progress(self) -> dict:
        """For displays: where the participant is, what is running."""
        with self._lock:
            step = self.current_step
            return {
                "participant": self.code, "state": self.state,
                "step": None if step is None else step.index + 1, "steps": len(self.steps),
                "strategy": None if step is None else step.strategy,
                "task": None if step is None else step.task,
                "trial_id": None if self._active is None else self._active.trial_id,
                "attempt": None if self._active is None else self._active.attempt,
                "samples": 0 if self._active is None else self._active.n,
            }

    # --- trials ---------------------------------------------------------------------------
    def start_trial(self) -> TrialSpec:
        """Begin the current trial step (a new attempt): returns the spec the controller runs."""
        with self._lock:
            self._need_participant()
            if self._active is not None:
                raise InputError(
                    f"a trial is already running ({self._active.spec.label}, attempt "
                    f"{self._active.attempt}); finish or abort it first")
            step = self.current_step
            if step is None or step.kind != "trial":
                raise InputError(f"no trial to start: the session is at '{self.state}'")
            spec = dataclasses.replace(
                self.protocol.trial_spec(step.strategy, step.task),
                label=f"{self.code} step {step.index + 1}: {step.trial_kind} "
                      f"{step.strategy}/{step.task}")
            family = build_family(spec)
            trial_id, attempt = self.store.begin_trial(
                session_id=self.session_id, participant_id=self.participant_id,
                step=step.index, block=step.block, strategy=step.strategy, task=step.task,
                kind=step.trial_kind, spec_json=json.dumps(dataclasses.asdict(spec)),
                n_joints=family.n_joints, n_params=family.n_params, synthetic=self.synthetic,
                robot=self.robot)
            self._active = _Active(trial_id, attempt, step, spec)
        if self.runner is not None:
            try:
                before = self.runner.status().trials_started
                self._active.trials_started = before
                self.runner.start_trial(spec)
            except BaseException as exc:
                self.abort_trial(f"the controller did not start: {exc}")
                raise
        return spec

    def feed(self, samples: np.ndarray | None, batch_size: int = 1_000_000) -> None:
        """Store a batch of the running trial's samples (one transaction; ≤ 100 ms apart).

        ``batch_size`` splits a long array (a whole unpaced trial) into BLOBs of that many.
        """
        if samples is None or len(samples) == 0:
            return
        with self._lock:
            if self._active is None:
                raise InputError("no trial is running: samples have nowhere to go")
            self.store.append_samples(self._active.trial_id, samples, batch_size)
            self._active.observe(samples)

    def poll(self) -> ControllerStatus:
        """Drain the runner into the store; finish or abort the trial when the runner says so.

        Returns the runner's status (the session's own is ``progress()``).
        """
        if self.runner is None:
            raise InputError("no controller attached to this session")
        status = self.runner.status()
        with self._lock:
            a = self._active
            if a is not None:
                self.feed(self.runner.drain())
                # the runner may still report the previous trial's "done" until it has taken
                # the start command: only a "done" after this trial was seen running ends it
                started = status.trials_started
                if (status.trial_running or status.moving
                        or (started is not None and a.trials_started is not None
                            and started > a.trials_started)):
                    a.seen_running = True
                if status.halted:
                    self._close("aborted", status.timing(),
                                [("fault", status.fault or status.state.label)])
                elif status.state is State.DONE and not status.trial_running and (
                        a.seen_running or not self.runner.paced):
                    self.feed(self.runner.drain())
                    self._close("complete", status.timing())
        return status

    def run_trial(self, poll_interval: float = 0.05) -> int:
        """Start the current trial and poll until it ends; returns the trial id (simulation/CLI)."""
        import time

        self.start_trial()
        trial_id = self._active.trial_id
        while self._active is not None:
            self.poll()
            if self._active is not None:
                time.sleep(poll_interval)
        return trial_id

    def finish_trial(self, stats: dict | None = None) -> int:
        """The running trial ended normally: mark it complete and move to the next step."""
        with self._lock:
            if self._active is None:
                raise InputError("no trial is running")
            return self._close("complete", stats or {})

    def abort_trial(self, reason: str = "aborted by the experimenter") -> int:
        """Stop the running trial; the attempt is kept, marked aborted; the step is redone."""
        if self.runner is not None:
            self.runner.abort_trial()
        with self._lock:
            if self._active is None:
                raise InputError("no trial is running")
            if self.runner is not None:
                self.feed(self.runner.drain())
            return self._close("aborted", {}, [("abort", reason)])

    def _close(self, status: str, runner_stats: dict, extra_events=()) -> int:
        a = self._active
        paced = self.runner.paced if self.runner is not None else bool(
            runner_stats.get("paced", False))
        stats = a.stats(paced)
        for key in ("rate_hz", "late_p50_us", "late_p99_us", "late_max_us", "missed"):
            if runner_stats.get(key) is not None and key not in stats:
                stats[key] = runner_stats[key]
        events = list(a.events)
        if a.interacting:
            events.append((a.t_last, "interaction_end", "trial ended"))
        t_end = a.t_last
        if a.stalls:  # the real-time loop stopped for > 10 ms (a simulated robot's time paused)
            events.append((t_end, "stalls", f"{a.stalls} stall(s) of the loop over 10 ms, the "
                                            f"longest {1e3 * a.stall_late:.1f} ms late"))
        events += [(t_end, kind, detail) for kind, detail in extra_events]
        self.store.finish_trial(a.trial_id, status, stats, events)
        self._active = None
        if status == "complete":
            self._advance()
        return a.trial_id

    # --- questionnaire, breaks ------------------------------------------------------------
    def submit_answers(self, answers: dict[str, int]) -> None:
        """All items of the questionnaire for the block just finished (values on each scale)."""
        with self._lock:
            self._need_participant()
            step = self.current_step
            if self._active is not None or step is None or step.kind != "questionnaire":
                raise InputError(f"no questionnaire is due: the session is at '{self.state}'")
            if not isinstance(answers, dict):
                raise InputError("answers must map item ids to values")
            clean = {}
            for item_id, value in answers.items():
                item = self.protocol.item(item_id)
                lo, hi = item.scale
                if (isinstance(value, bool) or not isinstance(value, int | np.integer)
                        or not lo <= value <= hi):
                    raise InputError(
                        f"answer to {item_id!r} must be a whole number from {lo} to {hi}, "
                        f"got {value!r}")
                clean[item_id] = int(value)
            missing = [it.id for it in self.protocol.questionnaire if it.id not in clean]
            if missing:
                raise InputError(f"answers missing for: {', '.join(missing)}")
            self.store.add_answers(self.participant_id, self.session_id, step.strategy, clean,
                                   synthetic=self.synthetic)
            self._advance()

    def end_break(self) -> None:
        with self._lock:
            step = self.current_step
            if self._active is not None or step is None or step.kind != "break":
                raise InputError(f"no break to end: the session is at '{self.state}'")
            self.store.add_event("break_end", str(step.index), participant_id=self.participant_id)
            self._advance()

    # --- helpers --------------------------------------------------------------------------
    def _advance(self) -> None:
        self.cursor = self._first_open_step()
        if self.cursor >= len(self.steps):
            self.store.finish_session(self.session_id)

    def _need_participant(self) -> None:
        if self.code is None:
            raise InputError("no participant: register or open one first")

    def _refuse_while_running(self) -> None:
        if self._active is not None:
            raise InputError("a trial is running: finish or abort it first")
