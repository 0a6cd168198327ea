"""Power analysis of the study's design: how many participants a lab needs (issue 14).

For each number of participants N, ``sims`` datasets are drawn from a source of effects and
every test that ``lqrl-study analyze`` reports is run on each of them by the vectorised code of
``analysis.power.anova`` (tested equal to ``analysis.stats``); a test's power is the fraction of
datasets in which ``analyze`` would report it significant, with its Monte Carlo standard error
√(p̂ (1 − p̂) / K).

The decision rule is ``stats.analyze_measure``'s, applied per dataset:

- the two-way RM-ANOVA effects (strategy, task, strategy:task): significant by their
  Greenhouse-Geisser corrected p < α (``correction="none"``: the uncorrected p);
- only when the interaction is significant: the simple effects of strategy within each task
  (one-way RM-ANOVAs, GG-corrected) and the paired t-tests within each task, Holm-corrected
  over that task's pairs — so their power is P(interaction and the test significant);
- otherwise (task "all"): the paired t-tests of the strategies' means over the tasks,
  Holm-corrected over those pairs.

A test counts as significant whatever the sign of its difference, as in ``analyze``. The same
seed gives the same datasets, and datasets at one N do not depend on the other N asked for.

Sources of the effects:

- ``design_source``: cell means, SDs and correlations of one measure (as Superpower's
  ``ANOVA_design``), multivariate normal;
- ``study_source``: a pilot or finished study folder read by ``analysis.load`` (the same
  exclusions as ``analyze``): per measure the observed cell means and covariance
  (multivariate normal), or with ``resample`` a bootstrap of whole participants;
- ``simulated_source``: simulated participants run through the protocol's recorded trials on
  the twin (one engine task each), reduced to the per-cell measures, then bootstrapped.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import AfterValidator, Field, ValidationInfo, model_validator

from analysis import metrics, stats
from analysis.pipeline import ANOVA_MEASURES
from analysis.power.anova import MeasureTests, measure_tests
from lqrl import config
from lqrl.config import Refused, Table, either, shown
from lqrl.errors import InputError

#: datasets per chunk of work (one progress step; one engine task when run on the engine)
CHUNK = 250
MIN_N = 3  # the RM-ANOVA's Mauchly test needs N − 1 >= 2 (analysis.load.MIN_PARTICIPANTS)
CORRECTIONS = ("gg", "none")
IN_PROCESS = {"scheduler": "in-process", "workers": 1}

# --- the bounds of a power analysis that can run ---------------------------------------------
#: N per dataset: a within-participants robot study of more is beyond any lab, and a chunk of
#: CHUNK datasets at N holds CHUNK·N·cells numbers several times over (``chunk_bytes``)
MAX_N = 1000
#: datasets per N: the Monte Carlo SE is then below 0.0016 (√(.25/K)); 1e5 × 5 N take minutes
MAX_SIMS = 100_000
MAX_LEVELS = 12  # strategies, tasks of a design file (as study.protocol's MAX_TASKS)
#: |value| of a design's means and sds: the tests square sums of them, which must stay finite
MAX_MAGNITUDE = 1e100
#: one chunk's arrays in memory (``chunk_bytes``)
MAX_CHUNK_BYTES = 2**30
#: how many (K, N, cells) float64 arrays a chunk's tests hold at once at their peak (the draw,
#: its contrast scores and deviations): 3.0 measured (tracemalloc, the 3 × 3 example design,
#: N = 100 and 400), one more as a margin
WORK_COPIES = 4
#: the aggregate rows' task: the pairwise tests over all tasks (a design may not name a task so)
ALL_TASKS = "all"


# --- sources of the effects -----------------------------------------------------------------


@dataclass
class Normal:
    """Multivariate normal cells: per measure a mean (T, S) and a covariance (T·S, T·S),
    cells task-major."""

    strategies: list[str]
    tasks: list[str]
    means: dict[str, np.ndarray]
    covs: dict[str, np.ndarray]
    about: dict = field(default_factory=dict)

    def __post_init__(self):
        self._factors = {m: _factor(c, m) for m, c in self.covs.items()}

    @property
    def measures(self) -> list[str]:
        return list(self.means)

    def draw(self, rng: np.random.Generator, k: int, n: int) -> dict[str, np.ndarray]:
        t, s = len(self.tasks), len(self.strategies)
        out = {}
        for m in self.measures:
            z = rng.standard_normal((k, n, t * s))
            out[m] = (z @ self._factors[m].T).reshape(k, n, t, s) + self.means[m]
        return out


def _factor(cov: np.ndarray, what: str) -> np.ndarray:
    """L with L Lᵀ = cov, for a positive semi-definite cov (eigen-decomposition: a singular
    covariance, e.g. from fewer participants than cells, is allowed)."""
    try:
        w, v = np.linalg.eigh(cov)
    except np.linalg.LinAlgError:
        raise InputError(f"{what}: the covariance (sd and r) has no eigen-decomposition; "
                         "check sd and r") from None
    if w.min() < -1e-9 * max(w.max(), 1e-300):
        raise InputError(f"{what}: the covariance (sd and r) is not positive semi-definite; "
                         "check the correlation matrix r")
    return v * np.sqrt(np.clip(w, 0.0, None))


@dataclass
class Bootstrap:
    """Whole participants drawn with replacement from a pool: per measure (P, T, S)."""

    strategies: list[str]
    tasks: list[str]
    pool: dict[str, np.ndarray]
    about: dict = field(default_factory=dict)

    @property
    def measures(self) -> list[str]:
        return list(self.pool)

    def draw(self, rng: np.random.Generator, k: int, n: int) -> dict[str, np.ndarray]:
        size = next(iter(self.pool.values())).shape[0]
        idx = rng.integers(0, size, size=(k, n))  # one draw of people for every measure
        return {m: cells[idx] for m, cells in self.pool.items()}


def _names(names: list[str], info: ValidationInfo) -> list[str]:
    """A design's strategies or tasks: 2 to MAX_LEVELS distinct names of plain text."""
    if (not 2 <= len(names) <= MAX_LEVELS or len(set(names)) != len(names)
            or not all(x.strip() and x.isprintable() and len(x) <= 64 for x in names)):
        raise Refused(f"expected a list of at least 2 distinct names (at most {MAX_LEVELS}, "
                      f"plain text of at most 64 characters), got {shown(names)}")
    if info.field_name == "tasks" and ALL_TASKS in names:
        raise Refused(f"{ALL_TASKS!r} names the rows over all tasks; call the task something "
                      "else")
    return names


