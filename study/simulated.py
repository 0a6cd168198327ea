"""Simulated user studies: the whole protocol, headless, for N simulated participants.

Each participant is a seeded ``RealisticParticipant`` on the OpenWrist twin, measured as in a
real session: u_h from the twin's current sense through the Butterworth filter and deadband of
``hardware.control.estimator`` (``ROBOTS``); every trial of their plan (familiarisation and
recorded, at the protocol's 1 kHz) runs through the one controller tick
(``hardware.control.controller.run_trial``, via ``study.session.InProcessRunner``; on the twin
the compiled tick's ``run_ticks``, without the GIL);
each participant is one Dask task (``run_pool_participant``, on ``study.engine.Engine``), seeded
from a ``SeedSequence``; the parent alone writes the study file, through the same
``SessionManager`` as a real session, so the file is a study like any other — with every
participant, trial and answer marked synthetic. The file is written under a temporary name
and appears whole at the end.

Simulated questionnaire answers come from ``study.answers`` (its stated model of what the
participant experienced in the block's recorded trials).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardware.control.trial import FAMILIES, TrialSpec
from hardware.robots.factory import make_robot
from lqrl.errors import InputError
from person.models import make_participant
from person.population import population
from study.answers import Experience, experience, synthetic_answers
from study.counterbalance import make_plan
from study.engine import Engine
from study.output_files import is_study_file
from study.protocol import Protocol, load_protocol
from study.session import InProcessRunner, SessionManager, SessionState
from study.store import Store

SAMPLE_BATCH = 1000  # samples per stored BLOB (1 s at 1 kHz)


def study_path(data_dir: str | Path, seed: int) -> Path:
    return Path(data_dir) / f"simulated-study-seed{seed}.sqlite"


def participant_seed(seed: int, number: int) -> int:
    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


def trial_seed(p_seed: int, step: int) -> int:
    return int(np.random.SeedSequence([p_seed, step]).generate_state(1)[0])


# --- one simulated participant: a task (in a worker) ------------------------------------------


#: the simulated robots (``hardware.robots.factory.make_robot``) and their options: the OpenWrist
#: twin (default), measuring u_h as a real session does — the motors' current sense with its
#: seeded noise, then the protocol's estimator (Butterworth filter and deadband,
#: ``hardware.control.estimator``, made by the twin's ``make_estimator`` inside the controller)
#: — or the protocol's linearised plant ("linear", ~3x faster, a perfect torque sensor)
ROBOTS = {"twin": {"sensor": "current"}, "linear": {}}


@dataclass(frozen=True)
class PlannedTrial:
    """One trial of a participant's plan, with everything needed to run it."""

    step: int  # index in the participant's plan (``study.counterbalance.make_plan``)
    strategy: str
    task: str
    kind: str  # "practice" | "recorded"
    spec: TrialSpec
    seed: int  # ``trial_seed(participant seed, step)``: the robot's and the person's noise


@dataclass(frozen=True)
class PoolJob:
    """One simulated participant as a task: their seed and their trials, inputs only."""

    number: int
    seed: int  # ``participant_seed(study seed, number)``
    robot: str
    plant: tuple[tuple[float, ...], tuple[float, ...], float]  # inertia, damping, dt
    trials: tuple[PlannedTrial, ...]
    person: tuple[tuple[str, tuple[float, float]], ...] = ()  # changes: (trait, (median, σ))


