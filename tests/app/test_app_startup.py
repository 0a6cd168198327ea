"""The program's start-up and the garbage collector (``app.cli.startup``, ``main.entry``)."""

import gc
import subprocess
import sys
import types

import pytest

from app.cli import main as cli_main
from app.cli import startup


@pytest.fixture
def clean_collector(monkeypatch):
    """Whatever a test does to the collector and the start-up's flags is undone after it."""
    monkeypatch.setattr(startup, "program", False)
    monkeypatch.setattr(startup, "_held", False)
    yield
    gc.unfreeze()
    gc.enable()


@pytest.mark.usefixtures("clean_collector")
def test_a_command_runs_with_the_collector_on_and_the_start_up_set_aside(monkeypatch):
    seen = {}

    def run(args):
        seen["enabled"], seen["frozen"] = gc.isenabled(), gc.get_freeze_count()
        with startup.importing():  # a command's own imports: held back, then set aside
            seen["importing"] = gc.isenabled()
            _ = [[] for _ in range(1000)]  # (objects that the freeze then holds)
        seen["after"] = gc.isenabled()
        return 0

    monkeypatch.setattr(cli_main, "_load", lambda name: types.SimpleNamespace(run=run))
    startup.hold()  # as ``entry`` does
    assert not gc.isenabled()
    assert cli_main.main(["bench", "--json"]) == 0
    assert seen["enabled"] and seen["frozen"] > 0
    assert seen["importing"] is False and seen["after"] is True


@pytest.mark.usefixtures("clean_collector")
def test_called_from_other_code_main_leaves_the_collector_alone(monkeypatch):
    seen = {}

    def run(args):
        with startup.importing():
            seen["importing"] = gc.isenabled()
        return 0

    monkeypatch.setattr(cli_main, "_load", lambda name: types.SimpleNamespace(run=run))
    frozen = gc.get_freeze_count()
    assert cli_main.main(["bench", "--json"]) == 0
    assert seen["importing"] is True and gc.isenabled() and gc.get_freeze_count() == frozen


def test_the_program_ends_with_its_commands_exit_code(tmp_path):
    """``entry``: a command's error, then the program's end (after ``startup.at_exit``)."""
    done = subprocess.run([sys.executable, "-m", "app.cli.main", "analyze", str(tmp_path)],
                          capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("lqrl-study: error:") and len(done.stderr.splitlines()) == 1
