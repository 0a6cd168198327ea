"""The Dask engine: tasks in, (key, result) out; seeds that do not depend on the workers.

Ctrl-C and kill -9 of a whole run are in tests/app/test_cli_simulate_study.py.
"""

import math
import operator
from pathlib import Path

import pytest

from lqrl.errors import Fault, InputError
from study import engine as engine_module
from study.engine import QUIET, Engine, quiet_environment
from study.simulated import pool_jobs, run_pool_participant


@pytest.fixture(scope="module")
def engine():
    with Engine(workers=2) as e:
        yield e


def test_a_local_engine_reports_its_scheduler_and_workers(engine):
    assert engine.info["workers"] == 2
    assert engine.info["scheduler"].startswith("tcp://127.0.0.1:")  # loopback only


def _quiet_settings():
    import dask

    return {key: dask.config.get(key) for key in QUIET}


def test_the_local_cluster_runs_without_distributeds_background_work(engine):
    """The workers run with their profiler off and their monitors slowed (``QUIET``), and
    the settings do not stay in this process's configuration after the cluster's start."""
    for settings in engine.client.run(_quiet_settings).values():
        assert settings == QUIET
    assert _quiet_settings()["distributed.worker.profile.enabled"] is True  # Dask's default


def test_quiet_environment_spells_the_settings_as_dask_reads_them():
    import dask

    read = dask.config.collect_env(quiet_environment())  # what `dask worker` would load
    assert {key: dask.config.get(key, config=read) for key in QUIET} == QUIET
    guide = (Path(__file__).resolve().parents[2] / "docs/guide/planning.md").read_text()
    for name, value in quiet_environment().items():  # the guide's export line says the same
        assert f"{name}={value}" in guide


def test_map_yields_every_key_with_its_result_and_counts_finished_tasks(engine):
    seen = []
    out = dict(engine.map(operator.neg, [3, 1, 2], keys=["a", "b", "c"],
                          on_done=lambda done, total: seen.append((done, total))))
    assert out == {"a": -3, "b": -1, "c": -2}
    assert seen == [(0, 3), (1, 3), (2, 3), (3, 3)]
    assert dict(engine.map(operator.neg, [5, 6])) == {0: -5, 1: -6}  # keys: positions


def test_the_same_items_twice_are_run_twice_not_taken_from_a_cache(engine):
    assert sorted(r for _, r in engine.map(operator.neg, [1, 1, 1])) == [-1, -1, -1]


def test_a_failed_task_raises_its_error_in_the_caller(engine):
    with pytest.raises(ValueError, match="math domain error"):
        list(engine.map(math.sqrt, [4.0, -1.0]))
    assert dict(engine.map(math.sqrt, [9.0])) == {0: 3.0}  # the engine is still usable


def test_people_get_one_line_errors_for_a_bad_scheduler(monkeypatch):
    with pytest.raises(InputError, match="tcp://HOST:PORT"):
        Engine(scheduler="127.0.0.1:8786").__enter__()
    with pytest.raises(InputError, match="local cluster"):
        Engine(workers=2, scheduler="tcp://127.0.0.1:1")
    monkeypatch.setattr(engine_module, "CONNECT_TIMEOUT", 1.0)
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:1")  # nothing listens there
    with pytest.raises(Fault, match="cannot reach the Dask scheduler at tcp://127.0.0.1:1"):
        with Engine():  # entering is what fails
            pass


def test_workers_asked_for_beat_a_scheduler_in_the_environment(monkeypatch):
    """``--workers N`` is a local cluster of N even with DASK_SCHEDULER_ADDRESS set (the
    explicit flag wins; without it the environment's scheduler is used)."""
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:1")  # nothing listens there
    assert Engine(workers=1).scheduler is None
    assert Engine().scheduler == "tcp://127.0.0.1:1"


def test_pool_jobs_hold_the_recorded_trials_with_the_seeds_of_the_full_plan(tiny_protocol):
    recorded = pool_jobs(tiny_protocol, 2, seed=7)
    every = pool_jobs(tiny_protocol, 2, seed=7, every_trial=True)
    for r, e in zip(recorded, every, strict=True):
        assert r.seed == e.seed and {t.kind for t in r.trials} == {"recorded"}
        assert r.trials == tuple(t for t in e.trials if t.kind == "recorded")
        assert len(e.trials) > len(r.trials)
    assert recorded[0].seed != recorded[1].seed
    assert pool_jobs(tiny_protocol, 2, seed=8)[0].seed != recorded[0].seed
    with pytest.raises(InputError, match="robot"):
        pool_jobs(tiny_protocol, 2, seed=7, robot="arm")


def _by_participant(results):
    return {number: [(info["step"], info["seed"], s.tobytes()) for info, s in trials]
            for number, trials in results}


def test_results_do_not_depend_on_the_number_of_workers(tiny_protocol, engine):
    jobs = pool_jobs(tiny_protocol, 3, seed=11)
    keys = [j.number for j in jobs]
    on_two = _by_participant(engine.map(run_pool_participant, jobs, keys=keys))
    with Engine(workers=1) as one:
        on_one = _by_participant(one.map(run_pool_participant, jobs, keys=keys))
    assert on_two == on_one
    assert len({trials[0][2] for trials in on_one.values()}) == 3  # three different people


def test_a_pool_participant_reports_what_each_trial_was(tiny_protocol):
    (job,) = pool_jobs(tiny_protocol, 1, seed=3)
    trials = run_pool_participant(job)
    assert [info["step"] for info, _ in trials] == [t.step for t in job.trials]
    info, samples = trials[0]
    spec = job.trials[0].spec
    assert info["theta_star"] == spec.theta_star and info["family"] == tiny_protocol.family
    assert info["strategy"] in tiny_protocol.strategies and info["kind"] == "recorded"
    assert len(samples) == round(tiny_protocol.duration / tiny_protocol.dt)


def _pid(_item):
    import os

    return os.getpid()


def test_a_local_cluster_of_threads_runs_the_tasks_in_this_process(tiny_protocol, engine):
    """``threads=True``: the workers are threads of this process (no fork server, no worker
    process, results handed over as they are), with the same results as worker processes."""
    import os

    import psutil

    jobs = pool_jobs(tiny_protocol, 3, seed=11)
    keys = [j.number for j in jobs]
    children = {p.pid for p in psutil.Process().children(recursive=True)}
    with Engine(workers=2, threads=True, preload=["study.simulated"]) as threads:
        assert threads.in_process and not engine.in_process
        assert threads.info["workers"] == 2
        assert threads.info["scheduler"].startswith("inproc://")  # no socket at all
        assert {pid for _, pid in threads.map(_pid, range(4))} == {os.getpid()}
        assert {p.pid for p in psutil.Process().children(recursive=True)} == children
        in_threads = _by_participant(threads.map(run_pool_participant, jobs, keys=keys))
    assert in_threads == _by_participant(engine.map(run_pool_participant, jobs, keys=keys))


def test_a_cluster_by_address_is_never_in_process(monkeypatch):
    monkeypatch.delenv(engine_module.ADDRESS_VARIABLE, raising=False)
    assert not Engine(scheduler="tcp://127.0.0.1:1", threads=True).in_process


def test_the_compiled_trial_lets_other_threads_run():
    """A simulated participant's trial runs in ``run_ticks`` without the GIL, so the threads of
    a local cluster run trials side by side (the speed is benchmarks/compiled_tick.py's)."""
    from hardware.control import compiled_tick

    assert compiled_tick.run_ticks.targetoptions["nogil"] is True
