"""How long a controller process takes to start, and the CPU it costs: forked from the fork
server (``hardware.realtime.process._context``, the default where the platform has one) against
spawned, in the same run, ``N`` starts each (docs/design.md §3).

    python -m benchmarks.controller_start [N]

Each start is timed from ``ControllerProcess.start()`` to its return (the loop has ticked);
the CPU is each controller's own (user + system, read just before it is stopped), plus, for
the fork server, the server's own once (its imports). Results: benchmarks/results/loop.md.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time

import psutil

from hardware.realtime import process as realtime
from hardware.realtime.process import ControllerProcess


def _starts(n: int) -> dict:
    walls, cpus, servers = [], [], set()
    for _ in range(n):
        p = ControllerProcess("twin", participant="spring", priority=False)
        t = time.perf_counter()
        p.start()
        walls.append(time.perf_counter() - t)
        child = psutil.Process(p._proc.pid)
        cpu = child.cpu_times()
        cpus.append(cpu.user + cpu.system)
        if child.ppid() != psutil.Process().pid:
            servers.add(child.ppid())
        p.stop()
    server_cpu = sum(sum(psutil.Process(pid).cpu_times()[:2]) for pid in servers)
    return {"start_s": walls, "controller_cpu_s": cpus, "fork_server_cpu_s": server_cpu}


def measure(n: int = 4) -> dict:
    """``n`` starts with the fork server, then ``n`` spawned."""
    forked = _starts(n)
    default = realtime._context
    realtime._context = lambda: mp.get_context("spawn")
    try:
        spawned = _starts(n)
    finally:
        realtime._context = default
    return {"forked": forked, "spawned": spawned}


def main(argv: list[str]) -> None:
    n = int(argv[0]) if argv else 4
    for way, r in measure(n).items():
        starts = " ".join(f"{s:.2f}" for s in r["start_s"])
        cpu = " ".join(f"{c:.2f}" for c in r["controller_cpu_s"])
        print(f"{way}: starts {starts} s; each controller's CPU {cpu} s; fork server "
              f"{r['fork_server_cpu_s']:.2f} s once")


if __name__ == "__main__":
    main(sys.argv[1:])
