"""How fast `lqrl-study power` is on the issue's 3 × 3 design (issue 14's targets: a `--design`
run of 1000 datasets at 5 values of N in <= 10 s on 2 cores; >= 20x fewer seconds per
simulated dataset than Superpower's ANOVA_power, 24 ms per dataset as measured in the issue —
R is not installed here, so Superpower is not re-run).

    .venv/bin/python -m benchmarks.power [--runs 3] [--write]

Measured: the whole command end to end in a fresh process (start-up, imports, 5000 datasets
and every test analyze reports on each, the outputs), the in-process seconds per dataset of
``analysis.power.estimate.power_analysis``, and for scale the seconds per dataset of running
``analysis.stats.analyze_measure`` (pingouin) once per dataset. ``--write`` records the result
in benchmarks/results/power.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "power.md"
TARGET_S = 10.0
SUPERPOWER_S = 0.024  # issue 14: Superpower's ANOVA_power per simulated 3 x 3 dataset
TARGET_RATIO = 20.0
NS = (6, 9, 12, 18, 24)
SIMS = 1000
DESIGN = (Path(__file__).resolve().parents[1] / "analysis" / "designs"
          / "example-cost.toml").read_text()


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def end_to_end(design: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s) of one `lqrl-study power --design ... --json` in a fresh process."""
    exe = ROOT / ".venv" / "bin" / "lqrl-study"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli.main"]
    cmd += ["power", "--design", str(design), "--sims", str(SIMS), "--participants",
            ",".join(map(str, NS)), "--out", str(out), "--json"]
    cpu0, start = _children_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - start, _children_cpu() - cpu0


def per_dataset(design: Path, runs: int) -> list[float]:
    """In-process seconds per dataset of power_analysis (imports done), ``runs`` times."""
    from analysis.power import estimate as power

    source = power.design_source(design)
    out = []
    for seed in range(runs):
        res = power.power_analysis(source, NS, sims=SIMS, seed=seed)
        out.append(res["seconds_per_dataset"])
    return out


def pingouin_per_dataset(design: Path, k: int = 20) -> float:
    """Seconds per dataset of analyze's own code (pingouin), one call per dataset, N = 12."""
    import numpy as np
    import pandas as pd

    from analysis import stats
    from analysis.power import estimate as power

    source = power.design_source(design)
    Y = source.draw(np.random.default_rng(0), k, 12)["cost"]
    frames = [pd.DataFrame([{"participant": i, "task": t, "strategy": s, "cost": Y[j, i, a, b]}
                            for i in range(12) for a, t in enumerate(source.tasks)
                            for b, s in enumerate(source.strategies)]) for j in range(k)]
    start = time.perf_counter()
    for df in frames:
        stats.analyze_measure(df, "cost", factor_levels=source.strategies,
                              by_levels=source.tasks)
    return (time.perf_counter() - start) / k


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        design = Path(tmp) / "design.toml"
        design.write_text(DESIGN)
        e2e = [end_to_end(design, Path(tmp) / f"out{i}") for i in range(args.runs)]
        per = per_dataset(design, args.runs)
        ping = pingouin_per_dataset(design)
    walls = [w for w, _ in e2e]
    wall, cpu = statistics.median(walls), statistics.median(c for _, c in e2e)
    ms = statistics.median(per) * 1e3
    ratio = SUPERPOWER_S / statistics.median(per)
    e2e_ratio = SUPERPOWER_S / (wall / (SIMS * len(NS)))
    lines = [
        "# Benchmark: `lqrl-study power --design` on the issue's 3 × 3 design",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores "
        f"(shared with other work; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} "
        f"at the start), {platform.system()} {platform.release()}, Python "
        f"{platform.python_version()}.",
        "",
        f"Work: {SIMS} simulated datasets at each of N = {', '.join(map(str, NS))} "
        f"({SIMS * len(NS)} datasets); on each, every test `analyze` reports (two-way RM-ANOVA "
        "with GG correction, 3 simple effects, 9 + 3 Holm-corrected paired t-tests) and "
        "analyze's decision rule.",
        "",
        f"End to end (fresh process: start-up, imports, datasets, tests, power.json/csv, "
        f"figure, power.html), {args.runs} runs, wall: "
        + ", ".join(f"{w:.2f} s" for w in walls)
        + f"; median **{wall:.2f} s** (target {TARGET_S:g} s: "
        + ("met" if wall <= TARGET_S else "NOT met") + f"); CPU median {cpu:.2f} s.",
        "",
        "Per dataset, in-process (the datasets and their tests only): "
        + ", ".join(f"{p * 1e3:.4f} ms" for p in per)
        + f"; median **{ms:.4f} ms** — **{ratio:.0f}×** fewer seconds than Superpower's "
        f"24 ms (target ≥ {TARGET_RATIO:g}×: " + ("met" if ratio >= TARGET_RATIO else "NOT met")
        + f"). Counting the whole command's wall time over its {SIMS * len(NS)} datasets: "
        f"{wall / (SIMS * len(NS)) * 1e3:.3f} ms per dataset, {e2e_ratio:.0f}×.",
        "",
        f"For scale: analyze's own code (pingouin, one `analyze_measure` per dataset, N = 12, "
        f"both branches as the data fall) takes {ping * 1e3:.1f} ms per dataset.",
        "",
        "Superpower's 24 ms is the issue's measurement of `ANOVA_power` on a 3 × 3 within "
        "design; R is not installable here, so it was not re-measured on this machine.",
        "",
        f"Command: `.venv/bin/python -m benchmarks.power --runs {args.runs} --write`. Timings on "
        "a shared 2-core machine are noisy; compare runs made together.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write:
        RESULTS.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
