"""How fast ``lqrl-study serve`` and ``lqrl-study simulate study`` stop after a Ctrl-C.

The tests (tests/app/test_app_serve_ctrl_c.py, tests/app/test_cli_simulate_study.py) check
that they stop, cleanly, within a bound no loaded machine misses; the figure itself is
measured here:

    python -m benchmarks.stopping [--runs 3] [--json]

Each run starts the command as a terminal's foreground job would run (its own process group,
SIGINT at its default), waits until it is up — serve: it printed "Ctrl-C to stop" (idle);
simulate study: the engine printed its "simulating on Dask" line — sends SIGINT to the whole
group, as a terminal's Ctrl-C does, and times the exit. The data folders are temporary.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.strategies import machine

CLI = str(Path(sys.executable).with_name("lqrl-study"))
UP_WITHIN = 600.0  # s: how long a start may take before the run gives up


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _foreground() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stop_after(argv: list[str], ready: str, stream: str) -> float:
    """Seconds from the SIGINT to the exit of ``argv``, once ``ready`` appeared on ``stream``."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_foreground)
    try:
        pipe = proc.stdout if stream == "stdout" else proc.stderr
        deadline = time.monotonic() + UP_WITHIN
        for line in pipe:
            if ready in line or time.monotonic() > deadline:
                break
        else:
            raise RuntimeError(f"{argv[1]} exited before it was up (code {proc.wait()})")
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        proc.communicate(timeout=UP_WITHIN)
        return time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def measure(runs: int = 3) -> dict:
    """{"serve idle"|"simulate study": {"median_s", "max_s", "runs"}} on this machine, now."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="lqrl-stop-") as tmp:
        serve, study = [], []
        for k in range(runs):
            serve.append(_stop_after(
                [CLI, "serve", "--data", f"{tmp}/serve{k}", "--console-port", str(_free_port()),
                 "--participant-port", str(_free_port())], "Ctrl-C to stop", "stdout"))
            study.append(_stop_after(
                [CLI, "simulate", "study", "--participants", "2", "--workers", "2",
                 "--data", f"{tmp}/study{k}"], "simulating on Dask", "stderr"))
        for name, times in (("serve idle", serve), ("simulate study", study)):
            out[name] = {"median_s": float(np.median(times)), "max_s": float(max(times)),
                         "runs": len(times)}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    results = measure(args.runs)
    if args.json:
        print(json.dumps(results))
        return 0
    for name, v in results.items():
        print(f"{name}: stopped {v['median_s']:.2f} s after Ctrl-C (median of {v['runs']}, "
              f"max {v['max_s']:.2f} s)")
    print(machine())
    return 0


if __name__ == "__main__":
    sys.exit(main())
