"""A Ctrl-C is not lost while a command starts (``app.cli.main._load``) or where Python has to drop
it inside a callback (``app.cli.main.reraise_dropped_interrupts``; numba loads its kernels through
ctypes callbacks)."""

import ctypes
import signal
import sys
import time

import pytest

from app.cli import main as cli

CALLBACK = ctypes.CFUNCTYPE(None)


@pytest.fixture(autouse=True)
def ctrl_c_raises():
    """Ctrl-C handled as Python's default does (KeyboardInterrupt), whatever an earlier test in
    this process left installed (serve run in-process keeps its own handler)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _interrupted():
    raise KeyboardInterrupt


def _spin():
    deadline = time.monotonic() + 10 * cli.REDELIVER_AFTER
    while time.monotonic() < deadline:  # the main thread takes a pending interrupt here
        time.sleep(0.001)


def test_ctypes_drops_a_keyboard_interrupt_raised_in_a_callback(monkeypatch):
    dropped = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: dropped.append(u.exc_type))
    CALLBACK(_interrupted)()
    _spin()
    assert dropped == [KeyboardInterrupt]


def test_the_hook_raises_it_again_in_the_main_thread(monkeypatch):
    monkeypatch.setattr(sys, "unraisablehook", cli.reraise_dropped_interrupts)
    with pytest.raises(KeyboardInterrupt):
        CALLBACK(_interrupted)()
        _spin()


def test_other_dropped_exceptions_go_to_the_usual_hook(monkeypatch, capsys):
    monkeypatch.setattr(sys, "unraisablehook", cli.reraise_dropped_interrupts)
    CALLBACK(lambda: 1 / 0)()
    _spin()
    assert "ZeroDivisionError" in capsys.readouterr().err


def test_redelivered_into_a_callback_it_is_dropped_again_and_delivered_once_more(monkeypatch):
    """One Ctrl-C, dropped twice: the redelivery lands in a second (busy) callback, and the one
    after it reaches ordinary code."""
    dropped = []

    def hook(unraisable):
        dropped.append(unraisable.exc_type)
        cli.reraise_dropped_interrupts(unraisable)

    monkeypatch.setattr(sys, "unraisablehook", hook)
    CALLBACK(_interrupted)()
    with pytest.raises(KeyboardInterrupt):
        CALLBACK(_spin)()  # busy for longer than the redelivery: it lands in here
        _spin()
    assert dropped == [KeyboardInterrupt, KeyboardInterrupt]


def test_main_puts_the_previous_hook_back(tmp_path):
    before = sys.unraisablehook
    assert cli.main(["analyze", str(tmp_path / "missing")]) == 2
    assert sys.unraisablehook is before


PRESSED_WHILE_LOADING = """
import os, signal
os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the command's modules load
LOADED = True  # reached: the signal was handled (at the instruction after the kill) by then
"""

SWALLOWED_WHILE_LOADING = """
import os, signal
CLEARED = None
try:  # a library that clears whatever was raised in the middle of its import
    os.kill(os.getpid(), signal.SIGINT)
except BaseException as exc:
    CLEARED = exc
LOADED = True
"""


@pytest.mark.parametrize("name, source", [("pressed_while_loading", PRESSED_WHILE_LOADING),
                                          ("swallowed_while_loading", SWALLOWED_WHILE_LOADING)])
def test_ctrl_c_while_the_command_loads_is_raised_once_it_has_loaded(tmp_path, monkeypatch,
                                                                     name, source):
    (tmp_path / f"{name}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        cli._load(name)
    assert sys.modules[name].LOADED  # the import itself ran to its end
    assert getattr(sys.modules[name], "CLEARED", None) is None  # nothing raised in it to clear
    assert signal.getsignal(signal.SIGINT) is before


def test_without_ctrl_c_the_command_just_loads(tmp_path, monkeypatch):
    (tmp_path / "quiet_command.py").write_text("LOADED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert cli._load("quiet_command").LOADED


def test_ctrl_c_ignored_stays_ignored_while_the_command_loads(tmp_path, monkeypatch):
    (tmp_path / "background_command.py").write_text(PRESSED_WHILE_LOADING)
    monkeypatch.syspath_prepend(str(tmp_path))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # put back by ctrl_c_raises
    assert cli._load("background_command").LOADED
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
