"""Simulated user studies: the whole protocol, headless, for N simulated participants.

Each participant is a seeded ``RealisticParticipant`` on the OpenWrist twin; every trial of
their plan (familiarisation and recorded, at the protocol's 1 kHz) runs through the one
controller tick (``hardware.controller.run_trial``, via ``study.session.InProcessRunner``) in a
pool of worker processes; the parent alone writes the study file, through the same
``SessionManager`` as a real session, so the file is a study like any other — with every
participant, trial and answer marked synthetic. The file is written under a temporary name
and appears whole at the end.

Simulated questionnaire answers (``synthetic_answers``) come from a stated model of what the
participant experienced in the block's recorded trials:

- learning  z_L = clip(1 − ē / ē0, 0, 1) over the last 5 s: ē the mean distance ‖ξ(θ*) − ξ(θ)‖
  of the desired positions, ē0 the same for the initial trajectory ξ(θ0) (had nothing changed);
- speed     z_S = 1 − t½ / T, t½ the time after the ramp until the ratio of the two distances
  (0.5 s moving means) first halves, T the trial after the ramp (z_S = 0 if it never does);
- predictability  z_P = ½ z_L + ½ (1 − f), f the fraction of post-ramp time spent interacting
  (a robot that keeps what it was shown needs fewer corrections);
- effort    z_E = 1 − clip(½ f + ½ ū_h / u_ref, 0, 1), ū_h the mean ‖u_h‖ after the ramp and
  u_ref = 1 N·m (low z_E = much effort).

All at 20 Hz (every 50th sample), averaged over the block's recorded trials.
A positive item is answered round(1 + 6 z + b + ε), a reverse-worded one round(7 − 6 z + b + ε),
clipped to the scale; b ~ N(0, 0.4²) is the participant's acquiescence bias and ε ~ N(0, 0.6²)
is per answer, both from the participant's seed. Items whose topic is not one of the four
(learning, predictability, speed, effort) get z = ½.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardware.participants import RealisticParticipant
from hardware.samples import INTERACTING, RAMP
from hardware.sim import LinearJoints
from hardware.trial import FAMILIES
from hardware.twin import OpenWristTwin
from lqrl.errors import InputError
from study.counterbalance import make_plan
from study.protocol import Protocol, load_protocol
from study.session import InProcessRunner, SessionManager
from study.store import Store

U_REF = 1.0  # N·m, the push that counts as "a lot of force" in the answer model
SAMPLE_BATCH = 1000  # samples per stored BLOB (1 s at 1 kHz)


def study_path(data_dir: str | Path, seed: int) -> Path:
    return Path(data_dir) / f"simulated-study-seed{seed}.sqlite"


def participant_seed(seed: int, number: int) -> int:
    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


def trial_seed(p_seed: int, step: int) -> int:
    return int(np.random.SeedSequence([p_seed, step]).generate_state(1)[0])


# --- the simulated person and robot (in the worker processes) -------------------------------


ROBOTS = ("twin", "linear")


def make_participant(p_seed: int, dt: float):
    """The simulated person of one participant: ``RealisticParticipant``, whose individual
    differences (delay, stiffness, strength, when they let go, noise) come from the seed."""
    return RealisticParticipant(p_seed, dt=dt)


def make_robot(robot: str, plant: tuple, seed: int):
    """The simulated robot of one trial: the OpenWrist twin (default, with its own seeded
    sensor noise), or the protocol's linearised plant ("linear", ~3x faster)."""
    inertia, damping, dt = plant
    if robot == "twin":
        return OpenWristTwin(seed=seed, dt=dt)
    return LinearJoints(inertia, damping, dt=dt)


def _run_job(job) -> tuple[tuple[int, int], np.ndarray, float]:
    """Worker: one trial of one participant -> (key, samples, CPU seconds it took)."""
    key, spec, p_seed, t_seed, robot, plant = job
    start = time.process_time()  # CPU time: what the trial costs, whatever else the machine runs
    runner = InProcessRunner(lambda: make_robot(robot, plant, t_seed),
                             make_participant(p_seed, spec.dt), seed_for=lambda _spec: t_seed)
    runner.start_trial(spec)
    return key, runner.drain(), time.process_time() - start


# --- the answer model (in the parent) --------------------------------------------------------


@dataclass
class Experience:
    """What the model says a participant experienced in one trial (see the module docstring)."""

    learned: float
    speed: float
    interacting: float
    push: float