def pool_jobs(protocol: Protocol, participants: int, seed: int, robot: str = "twin",
              every_trial: bool = False, person: dict | None = None) -> list[PoolJob]:
    """Participants 1..``participants`` of a simulated study as tasks.

    ``person`` changes the population the people come from, {trait: (median, σ)}
    (``person.population.population``, checked here, before anything runs).

    Each job holds the participant's recorded trials (``every_trial``: the familiarisation
    trials too, as ``simulate study`` runs them), with their steps and seeds from the full
    plan, so a recorded trial is the same whether or not the practice ran around it.
    Seeds come from ``SeedSequence([seed, number])`` and ``SeedSequence([that, step])``:
    never from which worker runs the task.
    """
    if participants < 1:
        raise InputError(f"participants must be >= 1, got {participants}")
    if robot not in ROBOTS:
        raise InputError(f"simulated robot must be one of {', '.join(ROBOTS)}, got {robot!r}")
    population(person)  # an InputError now, not in a worker
    changes = tuple((name, (float(m), float(sd))) for name, (m, sd) in (person or {}).items())
    plant = (protocol.inertia, protocol.damping, protocol.dt)
    jobs = []
    for number in range(1, participants + 1):
        p_seed = participant_seed(seed, number)
        trials = tuple(
            PlannedTrial(step.index, step.strategy, step.task, step.trial_kind,
                         protocol.trial_spec(step.strategy, step.task),
                         trial_seed(p_seed, step.index))
            for step in make_plan(protocol, number)
            if step.kind == "trial" and (every_trial or step.trial_kind == "recorded"))
        jobs.append(PoolJob(number, p_seed, robot, plant, trials, changes))
    return jobs


def run_pool_participant(job: PoolJob) -> list[tuple[dict, np.ndarray]]:
    """Task: the job's trials, in plan order, through the one controller tick.

    Returns ``(info, samples)`` per trial; ``info`` holds participant, step, strategy, task,
    kind, family, theta0, theta_star, seed, the person's ``strength`` (N·m, mean over joints),
    ``effort`` (their mean ‖u_h‖ over the trial, N·m) and ``contact`` (the fraction of the
    trial they had hold of the handle), and ``cpu_s`` (the trial's CPU
    seconds in the worker's thread: what it costs, whatever else the machine, or the process,
    runs).
    """
    inertia, damping, dt = job.plant
    out = []
    for trial in job.trials:
        start = time.thread_time()
        # the person's differences (delay, stiffness, strength, when they let go, noise) come
        # from the participant's seed, drawn from ``POPULATION`` changed by ``job.person``
        person = make_participant("realistic", seed=job.seed, dt=trial.spec.dt,
                                  person=job.person)
        runner = InProcessRunner(
            lambda t=trial: make_robot(job.robot, seed=t.seed, dt=dt, options=ROBOTS[job.robot],
                                       plant=(inertia, damping)),
            person, seed_for=lambda _spec, t=trial: t.seed)
        runner.start_trial(trial.spec)
        samples = runner.drain()
        strength = float(np.mean(person.traits.strength))
        info = {"participant": job.number, "step": trial.step, "strategy": trial.strategy,
                "task": trial.task, "kind": trial.kind, "family": trial.spec.family,
                "theta0": trial.spec.theta0, "theta_star": trial.spec.theta_star,
                "seed": trial.seed, "strength": strength,
                "effort": person.effort / max(trial.spec.duration, 1e-9),
                "contact": person.contact / max(trial.spec.duration, 1e-9),
                "cpu_s": time.thread_time() - start}
        out.append((info, samples))
    return out


# --- the study -------------------------------------------------------------------------------


def check_target(path: Path, force: bool) -> None:
    """Refuse to replace what is at ``path`` unless it is a study file of simulated people
    only and ``force`` asks for it (``study.output_files``: never a study of real people,
    never a file that is not a study file)."""
    if not os.path.lexists(path):
        return
    if path.is_symlink() or not is_study_file(path):
        raise InputError(f"{path}: is already there and is not a study file; move it away or "
                         "choose another --data folder")
    with Store(path, readonly=True) as old:
        people = old.participants()
    if len(people) and not people["synthetic"].all():
        raise InputError(f"{path}: holds real participants; it is never replaced: choose "
                         "another --data folder")
    if not force:
        raise InputError(f"{path}: a simulated study with this seed is already there; pass "
                         "--force to replace it, or choose another --seed or --data folder")


