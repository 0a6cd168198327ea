"""`lqrl-study --help` says what the tool does, with examples; `--version` prints the
installed version (issue 24, item 7)."""

from importlib.metadata import version

import pytest

from app.cli.main import main


def test_help_says_what_the_tool_does_and_how_to_start(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert "LQR+L user study" in out and "OpenWrist" in out
    assert "lqrl-study serve" in out and "exit status 2" in out
    assert "cmd_*" not in out  # no note for developers


def test_version_is_the_installed_packages(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"lqrl-study {version('lqrl-study')}"