def experience(samples: np.ndarray, family) -> Experience:
    """The model's view of one trial, at 20 Hz after the ramp (see the module docstring)."""
    s = samples[(samples["flags"] & RAMP) == 0][::50]
    if len(s) < 2:
        return Experience(0.0, 0.0, 0.0, 0.0)
    n = s["q"].shape[1]
    t = s["t"] - s["t"][0]
    T = float(t[-1]) if t[-1] > 0 else 1.0
    e = np.linalg.norm(s["xi_star"][:, :n] - s["xi"][:, :n], axis=1)
    initial = family.sample(samples["theta"][0], s["t"])[:, :n]  # ξ(θ0): had nothing changed
    e0 = np.linalg.norm(s["xi_star"][:, :n] - initial, axis=1)
    last = t >= T - min(5.0, T / 4)
    learned = float(np.clip(1 - e[last].mean() / max(e0[last].mean(), 1e-9), 0, 1))
    k = max(1, int(round(0.5 / float(np.median(np.diff(t))))))  # 0.5 s moving means
    ratio = np.convolve(e, np.ones(k), "same") / np.maximum(np.convolve(e0, np.ones(k), "same"),
                                                            1e-9)
    below = np.flatnonzero(ratio <= 0.5)
    speed = 0.0 if below.size == 0 else float(1 - t[below[0]] / T)
    f = float(np.mean((s["flags"] & INTERACTING) != 0))
    push = float(np.linalg.norm(s["u_h"], axis=1).mean())
    return Experience(learned, speed, f, push)


def topic_scores(exps: list[Experience]) -> dict[str, float]:
    L = float(np.mean([x.learned for x in exps]))
    S = float(np.mean([x.speed for x in exps]))
    f = float(np.mean([x.interacting for x in exps]))
    u = float(np.mean([x.push for x in exps]))
    return {"learning": L, "speed": S, "predictability": 0.5 * L + 0.5 * (1 - f),
            "effort": 1 - float(np.clip(0.5 * f + 0.5 * u / U_REF, 0, 1))}


def synthetic_answers(protocol: Protocol, exps: list[Experience],
                      rng: np.random.Generator, bias: float) -> dict[str, int]:
    z = topic_scores(exps) if exps else {}
    out = {}
    for item in protocol.questionnaire:
        lo, hi = item.scale
        span = hi - lo
        zi = z.get(item.topic, 0.5)
        mean = (hi - span * zi) if item.reverse else (lo + span * zi)
        out[item.id] = int(np.clip(round(mean + bias + rng.normal(0, 0.6)), lo, hi))
    return out


# --- the study -------------------------------------------------------------------------------


def _replace_target(path: Path) -> None:
    """Refuse to overwrite a study holding real participants."""
    if not path.exists():
        return
    with Store(path) as old:
        people = old.participants()
    if len(people) and not people["synthetic"].all():
        raise InputError(f"{path}: holds real participants; choose another --data folder")


def recorded_only(protocol: Protocol) -> Protocol:
    """The protocol without familiarisation: no practice trials, no unrecorded tasks.

    A simulated person does not learn between trials, so its practice trials change nothing
    in the recorded ones; the stored protocol says what was run (its own name and fingerprint).
    """
    return dataclasses.replace(
        protocol, name=f"{protocol.name} (recorded trials only)", practice_trials=0,
        tasks={k: t for k, t in protocol.tasks.items() if t.recorded})