def _magnitude(x: float) -> float:
    if abs(x) > MAX_MAGNITUDE:
        raise Refused(f"expected a number within ±{MAX_MAGNITUDE:g}, got {x:g}")
    return x


def _correlation(r: float) -> float:
    if abs(r) > 1:
        raise Refused(f"correlations must be within [-1, 1], got {r:g}")
    return r


Names = Annotated[list[str], AfterValidator(_names)]
Number = Annotated[float, AfterValidator(_magnitude)]
Row = list[Number]
PerTask = dict[str, Row]  # one row per task, values in the order of the strategies


class Design(Table):
    """A design file (TOML, as Superpower's ``ANOVA_design``), see ``design_source``."""

    measure: Annotated[str, Field(min_length=1, max_length=64)] = "measure"
    strategies: Names
    tasks: Names
    sd: either(lambda v: "table" if isinstance(v, dict) else "number",
               number=Annotated[Number, Field(gt=0)], table=PerTask)
    r: either(lambda v: "matrix" if isinstance(v, list) else "number",
              number=Annotated[Number, AfterValidator(_correlation)], matrix=list[Row])
    means: PerTask

    @model_validator(mode="after")
    def _shapes(self):
        if not (self.measure.strip() and self.measure.isprintable()):
            raise Refused(f"must be a name (plain text, at most 64 characters), got "
                          f"{shown(self.measure)}", "measure")
        self._per_task(self.means, "means")
        if isinstance(self.sd, dict):
            self._per_task(self.sd, "sd")
            for task, row in self.sd.items():
                if min(row) <= 0:
                    raise Refused(f"must be > 0, got {shown(row)}", "sd", task)
        cells = len(self.tasks) * len(self.strategies)
        if isinstance(self.r, list):
            if len(self.r) != cells or any(len(row) != cells for row in self.r):
                raise Refused(f"as a matrix needs {cells} rows of {cells} numbers (cells "
                              f"task-major), got {len(self.r)} rows", "r")
            r = np.asarray(self.r)
            if not (np.allclose(r, r.T) and np.allclose(np.diag(r), 1.0)):
                raise Refused("must be symmetric with ones on the diagonal", "r")
            if np.any(np.abs(r) > 1):
                raise Refused("correlations must be within [-1, 1]", "r")
        return self

    def _per_task(self, table: dict, key: str) -> None:
        if set(table) != set(self.tasks):
            raise Refused(f"needs one row per task ({', '.join(self.tasks)}), got "
                          f"{shown(sorted(table))}", key)
        for task, row in table.items():
            if len(row) != len(self.strategies):
                raise Refused(f"expected {len(self.strategies)} finite numbers within "
                              f"±{MAX_MAGNITUDE:g} (one per strategy: "
                              f"{', '.join(self.strategies)}), got {shown(row)}", key, task)

    def source(self, file: str) -> Normal:
        """The design's multivariate normal cells (task-major): cov = r ⊙ sd sdᵀ."""
        cells = len(self.tasks) * len(self.strategies)

        def per_task(table: dict) -> np.ndarray:  # (T, S) in the order of tasks, strategies
            return np.array([table[t] for t in self.tasks], dtype=float)

        sd = (per_task(self.sd).ravel() if isinstance(self.sd, dict)
              else np.full(cells, self.sd))
        if isinstance(self.r, list):
            r = np.array(self.r, dtype=float)
        else:
            r = np.full((cells, cells), self.r)
            np.fill_diagonal(r, 1.0)
        return Normal(list(self.strategies), list(self.tasks),
                      {self.measure: per_task(self.means)}, {self.measure: r * np.outer(sd, sd)},
                      about={"kind": "design", "file": file, "model": "multivariate normal"})


