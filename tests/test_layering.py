"""docs/design.md §2: one chain, app → benchmarks → analysis → study → hardware → person → lqrl,
each
package importing only those to its right; lint clean; no dead code."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lqrl", "person", "hardware", "study", "app", "analysis", "benchmarks")
ALLOWED = {
    "lqrl": set(),
    "person": {"lqrl"},
    "hardware": {"person", "lqrl"},
    "study": {"hardware", "person", "lqrl"},
    "analysis": {"study", "hardware", "person", "lqrl"},
    "benchmarks": {"study", "hardware", "person", "lqrl", "analysis"},
    "app": {"study", "hardware", "person", "lqrl", "analysis", "benchmarks"},
}


def _imports(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0]


@pytest.mark.parametrize("package", PACKAGES)
def test_dependencies_point_one_way(package):
    bad = []
    for path in (ROOT / package).rglob("*.py"):
        for name in _imports(path):
            if name in PACKAGES and name != package and name not in ALLOWED[package]:
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "\n".join(bad)


def test_lint_is_clean():
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", str(ROOT)],
        capture_output=True, text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_no_dead_code():
    """vulture finds nothing it is 80 % sure is unused, in the product and the tests."""
    import subprocess
    import sys

    folders = [str(ROOT / name) for name in (*PACKAGES, "tests")]
    result = subprocess.run([sys.executable, "-m", "vulture", "--min-confidence", "80",
                             *folders], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


#: what only the adapters may touch: viser's internals (and websockets' inside viser's server),
#: distributed's internals, numba's private options (app/web/viser_adapter.py,
#: study/dask_adapter.py, hardware/numba_adapter.py)
ADAPTERS = {"app/web/viser_adapter.py", "study/dask_adapter.py", "hardware/numba_adapter.py"}
INTERNALS = re.compile("|".join((
    r"\._websock", r"\._impl\b", r"\b_messages\b", r"_handle_incoming_message",
    r"_subclass_from_type_string", r"_background_event_loop", r"_broadcast_buffer",
    r"_client_state_from_id", r"_live_connections", r"\.message_buffer", r"generator_cursors",
    r"message_event", r"websockets\.asyncio\.server", r"close_nannies", r"cluster\.sync",
    r"cluster\.workers", r"scheduler\.identity", r"scheduler\.address",
    r"(from|import) distributed\.(comm|security)", r"get_connection_args", r"\b_nrt\b")))


def test_third_party_internals_only_in_their_adapters():
    """A private part of viser, websockets, distributed or numba is used in its adapter only,
    where the contract tests check it (tests/app/test_viser_adapter_contract.py,
    tests/study/test_dask_adapter_contract.py, tests/hardware/test_numba_adapter_contract.py)."""
    bad = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            name = path.relative_to(ROOT).as_posix()
            if name in ADAPTERS:
                continue
            for number, line in enumerate(path.read_text().splitlines(), 1):
                bad += [f"{name}:{number}: {m.group()}" for m in INTERNALS.finditer(line)]
    assert not bad, "outside the adapters:\n" + "\n".join(bad)
