"""How long `lqrl-study analyze` takes on a 12-participant study (target: <= 10 s on 2 cores).

    .venv/bin/python -m benchmarks.analysis [DATA_DIR] [--runs 3] [--write]

Without DATA_DIR a simulated 12-participant study (every trial at 1 kHz, 35 s) is made once in
benchmarks/.cache/study12/ with ``study.simulated.simulate_study`` (seed 0). Measured:
the whole command end to end in a fresh process (interpreter start, imports, reading every
trial, measures, statistics, figures, report), and the phases in-process. ``--write`` records
the result with the machine in benchmarks/results/analysis.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "benchmarks" / ".cache" / "study12"
RESULTS = ROOT / "benchmarks" / "results" / "analysis.md"
TARGET_S = 10.0


def ensure_study(data_dir: Path | None) -> Path:
    if data_dir is not None:
        return data_dir
    if not any(CACHE.glob("*.sqlite")):
        from study.simulated import simulate_study

        CACHE.mkdir(parents=True, exist_ok=True)
        print(f"making a simulated 12-participant study in {CACHE} (once) ...", flush=True)
        simulate_study(CACHE, participants=12, seed=0, workers=2, progress=False,
                       practice=False)  # the analysis reads the recorded trials only
    return CACHE


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime + _children_cpu()


def end_to_end(data_dir: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s of the whole process tree) of one `lqrl-study analyze --json`."""
    exe = ROOT / ".venv" / "bin" / "lqrl-study"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli.main"]
    cpu0, start = _children_cpu(), time.perf_counter()
    subprocess.run([*cmd, "analyze", str(data_dir), "--out", str(out), "--json"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - start, _children_cpu() - cpu0


def phases(data_dir: Path, out: Path) -> dict:
    """Wall and CPU seconds of each phase, in this (fresh) process."""
    marks = [(time.perf_counter(), _cpu())]
    from analysis import pipeline, report
    from analysis.load import load_study

    marks.append((time.perf_counter(), _cpu()))
    study = load_study(data_dir)
    marks.append((time.perf_counter(), _cpu()))
    res = pipeline.analyze(study)
    marks.append((time.perf_counter(), _cpu()))
    report.write_report(study, res, out)
    marks.append((time.perf_counter(), _cpu()))
    names = ["imports", "read + measures (2 worker processes)", "statistics",
             "Fig. 7 curves, figures, report files"]
    return {"phases": {n: (b[0] - a[0], b[1] - a[1])
                       for n, a, b in zip(names, marks, marks[1:], strict=False)},
            "trials": len(study.trials), "participants": int(study.trials["participant"].nunique()),
            "duration": study.protocol.duration, "rate": 1.0 / study.protocol.dt}


def _idle_estimate(phases: dict) -> float:
    """Wall seconds on 2 idle cores, from the phases' CPU seconds (parallel phases halved)."""
    parallel = {"read + measures (2 worker processes)", "Fig. 7 curves, figures, report files"}
    return sum(c / 2 if name in parallel else c for name, (_, c) in phases.items()) + 0.1


def machine() -> str:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    import matplotlib
    import numpy
    import pandas
    import pingouin

    return (f"{cpu}, {os.cpu_count()} cores (shared with other work; load average "
            f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the start), {platform.system()} "
            f"{platform.release()}, Python {platform.python_version()}, numpy "
            f"{numpy.__version__}, pandas {pandas.__version__}, pingouin {pingouin.__version__}, "
            f"matplotlib {matplotlib.__version__}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data_dir", nargs="?", type=Path, default=None)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--write", action="store_true", help=f"record in {RESULTS.name}")
    ap.add_argument("--phases-json", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    data_dir = ensure_study(args.data_dir)
    if args.phases_json is not None:  # the child run of the phase breakdown
        with tempfile.TemporaryDirectory() as tmp:
            args.phases_json.write_text(json.dumps(phases(data_dir, Path(tmp) / "report")))
        return 0
    info = machine()
    tmp = Path(tempfile.mkdtemp(prefix="lqrl-bench-analysis-"))
    try:
        runs = [end_to_end(data_dir, tmp / f"run{k}") for k in range(args.runs)]
        subprocess.run([sys.executable, "-m", "benchmarks.analysis", str(data_dir),
                        "--phases-json", str(tmp / "phases.json")], check=True, cwd=ROOT)
        ph = json.loads((tmp / "phases.json").read_text())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    walls = [w for w, _ in runs]
    med = statistics.median(walls)
    med_cpu = statistics.median(c for _, c in runs)
    verdict = "meets" if med <= TARGET_S else "MISSES"
    lines = [
        "# Benchmark: `lqrl-study analyze` on a 12-participant study",
        "",
        f"Machine: {info}.",
        "",
        f"Study: {data_dir.relative_to(ROOT) if data_dir.is_relative_to(ROOT) else data_dir} — "
        f"{ph['participants']} participants, {ph['trials']} recorded trials "
        f"({ph['duration']:g} s at {ph['rate']:g} Hz each) and their questionnaires.",
        "",
        f"End to end (fresh process: start-up, imports, read, measures, statistics, figures, "
        f"report), {args.runs} runs, wall: " + ", ".join(f"{w:.2f} s" for w in walls)
        + f"; median **{med:.2f} s**, best {min(walls):.2f} s — the median {verdict} the "
        f"{TARGET_S:.0f} s target. CPU time of "
        f"the whole process tree (user + system, all cores): median {med_cpu:.2f} s. Load "
        f"average at the end: {load_end:.2f}.",
        "",
        "Phases (one more run, in a fresh process):",
        "",
        "| phase | wall s | CPU s |",
        "| --- | ---: | ---: |",
        *[f"| {k} | {w:.2f} | {c:.2f} |" for k, (w, c) in ph["phases"].items()],
        "",
        "On two otherwise idle cores the wall time would be about the serial phases' CPU plus "
        "half the parallel phases' (read + measures and the figures run in two processes): "
        f"**{_idle_estimate(ph['phases']):.1f} s** (an estimate from the CPU seconds above, "
        "not a measurement).",
        "",
        "Command: `.venv/bin/python -m benchmarks.analysis --write`. Timings on a shared "
        "2-core machine are noisy; compare runs made together.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.write:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