def simulate_study(data_dir: str | Path = "data", participants: int = 12, seed: int = 0,
                   workers: int = 2, protocol: Protocol | None = None,
                   progress: bool = True, practice: bool = True, robot: str = "twin") -> dict:
    """Run the protocol for ``participants`` simulated people into a new study file.

    ``practice=False`` runs ``recorded_only(protocol)``. Returns a summary: path, trials,
    simulated seconds, wall seconds, realtime factor.
    """
    protocol = protocol if protocol is not None else load_protocol()
    if not practice:
        protocol = recorded_only(protocol)
    if participants < 1 or workers < 1:
        raise InputError("participants and workers must be >= 1")
    if robot not in ROBOTS:
        raise InputError(f"simulated robot must be one of {', '.join(ROBOTS)}, got {robot!r}")
    target = study_path(data_dir, seed)
    _replace_target(target)
    partial = target.with_name(target.name + ".partial")
    for p in (partial, Path(f"{partial}-wal"), Path(f"{partial}-shm")):
        p.unlink(missing_ok=True)
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    store = Store(partial, create=True, protocol=protocol, durable=False, scratch=True)
    plant = (protocol.inertia, protocol.damping, protocol.dt)
    try:
        managers, queues, jobs, extra = {}, {}, [], {}
        for number in range(1, participants + 1):
            p_seed = participant_seed(seed, number)
            sm = SessionManager(store, synthetic=True)
            sm.register(f"S{number:02d}", number=number, seed=p_seed)
            managers[number] = sm
            rng = np.random.default_rng([p_seed, 1])
            extra[number] = {"rng": rng, "bias": float(rng.normal(0, 0.4)), "block": [],
                             "family": FAMILIES[protocol.family]()}
            queues[number] = []
            for step in make_plan(protocol, number):
                if step.kind != "trial":
                    continue
                spec = protocol.trial_spec(step.strategy, step.task)
                jobs.append(((number, step.index), spec, p_seed,
                             trial_seed(p_seed, step.index), robot, plant))
                queues[number].append(step.index)
        results: dict[tuple[int, int], np.ndarray] = {}
        cpu = 0.0
        sim_seconds = 0.0
        pool = ProcessPoolExecutor(max_workers=workers)
        try:
            with _Progress(progress, len(jobs), participants) as bar:
                pending = {pool.submit(_run_job, job) for job in jobs}
                while pending:
                    finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        key, samples, seconds = fut.result()
                        results[key] = samples
                        cpu += seconds
                        sim_seconds += len(samples) * protocol.dt
                        bar.trial_done()
                    for number, sm in managers.items():
                        done = _advance(sm, protocol, results, extra[number])
                        bar.update(done, number, len(sm.steps))
                    bar.refresh(sim_seconds, time.perf_counter() - wall0)
        except BaseException:  # Ctrl-C or a failed trial: stop the workers now, not after the queue
            _stop_pool(pool)
            raise
        pool.shutdown()
        for sm in managers.values():
            if sm.state != "done":
                raise RuntimeError(f"{sm.code} did not finish: {sm.state}")
        n_trials = len(store.trials())
    except BaseException:
        store.close()
        for p in (partial, Path(f"{partial}-wal"), Path(f"{partial}-shm")):
            p.unlink(missing_ok=True)
        raise
    store.close()
    for p in (target, Path(f"{target}-wal"), Path(f"{target}-shm")):
        p.unlink(missing_ok=True)
    partial.replace(target)
    wall = time.perf_counter() - wall0
    return {"path": str(target), "participants": participants, "trials": n_trials,
            "simulated_s": sim_seconds, "wall_s": wall, "worker_cpu_s": cpu,
            "parent_cpu_s": time.process_time() - cpu0,
            "us_per_tick": 1e6 * cpu / max(sim_seconds / protocol.dt, 1),
            "realtime_factor": sim_seconds / wall if wall > 0 else float("inf"),
            "workers": workers, "seed": seed, "protocol": protocol.name, "robot": robot}


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the running trials' worker processes."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(timeout=5)


def _advance(sm: SessionManager, protocol: Protocol, results: dict, extra: dict) -> int:
    """Move one participant's session on as far as the finished trials allow."""
    while sm.state != "done":
        step = sm.current_step
        if sm.state in ("familiarisation", "recorded"):
            samples = results.pop((sm.number, step.index), None)
            if samples is None:
                break
            sm.start_trial()
            sm.feed(samples, batch_size=SAMPLE_BATCH)
            sm.finish_trial({"paced": False})
            if step.trial_kind == "recorded":
                extra["block"].append(experience(samples, extra["family"]))
        elif sm.state == "questionnaire":
            sm.submit_answers(synthetic_answers(protocol, extra["block"], extra["rng"],
                                                extra["bias"]))
            extra["block"] = []
        elif sm.state == "break":
            sm.end_break()
    return sm.cursor


class _Progress:
    """A rich progress bar over trials (or nothing when ``enabled`` is False)."""

    def __init__(self, enabled: bool, total: int, participants: int):
        self.enabled = enabled
        self.total, self.participants = total, participants
        self.cursors: dict[int, int] = {}
        self.trials = 0

    def __enter__(self):
        if self.enabled:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self.bar = Progress(TextColumn("[bold]simulated study"), BarColumn(),
                                MofNCompleteColumn(), TextColumn("trials  {task.fields[info]}"),
                                TimeElapsedColumn())
            self.bar.__enter__()
            self.task = self.bar.add_task("trials", total=self.total, info="")
        return self

    def trial_done(self) -> None:
        self.trials += 1

    def update(self, cursor: int, number: int, n_steps: int) -> None:
        self.cursors[number] = cursor >= n_steps

    def refresh(self, sim_seconds: float, wall: float) -> None:
        if self.enabled:
            people = sum(self.cursors.values())
            self.bar.update(self.task, completed=self.trials,
                            info=f"{people}/{self.participants} participants done, "
                                 f"{sim_seconds / max(wall, 1e-9):.0f}x real time")

    def __exit__(self, *exc):
        if self.enabled:
            self.bar.__exit__(*exc)
