"""docs/design.md §2: one chain, app → benchmarks → analysis → study → hardware → person → lqrl,
each
package importing only those to its right; lint clean; no dead code."""

import ast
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
