"""Ctrl-C in the terminal that runs ``lqrl-study serve`` (issue 11), through a real
pseudo-terminal: the terminal sends SIGINT to serve's whole process group, the controller
process included. At any moment — idle, mid-trial, during start-up — serve stops promptly
(within STOP_WITHIN, a bound no loaded machine misses; how fast is benchmarks/stopping.py's
figure), with no traceback, no controller restart, the robot released by the controller, a
running trial stored aborted "stopped by the experimenter", and the documented exit status
(0 once serving, 130 during start-up).
"""

import os
import pty
import select
import signal
import sys
import time
from pathlib import Path

import pytest
from app_helpers import free_port, short_protocol

from study.store import Store

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SERVE = ROOT / ".venv" / "bin" / "lqrl-study"

pytestmark = pytest.mark.skipif(not SERVE.exists(), reason="needs the venv's lqrl-study")
STOP_WITHIN = 120.0  # s: "stops promptly" on any machine (quiet: 0.3-0.7 s; at a load of 27 on
# 2 cores a Ctrl-C while loading waits some 30-60 s for the imports to finish)


class Terminal:
    """A command on its own pseudo-terminal (its controlling terminal, as in a shell)."""

    def __init__(self, argv):
        self.pid, self.fd = pty.fork()
        if self.pid == 0:  # the child: the pty's slave is its controlling terminal
            try:
                # a shell's foreground job: Ctrl-C not ignored, even when these tests run from
                # a background job (whose commands start with SIGINT ignored)
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                os.chdir(ROOT)
                os.execv(argv[0], argv)
            finally:
                os._exit(127)
        self.out = b""
        self.status = None

    def _read(self, timeout) -> None:
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if ready:
            try:
                self.out += os.read(self.fd, 65536)
            except OSError:  # the other side closed
                time.sleep(timeout)

    def _reap(self) -> bool:
        if self.status is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.status = os.waitstatus_to_exitcode(status)
        return self.status is not None

    def wait_for(self, text: bytes, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.out:
            assert time.monotonic() < deadline and not self._reap(), (
                f"no {text!r} within {timeout} s; output:\n{self.text}")
            self._read(0.05)

    def ctrl_c(self) -> None:
        os.write(self.fd, b"\x03")  # the terminal turns it into SIGINT for the process group

    def wait_exit(self, timeout: float) -> float:
        start = time.monotonic()
        while not self._reap():
            if time.monotonic() - start > timeout:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
                raise AssertionError(f"still running {timeout} s after Ctrl-C:\n{self.text}")
            self._read(0.02)
        for _ in range(20):  # what is left in the pty
            self._read(0.01)
        os.close(self.fd)
        return time.monotonic() - start

    @property
    def text(self) -> str:
        return self.out.decode("utf-8", "replace")

    def children(self) -> list[int]:
        """serve's controller processes: forked by its fork server, or spawned by serve
        itself where the platform has no fork server (not its resource tracker)."""
        procs = _processes()
        servers = set(self.fork_servers(procs))
        return [pid for pid, (ppid, cmd) in procs.items()
                if ppid in servers or (ppid == self.pid and b"spawn_main" in cmd)]

    def fork_servers(self, procs: dict | None = None) -> list[int]:
        """serve's multiprocessing fork server (none before its first controller)."""
        procs = _processes() if procs is None else procs
        return [pid for pid, (ppid, cmd) in procs.items()
                if ppid == self.pid and b"multiprocessing.forkserver" in cmd]


def _processes() -> dict[int, tuple[int, bytes]]:
    """Every process now: pid → (parent's pid, command line)."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes()
        except OSError:
            continue
        out[int(entry)] = (int(stat.rsplit(")", 1)[1].split()[1]), cmd)
    return out


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def _args(data: Path, *extra):
    return ["--data", str(data), "--console-port", str(free_port()),
            "--participant-port", str(free_port()), *extra]


def _check_stopped(term: Terminal, processes: list[int], code: int = 0):
    """Exited with ``code`` (``wait_exit`` bounds how long it took), cleanly, its controller
    and fork server ``processes`` gone with it (the fork server ends at once after serve: it
    sees its end of serve's pipe close)."""
    assert term.status == code, f"exit {term.status}\n{term.text}"
    assert "Traceback" not in term.text and "KeyboardInterrupt" not in term.text, term.text
    deadline = time.monotonic() + STOP_WITHIN
    while not all(_gone(pid) for pid in processes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(_gone(pid) for pid in processes), "a controller process outlived serve"


def _events(data: Path):
    with Store(data / "lqrl-study.sqlite") as store:
        return store.events(), store.trials()


def test_ctrl_c_while_idle_stops_serve_and_its_controller(tmp_path):
    term = Terminal([str(SERVE), "serve", *_args(tmp_path)])
    term.wait_for(b"Ctrl-C to stop", 120)
    controllers = term.children()
    assert len(controllers) == 1
    started = controllers + term.fork_servers()
    time.sleep(0.5)
    term.ctrl_c()
    term.wait_exit(STOP_WITHIN)
    _check_stopped(term, started)
    assert "stopped: robot safe" in term.text
    events, _ = _events(tmp_path)
    assert "controller_restart" not in set(events["kind"])


def test_ctrl_c_mid_trial_stores_it_aborted_stopped_by_the_experimenter(tmp_path):
    protocol = short_protocol(tmp_path, duration=30.0)
    term = Terminal([sys.executable, str(HERE / "serve_driver.py"), "serve",
                     *_args(tmp_path / "data", "--protocol", str(protocol))])
    term.wait_for(b"trial running", 120)
    controllers = term.children() + term.fork_servers()
    term.ctrl_c()
    term.wait_exit(STOP_WITHIN)
    _check_stopped(term, controllers)
    assert "stopped: robot safe" in term.text
    events, trials = _events(tmp_path / "data")
    assert list(trials["status"]) == ["aborted"]
    abort = events[(events["kind"] == "abort")]
    assert list(abort["detail"]) == ["stopped by the experimenter"]
    assert "controller_restart" not in set(events["kind"])
    assert "stopped unexpectedly" not in " ".join(events["detail"].astype(str))


@pytest.mark.parametrize("phase", ["loading", "controller"],
                         ids=["just after launch", "while the controller starts"])
def test_ctrl_c_during_start_up_stops_with_status_130(tmp_path, phase):
    """serve_held.py holds serve in that phase of its start-up until the Ctrl-C has arrived,
    so the Ctrl-C lands there on every machine (never after serve is up)."""
    term = Terminal([sys.executable, str(HERE / "serve_held.py"), phase, "serve",
                     *_args(tmp_path)])
    term.wait_for(b"held: ", 120)
    controllers = term.children()
    assert len(controllers) == (1 if phase == "controller" else 0), term.text
    started = controllers + term.fork_servers()
    term.ctrl_c()
    term.wait_exit(STOP_WITHIN)
    _check_stopped(term, started, code=130)
    assert "interrupted" in term.text
    assert "Ctrl-C to stop" not in term.text, "serve came up after a Ctrl-C during start-up"