def recorded_only(protocol: Protocol) -> Protocol:
    """The protocol without familiarisation: no practice trials, no unrecorded tasks.

    A simulated person does not learn between trials, so its practice trials change nothing
    in the recorded ones; the stored protocol says what was run (its own name and fingerprint).
    """
    return dataclasses.replace(
        protocol, name=f"{protocol.name} (recorded trials only)", practice_trials=0,
        tasks={k: t for k, t in protocol.tasks.items() if t.recorded})


def simulate_study(data_dir: str | Path = "data", participants: int = 12, seed: int = 0,
                   workers: int | None = None, protocol: Protocol | None = None,
                   progress: bool | str = True, practice: bool = True, robot: str = "twin",
                   scheduler: str | None = None, engine: Engine | None = None,
                   person: dict | None = None, force: bool = False) -> dict:
    """Run the protocol for ``participants`` simulated people into a new study file.

    Each participant is one task (``run_pool_participant``) on ``engine`` (``lqrl-study
    simulate study`` passes a local cluster of threads on the twin, ``Engine(threads=True)``),
    or on an ``Engine(workers, scheduler)`` of worker processes made for the run; ``person``
    changes the population they come
    from ({trait: (median, σ)}, ``pool_jobs``; the study file keeps the changes in its meta
    table, key ``simulated_person``). This process alone writes the file, one
    participant after another in number order, so the file is the same for the same seed on
    any number of workers. ``practice=False`` runs ``recorded_only(protocol)``. An existing
    file of that seed is replaced only with ``force`` and only when it holds simulated people
    alone. Returns a
    summary: path, trials, simulated seconds, wall seconds, realtime factor, the engine.
    """
    protocol = protocol if protocol is not None else load_protocol()
    if not practice:
        protocol = recorded_only(protocol)
    jobs = pool_jobs(protocol, participants, seed, robot, every_trial=True, person=person)
    target = study_path(data_dir, seed)
    check_target(target, force)
    if engine is None:
        with Engine(workers=workers, scheduler=scheduler, preload=[__name__]) as own:
            return _write_study(target, protocol, jobs, own, progress) | {"seed": seed}
    return _write_study(target, protocol, jobs, engine, progress) | {"seed": seed}


def _write_study(target: Path, protocol: Protocol, jobs: list[PoolJob], engine: Engine,
                 progress: bool | str) -> dict:
    """Run ``jobs`` on ``engine`` and write their participants into ``target`` (whole)."""
    partial = target.with_name(target.name + ".partial")
    _remove(partial)
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    changes = {name: list(change) for name, change in jobs[0].person}
    store = Store(partial, create=True, protocol=protocol, durable=False, scratch=True,
                  meta={"simulated_person": json.dumps(changes)})
    cpu = sim_seconds = 0.0
    try:
        waiting: dict[int, list] = {}
        next_number = 1
        with _Progress(progress, len(jobs), engine.info) as bar:
            for number, trials in engine.map(run_pool_participant, jobs,
                                             keys=[j.number for j in jobs],
                                             on_done=bar.update):
                waiting[number] = trials
                while next_number in waiting:  # in number order: the same file on any cluster
                    trials = waiting.pop(next_number)
                    _record_participant(store, protocol, jobs[next_number - 1], trials)
                    store.flush()  # to the disk while the workers go on, not all at the end
                    cpu += sum(info["cpu_s"] for info, _ in trials)
                    sim_seconds += sum(len(s) for _, s in trials) * protocol.dt
                    next_number += 1
        n_trials = store.count_trials()
    except BaseException:  # Ctrl-C, a failed task: no partial file is left
        store.close()
        _remove(partial)
        raise
    store.close()
    _remove(target)
    partial.replace(target)
    wall = time.perf_counter() - wall0
    return {"path": str(target), "participants": len(jobs), "trials": n_trials,
            "simulated_s": sim_seconds, "wall_s": wall, "worker_cpu_s": cpu,
            # this process's own work: without the tasks' when they ran in its threads
            "parent_cpu_s": time.process_time() - cpu0 - (cpu if engine.in_process else 0.0),
            "us_per_tick": 1e6 * cpu / max(sim_seconds / protocol.dt, 1),
            "realtime_factor": sim_seconds / wall if wall > 0 else float("inf"),
            "workers": engine.info["workers"], "engine": engine.info,
            "protocol": protocol.name, "robot": jobs[0].robot, "person": changes}


