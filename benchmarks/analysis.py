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
import os
import platform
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
        simulate_study(CACHE, participants=12, seed=0, workers=2, progress=False)
    return CACHE


def end_to_end(data_dir: Path, out: Path) -> float:
    exe = ROOT / ".venv" / "bin" / "lqrl-study"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli"]
    start = time.perf_counter()
    subprocess.run([*cmd, "analyze", str(data_dir), "--out", str(out), "--json"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - start


def phases(data_dir: Path, out: Path) -> dict[str, float]:
    t0 = time.perf_counter()
    from analysis import pipeline, report
    from analysis.load import load_study

    t1 = time.perf_counter()
    study = load_study(data_dir)
    t2 = time.perf_counter()
    res = pipeline.analyze(study)
    t3 = time.perf_counter()
    report.write_report(study, res, out)
    t4 = time.perf_counter()
    n_samples = int(sum(1 for _ in study.trials.itertuples()))
    return {"imports": t1 - t0, "read + measures": t2 - t1, "statistics": t3 - t2,
            "figures + report": t4 - t3, "trials": n_samples,
            "participants": study.trials["participant"].nunique()}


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
    args = ap.parse_args(argv)
    data_dir = ensure_study(args.data_dir)
    info = machine()
    tmp = Path(tempfile.mkdtemp(prefix="lqrl-bench-analysis-"))
    try:
        walls = [end_to_end(data_dir, tmp / f"run{k}") for k in range(args.runs)]
        ph = phases(data_dir, tmp / "phases")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    med = statistics.median(walls)
    verdict = "meets" if med <= TARGET_S else "MISSES"
    lines = [
        "# Benchmark: `lqrl-study analyze` on a 12-participant study",
        "",
        f"Machine: {info}.",
        "",
        f"Study: {data_dir.relative_to(ROOT) if data_dir.is_relative_to(ROOT) else data_dir} — "
        f"{ph['participants']} participants, {ph['trials']} recorded trials (35 s at 1 kHz "
        "each), 8 questionnaire items × 3 strategies.",
        "",
        f"End to end (fresh process: start-up, imports, read, measures, statistics, figures, "
        f"report), {args.runs} runs: " + ", ".join(f"{w:.2f} s" for w in walls)
        + f"; median **{med:.2f} s** — {verdict} the {TARGET_S:.0f} s target.",
        "",
        "Phases (one in-process run):",
        "",
        "| phase | s |",
        "| --- | ---: |",
        *[f"| {k} | {v:.2f} |" for k, v in ph.items() if k not in ("trials", "participants")],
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
