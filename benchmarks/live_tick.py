"""One live tick, back to back in one process: the compiled tick (``Controller.tick`` →
``hardware.control.compiled_tick.CompiledTick.tick``) against the Python tick of record
(``Controller.python_tick``), in the live loop's configuration: the twin with current sense and
the estimator, the realistic person, a supervisor on ``time.monotonic`` with a heartbeat every
100 ticks, LQR+L on the training task.

    .venv/bin/python -m benchmarks.live_tick [--ticks 20000] [--runs 2]

Prints, per run and tick, the p50 and p99 of each tick's wall time (µs; the first 1 000 ticks
left out). What the loop's process adds (it sleeps most of each period and wakes to cold
caches) is in ``lqrl-study bench --loop``'s "work" column (benchmarks/results/loop.md).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from benchmarks.loop import _spec
from hardware.control.controller import Controller
from hardware.control.trial import build_family, build_strategy
from hardware.robots.twin import OpenWristTwin
from hardware.safety.supervisor import Supervisor
from person.models import make_participant


def ticks(tick: str, n: int) -> dict:
    """p50 and p99 (µs) of ``n`` ticks of ``Controller.<tick>``."""
    spec = _spec(duration=n * 1e-3 + 1.0)
    robot = OpenWristTwin(seed=0, sensor="current")
    robot.enable()
    sup = Supervisor(robot, clock=time.monotonic)
    c = Controller(robot, build_strategy(spec), correct=build_family(spec),
                   theta_star=spec.theta_star, supervisor=sup, ramp=spec.ramp, dt=1e-3,
                   participant=make_participant("realistic", seed=0, dt=1e-3))
    run = getattr(c, tick)
    took = np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        if k % 100 == 0:
            sup.heartbeat()
        start = clock()
        run(k * 1e-3, 1e-3)
        took[k] = clock() - start
    p50, p99 = np.percentile(took[1000:] * 1e6, [50, 99])
    return {"tick": tick, "p50_us": float(p50), "p99_us": float(p99)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=20000)
    parser.add_argument("--runs", type=int, default=2)
    args = parser.parse_args(argv)
    for _ in range(args.runs):
        for tick in ("tick", "python_tick"):
            print(json.dumps(ticks(tick, args.ticks)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
