"""Suite-wide collection: the tests left out of the quick loop (``python -m pytest -m "not slow"``).

A test is ``slow`` when it starts processes — ``serve`` and its controller, a real-time
controller, a Dask cluster, the CLI as a subprocess — or runs a whole simulation: seconds to
minutes each on a loaded 2-core machine (``--durations=30`` of issue 22). Whole modules are
listed here, one place for the quick loop's scope; a test module may also mark its own
(``pytest.mark.slow``), and every browser test is slow (tests/browser/br_helpers.py).
"""

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

SLOW_MODULES = {
    "app/test_app_lsl_serve.py", "app/test_app_serve.py", "app/test_app_serve_ctrl_c.py",
    "app/test_cli_simulate.py", "hardware/test_hw_bench_loop.py",
    "hardware/test_hw_controller_life.py", "hardware/test_hw_realtime.py",
    "study/test_scn_section6.py", "study/test_st_crash.py", "study/test_st_engine.py",
    "study/test_st_simulated.py", "test_layering.py",
}
SLOW_TESTS = {
    "app/test_app_access.py::test_a_foreign_page_cannot_register_a_participant_or_press_the_estop_of_serve",
    "app/test_app_access.py::test_serve_prints_the_console_url_with_its_token_and_writes_the_token_file",
    "app/test_cli_power.py::test_simulate_runs_its_pool_on_the_engine_and_reports_it",
    "hardware/test_hw_twin.py::test_integration_matches_a_tight_ode_solution",
}


def pytest_collection_modifyitems(items):
    for item in items:
        path = Path(str(item.fspath)).resolve()
        if not path.is_relative_to(HERE):
            continue
        module = path.relative_to(HERE).as_posix()
        if module in SLOW_MODULES or f"{module}::{item.originalname}" in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
