"""Status and progress a person understands (issue 23, items 5 and 7): the console's words for
the robot between trials, its missed-tick count, the review's slider and plot, what ``serve``
and ``simulate study`` say while they work, and the controller's one line when serve dies."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_when_serve_dies_the_controller_says_so_in_one_line(tmp_path):
    """A serve killed outright (here: its process ends at once, as kill -9) leaves the
    controller's end of the command pipe at EOF: one line, no EOFError traceback."""
    script = textwrap.dedent("""
        import os
        from hardware.realtime import ControllerProcess
        p = ControllerProcess("twin", participant="none", priority=False)
        p.start()
        print("ticking", flush=True)
        os._exit(1)
    """)
    # the controller inherits stderr: reading it to its end waits for the controller to exit
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.stdout.strip() == "ticking", r.stderr
    assert "Traceback" not in r.stderr and "EOFError" not in r.stderr, r.stderr
    # (the dead parent's resource tracker may also warn, in its own words, that it removed the
    # shared memory the parent left: Python's, not the controller's)
    lines = [line for line in r.stderr.splitlines() if line.strip()
             and "resource_tracker" not in line and "warnings.warn(" not in line]
    assert lines == ["lqrl-study controller: serve has gone (its command pipe closed); "
                     "disabling the robot and stopping"], r.stderr