def design_source(path: str | Path) -> Normal:
    """A design file (TOML, as Superpower's ``ANOVA_design``): measure, strategies, tasks,
    ``sd`` (a number, or a [sd] table like [means]), ``r`` (a number, or a T·S × T·S matrix
    in task-major cell order) and [means] (one row per task, in the order of strategies)."""
    return config.load(Design, path, "design").source(str(path))


def _cells(trials, measure: str, strategies, tasks) -> np.ndarray:
    """(P, T, S) per-participant cells of one measure from a trials table."""
    wide = trials.pivot(index="participant", columns=["task", "strategy"], values=measure)
    cols = [(t, s) for t in tasks for s in strategies]
    return wide[cols].to_numpy(float).reshape(len(wide), len(tasks), len(strategies))


def study_source(data_dir: str | Path, resample: bool = False,
                 skip_damaged: bool = False) -> Normal | Bootstrap:
    """The effects observed in a study folder (``analysis.load``: same files, attempts and
    listwise exclusions as ``analyze``; ``skip_damaged`` as its --skip-damaged)."""
    from analysis.load import load_study

    study = load_study(data_dir, skip_damaged=skip_damaged)
    pool = {m: _cells(study.trials, m, study.strategies, study.tasks) for m in ANOVA_MEASURES}
    about = {"kind": "study", "folder": str(data_dir),
             "participants": len(study.participants), "excluded": study.excluded,
             "synthetic": study.synthetic,
             "model": "bootstrap of whole participants" if resample
             else "multivariate normal (observed cell means and covariance)"}
    if resample:
        return Bootstrap(study.strategies, study.tasks, pool, about)
    flat = {m: c.reshape(len(c), -1) for m, c in pool.items()}
    return Normal(study.strategies, study.tasks, {m: c.mean(axis=0) for m, c in pool.items()},
                  {m: np.cov(f, rowvar=False) for m, f in flat.items()}, about)


