"""``lqrl-study simulate study``: the whole protocol for N simulated participants, headless."""

from __future__ import annotations

import importlib
import json
import signal
import sys

from app.cli import startup
from study.engine import Engine

#: what a participant's task runs (and imports when it is first run: the controller's tick)
WORKER_MODULES = ["study.simulated", "hardware.control.controller"]


def threads_for(robot: str) -> bool:
    """Whether a local cluster of ``robot``'s simulated participants runs as worker threads:
    the twin's trials run in the compiled tick, which releases the GIL
    (``study.simulated.ROBOTS``); the linear plant's tick is Python, which holds it."""
    return robot == "twin"


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run(args) -> int:
    robot = getattr(args, "sim_robot", "twin")
    engine = Engine(workers=args.workers, scheduler=getattr(args, "scheduler", None),
                    preload=WORKER_MODULES, threads=threads_for(robot))
    engine.prefork()  # the workers' imports beside this process's own (below)
    with startup.importing():
        from study.folder_lock import FolderLock
        from study.protocol import load_protocol
        from study.simulated import check_target, simulate_study, study_path

        if engine.in_process:  # the workers' modules are this process's
            for name in WORKER_MODULES:
                importlib.import_module(name)

    protocol = load_protocol(args.protocol)
    signal.signal(signal.SIGTERM, _interrupt)  # like Ctrl-C: stop the workers, no partial file
    as_json = getattr(args, "json", False)
    with FolderLock.acquire(args.data, "lqrl-study simulate study"):  # it writes into --data
        force = getattr(args, "force", False)
        check_target(study_path(args.data, args.seed), force)  # before any cluster starts
        with engine:
            info = engine.info
            print(f"lqrl-study: simulating on Dask, scheduler {info['scheduler']}, "
                  f"{info['workers']} workers", file=sys.stderr, flush=True)
            if args.person:
                changed = ", ".join(f"{k}={m:g},{sd:g}" for k, (m, sd) in args.person)
                print(f"lqrl-study: the simulated people come from a changed population: "
                      f"{changed} (kept in the study file)", file=sys.stderr, flush=True)
            summary = simulate_study(
                args.data, participants=args.participants, seed=args.seed, engine=engine,
                protocol=protocol,
                progress=False if as_json else "bar" if sys.stderr.isatty() else "lines",
                practice=not getattr(args, "recorded_only", False),
                robot=robot, person=dict(args.person),
                force=force,
            )
    if as_json:
        print(json.dumps(summary))
    else:
        print(
            f"{summary['path']}: {summary['participants']} simulated participants, "
            f"{summary['trials']} trials ({summary['simulated_s']:.0f} s at 1 kHz) in "
            f"{summary['wall_s']:.1f} s on {summary['workers']} workers "
            f"({summary['realtime_factor']:.0f}x real time, {summary['robot']}); "
            "all data marked synthetic"
        )
    return 0
