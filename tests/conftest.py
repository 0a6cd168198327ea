"""Suite-wide collection: the tests left out of the quick loop (``python -m pytest -m "not slow"``);
and one Dask cluster per test process for the tests whose subject is not the engine itself.

A test is ``slow`` when it starts processes — ``serve`` and its controller, a real-time
controller, a Dask cluster, the CLI as a subprocess — or runs a whole simulation: seconds to
minutes each on a loaded 2-core machine (``--durations=30`` of issue 22). Whole modules are
listed here, one place for the quick loop's scope; a test module may also mark its own
(``pytest.mark.slow``), and every browser test is slow (tests/browser/br_helpers.py).
"""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

SLOW_MODULES = {
    "app/test_app_lsl_serve.py", "app/test_app_serve.py", "app/test_app_serve_ctrl_c.py",
    "app/test_cli_simulate.py", "hardware/test_hw_bench_loop.py",
    "hardware/test_hw_controller_life.py", "hardware/test_hw_realtime.py",
    "study/test_scn_section6.py", "study/test_st_crash.py", "study/test_st_engine.py",
    "study/test_st_simulated.py", "test_layering.py",
    # whole commands on a simulated study (a Dask cluster, analyze's statistics and figures,
    # serve or the CLI as a subprocess, the BIDS validator): 5-45 s a module
    "study/test_st_output_files.py", "study/test_st_engine_faults.py",
    "app/test_cli_export_bids.py", "app/test_cli_analyze_bids.py", "app/test_cli_data_folder.py",
    "analysis/test_an_report.py", "analysis/test_an_report_polish.py",
    "analysis/test_an_damaged.py", "analysis/test_an_paper_findings.py",
}
SLOW_TESTS = {
    "app/test_app_access.py::test_a_foreign_page_cannot_register_a_participant_or_press_the_estop_of_serve",
    "app/test_app_access.py::test_serve_prints_the_console_url_with_its_token_and_writes_the_token_file",
    "app/test_cli_power.py::test_simulate_runs_its_pool_on_the_engine_and_reports_it",
    "hardware/test_hw_twin.py::test_integration_matches_a_tight_ode_solution",
}
#: modules whose module-scoped fixture costs seconds (a simulated study, a local Dask engine, a
#: controller process), kept on one xdist worker each so the fixture is built once a run, not
#: once per worker that happens to draw one of their tests (``--dist loadgroup``); modules of
#: one group share what they build (test_cli_analyze_bids takes test_cli_export_bids' study)
SHARED_SETUP = {
    "app/test_cli_export_bids.py": "bids-study", "app/test_cli_analyze_bids.py": "bids-study",
    "study/test_st_output_files.py": "output-files", "study/test_st_engine.py": "local-engine",
    "hardware/test_hw_realtime.py": "realtime-process", "study/test_st_simulated.py": "simulated",
}


#: the numba kernels' modules, in stages: a stage's groups compile at once, each in a process
#: of its own, and the next stage loads them from the on-disk cache (compiled_tick calls the
#: others' kernels); cold, the groups take ~11, ~5 and ~7 s of CPU (docs/guide/contributing.md)
KERNEL_STAGES = ((("lqrl._compiled",),
                  ("hardware._compiled", "person.kernel", "hardware.control.samples")),
                 (("hardware.control.compiled_tick",),))


def _kernels_cached(module: str) -> bool:
    """Whether numba's cache (``cache=True``, beside the source) holds kernels of ``module``."""
    source = HERE.parent / (module.replace(".", "/") + ".py")
    return any((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi"))


def pytest_configure(config):
    """With xdist, the controlling process fills numba's cache before the workers start if it
    holds none of a module's kernels (a fresh clone): otherwise every worker compiles them all
    while it collects, each ~22 s of CPU, at the same moment."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    groups = [group for stage in KERNEL_STAGES for group in stage]
    if all(_kernels_cached(m) for group in groups for m in group):
        return
    for stage in KERNEL_STAGES:
        procs = [subprocess.Popen([sys.executable, "-c", f"import {', '.join(group)}"],
                                  cwd=HERE.parent) for group in stage]
        for proc in procs:
            proc.wait()  # one that fails leaves its kernels to the workers (and their errors)


def pytest_collection_modifyitems(items):
    for item in items:
        path = Path(str(item.fspath)).resolve()
        if not path.is_relative_to(HERE):
            continue
        module = path.relative_to(HERE).as_posix()
        if module in SLOW_MODULES or f"{module}::{item.originalname}" in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
        if module in SHARED_SETUP:
            item.add_marker(pytest.mark.xdist_group(SHARED_SETUP[module]))


# -- one Dask cluster for the run --------------------------------------------------------------
DASK = str(Path(sys.executable).with_name("dask"))
#: modules imported on the shared cluster's workers once, before the first test uses them (what
#: the first task on a fresh worker would otherwise import: ~7 s of every local cluster's start)
WARM = ("study.simulated", "analysis.power.estimate", "hardware.control.compiled_tick")


@pytest.fixture(scope="session")
def dask_cluster(tmp_path_factory):
    """The address of a Dask scheduler with two one-thread workers on 127.0.0.1, started as
    ``dask scheduler`` / ``dask worker`` (each in its own session) once per test process and
    warmed. A test that uses it pays neither a local cluster's start nor its imports."""
    from distributed import Client

    from study.engine import quiet_environment

    root = tmp_path_factory.mktemp("dask")
    info = root / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL,
             "start_new_session": True, "cwd": root}
    # a test process killed -9 leaves no cluster behind for long: the scheduler ends after
    # 30 min without a client, the workers soon after their scheduler; without distributed's
    # background work (the engine's QUIET: ~9 % of a core less for this cluster, all run long)
    env = {**os.environ, **quiet_environment(),
           "DASK_DISTRIBUTED__SCHEDULER__IDLE_TIMEOUT": "30 minutes"}
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(info)],
                              env=env, **quiet)]
    try:
        deadline = time.monotonic() + 120
        while not (info.exists() and info.read_text().strip()):
            assert time.monotonic() < deadline, "dask scheduler did not start"
            assert procs[0].poll() is None, "dask scheduler exited"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen(
                [DASK, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                 "--no-dashboard", "--death-timeout", "60"], env=env, **quiet))
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
            for module in WARM:
                client.run(__import__, module)
        yield address
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


@pytest.fixture
def shared_dask(dask_cluster, monkeypatch):
    """Runs without ``--workers`` or ``--scheduler`` go to the run's cluster (as a user's would
    with DASK_SCHEDULER_ADDRESS set; CLI subprocesses inherit it)."""
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", dask_cluster)
    return dask_cluster