def pool_measures(job, *, Q, R, threshold: float) -> dict[str, dict]:
    """Engine task: one simulated pool participant's recorded trials, reduced to the per-cell
    measures {measure: {(task, strategy): value}} (``analysis.metrics``)."""
    from study.simulated import run_pool_participant

    out: dict[str, dict] = {m: {} for m in ANOVA_MEASURES}
    for info, samples in run_pool_participant(job):
        m = metrics.trial_measures(samples, Q=Q, R=R, threshold=threshold,
                                   theta_star=info["theta_star"])
        for name in ANOVA_MEASURES:
            out[name][(info["task"], info["strategy"])] = m[name]
    return out


def simulated_source(protocol, pool: int, seed: int, engine,
                     on_done: Callable[[int, int], None] | None = None,
                     person: dict | None = None) -> Bootstrap:
    """A pool of ``pool`` simulated participants (the protocol's recorded trials on the twin),
    one engine task each; those with an undefined measure are excluded, as ``analyze`` does.
    ``person`` changes the population they come from ({trait: (median, σ)}, as
    ``study.simulated.pool_jobs``)."""
    from study.simulated import pool_jobs

    strategies, tasks = list(protocol.strategies), list(protocol.recorded_tasks)
    jobs = pool_jobs(protocol, pool, seed, robot="twin", person=person)
    fn = functools.partial(pool_measures, Q=np.asarray(protocol.Q), R=np.asarray(protocol.R),
                           threshold=float(protocol.interaction_threshold))
    rows = dict(engine.map(fn, jobs, on_done=on_done))
    people = []
    for key in sorted(rows):
        cells = np.array([[[rows[key][m].get((t, s), math.nan) for s in strategies]
                           for t in tasks] for m in ANOVA_MEASURES])
        people.append(cells)
    cube = np.stack(people)  # (P, M, T, S)
    keep = np.isfinite(cube).all(axis=(1, 2, 3))
    if keep.sum() < MIN_N:
        raise InputError(f"only {int(keep.sum())} of {pool} simulated participants have every "
                         f"measure defined; at least {MIN_N} are needed (raise --pool)")
    about = {"kind": "simulate", "protocol": protocol.name, "pool": pool, "seed": seed,
             "excluded": int((~keep).sum()), "robot": "twin",
             "model": "bootstrap of whole simulated participants",
             "person": {name: list(change) for name, change in jobs[0].person}}
    return Bootstrap(strategies, tasks,
                     {m: cube[keep, i] for i, m in enumerate(ANOVA_MEASURES)}, about)


# --- the decision rule and the power ---------------------------------------------------------


@dataclass
class Decisions:
    """What ``analyze`` would report significant in each dataset (boolean arrays)."""

    anova: dict[str, np.ndarray]  # effect -> (K,)
    simple: np.ndarray  # (K, T)
    within: np.ndarray  # (K, T, P)
    marginal: np.ndarray  # (K, P)


def decide(tests: MeasureTests, alpha: float = stats.ALPHA,
           correction: str = "gg") -> Decisions:
    """``stats.analyze_measure``'s rule (see the module docstring) on every dataset."""
    def significant(ft) -> np.ndarray:
        return (ft.p_gg if correction == "gg" else ft.p) < alpha

    anova = {name: significant(ft) for name, ft in tests.anova.items()}
    inter = anova["strategy:task"]
    simple = np.stack([significant(ft) for ft in tests.simple], axis=1) & inter[:, None]
    within = (tests.p_holm_within < alpha) & inter[:, None, None]
    marginal = (tests.p_holm_marginal < alpha) & ~inter[:, None]
    return Decisions(anova, simple, within, marginal)


