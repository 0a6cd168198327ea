"""`lqrl-study simulate study` as a person runs it: stopped by Ctrl-C, SIGTERM or kill -9.

The run is the paper's whole protocol, 4 participants on 2 local Dask workers (two tasks of
~2 s of CPU each per worker), interrupted as soon as both workers are in a task. On the twin
(the default) the workers are threads of the run's own process (``Engine(threads=True)``):
two of its threads are then busy in a trial (their CPU time grows). On the linear plant they
are worker processes: the test asks the run's own scheduler (the address it printed) which
tasks its workers are processing.
"""

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

pytestmark = pytest.mark.slow

CLI = [str(Path(sys.executable).with_name("lqrl-study")), "simulate", "study",
       "--participants", "4", "--workers", "2", "--json"]
#: the promise of "stops promptly", with room for any loaded machine (quiet: about 1 s, see
#: benchmarks/stopping.py); the figure itself is a benchmark's, not a test's
STOP_WITHIN = 120.0  # s


def _foreground_ctrl_c() -> None:
    """In the child: Ctrl-C as a terminal's foreground job gets it, even when these tests run
    from a background job (whose commands start with SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(data: Path, robot: str = "twin") -> tuple[subprocess.Popen, list[psutil.Process]]:
    """Start a run in its own session (as a terminal's foreground job); return it and its
    processes (workers, fork server: none on the twin) once both workers are in a task."""
    proc = subprocess.Popen(CLI + ["--data", str(data), "--robot", robot],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_foreground_ctrl_c)
    line = proc.stderr.readline()  # the engine's line: the cluster is up
    found = re.search(r"scheduler (\S+), 2 workers", line)
    assert found, line + proc.stderr.read()
    deadline = time.monotonic() + 300  # a loaded 2-core machine takes minutes to get there
    busy = _busy_threads if robot == "twin" else _busy_workers
    with busy(proc, found[1]) as both:
        while not both():
            assert proc.poll() is None, "the run ended before both workers were in a task"
            assert time.monotonic() < deadline, "the workers never got into their tasks"
            time.sleep(0.05)
    return proc, psutil.Process(proc.pid).children(recursive=True)


@contextlib.contextmanager
def _busy_workers(proc, scheduler):
    """Whether both worker processes are processing a task, as their scheduler says."""
    from distributed import Client

    with Client(scheduler, timeout=60) as client:
        def both():
            busy = client.processing()
            return len(busy) == 2 and all(busy.values())
        yield both


@contextlib.contextmanager
def _busy_threads(proc, scheduler):
    """Whether two threads of the run, besides its main thread, have each run 0.5 s of CPU
    since the cluster was up: its two worker threads in a trial."""
    assert scheduler.startswith("inproc://")  # the workers are the run's own threads
    run = psutil.Process(proc.pid)
    start = {t.id: t.user_time + t.system_time for t in run.threads()}

    def both():
        grown = [t for t in run.threads() if t.id != proc.pid
                 and t.user_time + t.system_time - start.get(t.id, 0.0) > 0.5]
        return len(grown) >= 2
    yield both


def _alive(processes):
    return [p.pid for p in processes if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


@pytest.mark.parametrize(("how", "robot"), [("ctrl-c", "twin"), ("sigterm", "twin"),
                                            ("ctrl-c", "linear")])
def test_one_interrupt_stops_the_run_promptly_with_one_line(tmp_path, how, robot):
    proc, kids = _start(tmp_path, robot)
    if how == "ctrl-c":  # the terminal sends SIGINT to the whole foreground process group
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=STOP_WITHIN)
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running {STOP_WITHIN} s after the {how}")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and out == ""
    assert err.splitlines() == ["lqrl-study: interrupted"], err
    deadline = time.monotonic() + STOP_WITHIN
    while _alive(kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(kids)
    assert not list(tmp_path.glob("*.sqlite*"))  # no study file, no .partial


def _workers(kids):
    """The processes that are not multiprocessing's resource tracker (which every run starts,
    and which ends when its pipe from the run closes)."""
    return [p for p in kids if "resource_tracker" not in " ".join(p.cmdline())]


@pytest.mark.parametrize("robot", ["twin", "linear"])
def test_after_kill_9_of_the_parent_no_process_of_it_is_left_30_s_later(tmp_path, robot):
    proc, kids = _start(tmp_path, robot)
    if robot == "twin":  # its workers are the run's own threads: no process of theirs
        assert _workers(kids) == []
    else:  # worker processes and their fork server
        assert len(_workers(kids)) >= 3
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30
    while _alive(kids) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = _alive(kids)
    for pid in left:  # do not leave them to the next test
        os.kill(pid, signal.SIGKILL)
    assert not left