def _remove(path: Path) -> None:
    for p in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
        p.unlink(missing_ok=True)


def _record_participant(store: Store, protocol: Protocol, job: PoolJob, trials: list) -> None:
    """Walk one participant's session through their plan with the trials their task ran."""
    sm = SessionManager(store, synthetic=True, robot=job.robot)  # no demographics: n/a
    sm.register(f"S{job.number:02d}", number=job.number, seed=job.seed)
    ran = {info["step"]: (info, samples) for info, samples in trials}
    rng = np.random.default_rng([job.seed, 1])
    bias = float(rng.normal(0, 0.4))
    family = FAMILIES[protocol.family]()
    block: list[Experience] = []
    while sm.state is not SessionState.DONE:
        step = sm.current_step
        if sm.state in (SessionState.FAMILIARISATION, SessionState.RECORDED):
            info, samples = ran.pop(step.index)
            sm.start_trial()
            sm.feed(samples, batch_size=SAMPLE_BATCH)
            sm.finish_trial({"paced": False})
            if step.trial_kind == "recorded":
                block.append(experience(samples, family, info["effort"], info["strength"],
                                        info["contact"]))
        elif sm.state is SessionState.QUESTIONNAIRE:
            sm.submit_answers(synthetic_answers(protocol, block, rng, bias))
            block = []
        elif sm.state is SessionState.BREAK:
            sm.end_break()


class _Progress:
    """Progress over participants, one step per finished task: ``mode`` True or "bar" a rich
    progress bar (participants done, time elapsed and left), "lines" one plain line per
    participant on stderr (a log or a pipe: no bar redrawn there), False nothing."""

    def __init__(self, mode: bool | str, participants: int, engine: dict):
        self.mode = "bar" if mode is True else mode or None
        if self.mode not in (None, "bar", "lines"):
            raise ValueError(f"progress must be True, False, 'bar' or 'lines', got {mode!r}")
        self.participants = participants
        self.where = f"{engine['workers']} Dask workers at {engine['scheduler']}"
        self._t0 = time.perf_counter()

    def __enter__(self):
        self._t0 = time.perf_counter()
        if self.mode == "bar":
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(TextColumn("[bold]simulated study"), BarColumn(),
                                MofNCompleteColumn(),
                                TextColumn("participants  {task.fields[info]}"),
                                TimeElapsedColumn(), TextColumn("elapsed,"),
                                TimeRemainingColumn(), TextColumn("left"),
                                console=Console(stderr=True))  # stdout: the summary
            self.bar.__enter__()
            self.task = self.bar.add_task("participants", total=self.participants,
                                          info=self.where)
        return self

    def line(self, done: int, total: int) -> str:
        """The plain line for ``done`` of ``total`` participants."""
        elapsed = time.perf_counter() - self._t0
        if done == 0:
            return f"simulated study: 0/{total} participants, on {self.where}"
        left = elapsed / done * (total - done)
        return (f"simulated study: {done}/{total} participants, {elapsed:.0f} s elapsed, "
                f"about {left:.0f} s left")

    def update(self, done: int, total: int) -> None:
        if self.mode == "bar":
            self.bar.update(self.task, completed=done)
        elif self.mode == "lines":
            print(self.line(done, total), file=sys.stderr, flush=True)

    def __exit__(self, *exc):
        if self.mode == "bar":
            self.bar.__exit__(*exc)