def pair_indices(strategies: list[str]) -> list[tuple[str, str, int, int]]:
    """``stats.comparison_pairs`` (the same pairs, in the same order) with level indices."""
    return [(a, b, strategies.index(a), strategies.index(b))
            for a, b in stats.comparison_pairs(strategies)]


def _seed(seed: int, n: int, chunk: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, n, chunk]))


def count_chunk(source, n: int, size: int, rng_seed: tuple[int, int, int], alpha: float,
                correction: str) -> dict[str, dict[str, np.ndarray]]:
    """One chunk of work: ``size`` datasets of ``n`` participants, tested and decided;
    returns per measure the counts of significant datasets."""
    seed, n_key, chunk = rng_seed
    data = source.draw(_seed(seed, n_key, chunk), size, n)
    pairs = [(i, j) for _, _, i, j in pair_indices(source.strategies)]
    out = {}
    for m, Y in data.items():
        d = decide(measure_tests(Y, pairs), alpha, correction)
        out[m] = {"anova": np.array([d.anova[e].sum() for e in ("strategy", "task",
                                                                 "strategy:task")]),
                  "simple": d.simple.sum(axis=0), "within": d.within.sum(axis=0),
                  "marginal": d.marginal.sum(axis=0)}
    return out


def check_settings(participants, sims: int, alpha: float, target: float,
                   correction: str) -> list[int]:
    """The N to evaluate, sorted and distinct; InputError for a value a person got wrong."""
    ns = sorted(set(int(n) for n in participants))
    if not ns or ns[0] < MIN_N:
        raise InputError(f"--participants: every N must be >= {MIN_N} (the RM-ANOVA's "
                         f"sphericity test needs it), got {shown(list(participants))}")
    if ns[-1] > MAX_N:
        need = float(chunk_bytes(min(ns[-1], 10**100), 9) // 2**30)
        raise InputError(f"--participants: every N must be <= {MAX_N}, got {shown(ns[-1])} "
                         f"(a chunk of {CHUNK} datasets of the paper's 3 × 3 design would need "
                         f"{need:,.0f} GiB)" if need < 1e6 else f"{need:.1e} GiB)")
    if len(ns) > 50:
        raise InputError(f"--participants: at most 50 values of N, got {len(ns)}")
    if sims < 1:
        raise InputError(f"--sims must be >= 1, got {sims}")
    if sims > MAX_SIMS:
        raise InputError(f"--sims must be <= {MAX_SIMS:,} datasets per N (Monte Carlo SE "
                         f"< 0.0016 already), got {shown(sims)}")
    if not 0 < alpha < 1:
        raise InputError(f"--alpha must be between 0 and 1, got {alpha}")
    if not 0 < target < 1:
        raise InputError(f"--target must be between 0 and 1, got {target}")
    if correction not in CORRECTIONS:
        raise InputError(f"--correction must be one of {', '.join(CORRECTIONS)}")
    return ns


def chunk_bytes(n: int, cells: int) -> int:
    """Memory one chunk's tests hold: ``WORK_COPIES`` arrays of CHUNK × n × cells float64."""
    return WORK_COPIES * CHUNK * n * cells * 8


def check_source(source, participants) -> None:
    """InputError when one chunk at the largest N would not fit in ``MAX_CHUNK_BYTES``."""
    n = max(participants)
    cells = len(source.tasks) * len(source.strategies)
    if chunk_bytes(n, cells) > MAX_CHUNK_BYTES:
        raise InputError(f"--participants: N = {n} with {cells} cells would need "
                         f"{chunk_bytes(n, cells) / 2**30:,.1f} GiB per chunk of {CHUNK} "
                         f"datasets; at most {MAX_CHUNK_BYTES / 2**30:g} GiB: ask for fewer")


def power_analysis(source, participants, sims: int = 1000, seed: int = 0,
                   alpha: float = stats.ALPHA, target: float = 0.8, correction: str = "gg",
                   engine=None, on_done: Callable[[int, int], None] | None = None) -> dict:
    """The power of every test ``analyze`` reports, for each N: the power.json dict.

    The work is cut into chunks of ``CHUNK`` datasets at one N; with an ``engine``
    (``study.engine.Engine``) each chunk is one engine task, otherwise they run here, one after
    the other. ``on_done(chunks_done, chunks_total)`` follows the finished chunks.
    """
    ns = check_settings(participants, sims, alpha, target, correction)
    check_source(source, ns)
    t0 = time.perf_counter()
    chunks = [(n, size, (seed, n, c)) for n in ns for c in range(math.ceil(sims / CHUNK))
              for size in [min(CHUNK, sims - c * CHUNK)]]
    fn = functools.partial(_count, source=source, alpha=alpha, correction=correction)
    if engine is not None:
        finished = engine.map(fn, chunks, on_done=on_done)
    else:
        finished = _in_process(fn, chunks, on_done)
    totals: dict[int, dict] = {}
    for key, counts in finished:
        n = chunks[key][0]
        for m, parts in counts.items():
            acc = totals.setdefault(n, {}).setdefault(m, dict.fromkeys(parts, 0))
            for k, v in parts.items():
                acc[k] = acc[k] + v
    seconds = time.perf_counter() - t0
    res = {"participants": ns, "sims": sims, "seed": seed, "alpha": alpha, "target": target,
           "correction": correction, "strategies": source.strategies, "tasks": source.tasks,
           "source": source.about, "measures": {},
           "engine": engine.info if engine is not None else dict(IN_PROCESS),
           "seconds": seconds, "seconds_per_dataset": seconds / (sims * len(ns))}
    for m in source.measures:
        res["measures"][m] = _measure_result([totals[n][m] for n in ns], ns, sims, target,
                                             source.strategies, source.tasks)
    return res


def _count(chunk, *, source, alpha, correction):
    n, size, rng_seed = chunk
    return count_chunk(source, n, size, rng_seed, alpha, correction)


def _in_process(fn, items, on_done):
    """``Engine.map``'s contract, here: (position, result) per item, ``on_done`` after each."""
    if on_done is not None:
        on_done(0, len(items))
    for i, item in enumerate(items):
        yield i, fn(item)
        if on_done is not None:
            on_done(i + 1, len(items))


def _curve(counts, sims: int, ns: list[int], target: float) -> dict:
    power = [float(c) / sims for c in counts]
    return {"power": power, "mcse": [math.sqrt(p * (1 - p) / sims) for p in power],
            "smallest_n": next((n for n, p in zip(ns, power, strict=True) if p >= target),
                               None)}


def _measure_result(per_n: list[dict], ns, sims, target, strategies, tasks) -> dict:
    effects = ("strategy", "task", "strategy:task")
    anova = {e: _curve([c["anova"][i] for c in per_n], sims, ns, target)
             for i, e in enumerate(effects)}
    simple = {t: _curve([c["simple"][i] for c in per_n], sims, ns, target)
              for i, t in enumerate(tasks)}
    posthoc = []
    pairs = pair_indices(strategies)
    for i, t in enumerate(tasks):
        for j, (a, b, _, _) in enumerate(pairs):
            posthoc.append({"task": t, "A": a, "B": b,
                            **_curve([c["within"][i, j] for c in per_n], sims, ns, target)})
    for j, (a, b, _, _) in enumerate(pairs):
        posthoc.append({"task": ALL_TASKS, "A": a, "B": b,
                        **_curve([c["marginal"][j] for c in per_n], sims, ns, target)})
    return {"anova": {e: v["power"] for e, v in anova.items()},
            "simple_effects": {t: v["power"] for t, v in simple.items()},
            "posthoc": posthoc,
            "anova_mcse": {e: v["mcse"] for e, v in anova.items()},
            "simple_effects_mcse": {t: v["mcse"] for t, v in simple.items()},
            "smallest_n": {"anova": {e: v["smallest_n"] for e, v in anova.items()},
                           "simple_effects": {t: v["smallest_n"] for t, v in simple.items()}}}
