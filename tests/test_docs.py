"""The documentation builds strictly and keeps its promises to a newcomer (docs/index.md).

``mkdocs build --strict`` fails on any warning: a broken link or anchor between pages, a
cross-reference to an API object that no longer exists (the method page links every equation's
function), a docstring mkdocstrings cannot render, a page left out of the navigation.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
LINK = re.compile(r"\]\(([^)#\s]+)(#[^)\s]*)?\)")


def _links(page: Path) -> set[str]:
    """The local pages a Markdown page links to, as paths relative to docs/."""
    here = page.parent.relative_to(DOCS)
    return {os.path.normpath(here / target) for target, _ in LINK.findall(page.read_text())
            if "://" not in target}


@pytest.mark.slow
@pytest.mark.timeout(600)  # ~30 s alone; minutes on a machine busy with other tests
def test_the_docs_build_strictly(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
         str(ROOT / "mkdocs.yml"), "--site-dir", str(tmp_path / "site")],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=580,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-6000:]
    index = (tmp_path / "site" / "index.html").read_text(encoding="utf-8")
    assert "Running a session" in index
    api = (tmp_path / "site" / "api" / "lqrl.html").read_text(encoding="utf-8")
    assert 'id="lqrl.learning.eq9"' in api, "the API page has no entry for Eq. 9's function"


def test_the_index_reaches_what_a_newcomer_needs_in_one_click():
    linked = _links(DOCS / "index.md")
    for page in ("guide/experimenter.md", "guide/analyst.md", "method.md",
                 "reference/protocol.md", "reference/data.md"):
        assert page in linked, f"docs/index.md does not link {page}"


def test_the_method_page_names_where_eq_2_9_and_12_live():
    text = (DOCS / "method.md").read_text(encoding="utf-8")
    for eq, function in (("Eq. 2", "analysis.cost.total_cost"), ("Eq. 9", "lqrl.learning.eq9"),
                         ("Eq. 12", "lqrl.lqr.eq12")):
        rows = [line for line in text.splitlines() if line.startswith(f"| {eq} |")]
        assert rows and function in rows[0], f"docs/method.md: no row for {eq} naming {function}"


def test_the_data_page_describes_every_stored_column():
    from hardware.control.samples import sample_dtype
    from study.store import _SCHEMA

    text = (DOCS / "reference" / "data.md").read_text(encoding="utf-8")
    for table, body in re.findall(r"CREATE TABLE (\w+) \((.*?)\n\);", _SCHEMA, flags=re.S):
        assert f"### `{table}`" in text, f"docs/reference/data.md: no section for {table}"
        for line in body.splitlines():
            column = line.strip().split(" ")[0]
            if column and column.islower() and column not in ("primary", "unique"):
                assert f"`{column}`" in text, f"docs/reference/data.md: {table}.{column}"
    for name in sample_dtype(3, 7).names:
        assert f"| `{name}` |" in text, f"docs/reference/data.md: the samples' field {name}"


def test_the_readme_is_short_and_its_doc_links_exist():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines (at most 200)"
    assert lines[2:6] == [
        "```sh",
        "python3 -m venv .venv && .venv/bin/pip install -q -e . && .venv/bin/lqrl-study serve",
        "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && "
        ".venv/bin/python -m pytest",
        "```",
    ], "README.md must start with the two commands"
    for target, _ in LINK.findall("\n".join(lines)):
        if "://" not in target:
            assert (ROOT / target).exists(), f"README.md links {target}, which does not exist"
