"""A/B of simulated studies: this checkout against another (issue 25: the compiled trial loop,
``hardware.control.compiled_tick``, against the code before it, the Python tick; any change
against the commit before it), in one run, alternating, on the same machine.

    git -C . worktree add ../ab-base <commit before the compiled loop>
    .venv/bin/python -m benchmarks.compiled_tick --base ../ab-base [--runs 2] [--write]

Measured, for each tree in turn (A = ``--base``, B = this checkout), ``--runs`` times:
- ``lqrl-study simulate study --participants 8 --recorded-only --workers 2 --seed 3`` end to
  end in a fresh process (wall seconds, the workers' and the parent's CPU seconds as the
  command reports them), and whether B's study file holds the same samples as A's, trial for
  trial (bit for bit);
- one participant's 9 recorded trials (315 000 ticks) in one process,
  ``study.simulated.run_pool_participant``: CPU µs per tick (imports and compilation done).
The machine is shared (other engineers' tests on the same 2 cores): ``uptime`` is recorded
before and after, CPU seconds are the robust measure, ratios come from the same minute.
``--write`` adds the result to benchmarks/results/compiled_tick.md (a section at its end: the
records before it stay).
"""

from __future__ import annotations

import argparse
import json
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
RESULTS = ROOT / "benchmarks" / "results" / "compiled_tick.md"
STUDY = ["simulate", "study", "--participants", "8", "--recorded-only", "--workers", "2",
         "--seed", "3", "--json"]
PER_TICK = """
import json, time
from study.protocol import load_protocol
from study.simulated import pool_jobs, recorded_only, run_pool_participant
job = pool_jobs(recorded_only(load_protocol()), 1, 3, every_trial=True)[0]
run_pool_participant(job)  # imports, compilation or the kernels' cache
cpu = time.process_time()
out = run_pool_participant(job)
cpu = time.process_time() - cpu
print(json.dumps({"us_per_tick": 1e6 * cpu / sum(len(s) for _, s in out)}))
"""


def _env(tree: Path) -> dict:
    """Run ``tree``'s code: its folder first on the path (the checkout's editable install
    comes after it), the machine's thread settings as they are."""
    return os.environ | {"PYTHONPATH": str(tree)}


def _python(tree: Path, *args: str) -> dict:
    done = subprocess.run([sys.executable, *args], cwd=tree, env=_env(tree), check=True,
                          capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _cli_module(tree: Path) -> str:
    """The command line's module in ``tree``: app/cli/main.py since the rooms by job, app/cli.py
    before (an A/B against an older checkout runs that one)."""
    return "app.cli.main" if (tree / "app" / "cli" / "main.py").exists() else "app.cli"


def study(tree: Path, data: Path) -> dict:
    """One simulated study by ``tree``'s code into ``data`` (emptied first)."""
    shutil.rmtree(data, ignore_errors=True)
    data.mkdir(parents=True)
    start = time.perf_counter()
    report = _python(tree, "-m", _cli_module(tree), *STUDY, "--data", str(data))
    return report | {"end_to_end_s": time.perf_counter() - start}


def per_tick(tree: Path) -> float:
    return _python(tree, "-c", PER_TICK)["us_per_tick"]


def same_trials(a: Path, b: Path) -> tuple[int, int]:
    """(trials whose samples are the same bit for bit, trials) of two study files."""
    from study.store import Store

    with Store(a, readonly=True) as sa, Store(b, readonly=True) as sb:
        ta, tb = sa.trials(), sb.trials()
        assert len(ta) == len(tb), "the studies hold different numbers of trials"
        same = sum(sa.samples(int(i)).tobytes() == sb.samples(int(j)).tobytes()
                   for i, j in zip(ta["trial_id"], tb["trial_id"], strict=True))
    return same, len(ta)


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def machine() -> str:
    model = next((line.split(":", 1)[1].strip() for line in
                  Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor())
    return f"{model}, {os.cpu_count()} vCPU, Python {platform.python_version()}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--base", type=Path, required=True, help="checkout of the code before")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--write", action="store_true")
    args = parser.parse_args(argv)
    trees = {"A": args.base.resolve(), "B": ROOT}
    rows: dict[str, list[dict]] = {"A": [], "B": []}
    ticks: dict[str, list[float]] = {"A": [], "B": []}
    same = None
    load = [uptime()]
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(args.runs):
            for name in ("A", "B") if run % 2 == 0 else ("B", "A"):
                rows[name].append(study(trees[name], Path(tmp) / name))
                print(name, "study", json.dumps({k: rows[name][-1][k] for k in
                      ("end_to_end_s", "wall_s", "worker_cpu_s", "parent_cpu_s")}), flush=True)
                ticks[name].append(per_tick(trees[name]))
                print(name, "per tick", f"{ticks[name][-1]:.2f} us", flush=True)
            if same is None:
                same = same_trials(Path(tmp) / "A" / "simulated-study-seed3.sqlite",
                                   Path(tmp) / "B" / "simulated-study-seed3.sqlite")
                print("same trials", same, flush=True)
    load.append(uptime())
    text = report(rows, ticks, same, load, trees)
    print(text)
    if args.write:
        with RESULTS.open("a") as out:
            out.write("\n" + text)
    return 0


def report(rows, ticks, same, load, trees) -> str:
    def med(name, key):
        return statistics.median(r[key] for r in rows[name])

    lines = [
        f"## A/B, one run, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        "",
        f"Machine: {machine()}; shared with other engineers' work.",
        f"Load: before `{load[0]}`; after `{load[1]}`.",
        f"A = `{trees['A']}` (the code before), B = `{trees['B']}` (this checkout).",
        "Command: `.venv/bin/python -m benchmarks.compiled_tick --base ../ab-base`, alternating"
        " A and B.",
        "",
        f"Study: `lqrl-study {' '.join(STUDY)}`",
        "",
        "| | end to end (s) | workers' CPU (s) | parent's CPU (s) | one participant, CPU µs "
        "per tick |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name in ("A", "B"):
        for r, us in zip(rows[name], ticks[name], strict=True):
            lines.append(f"| {name} | {r['end_to_end_s']:.1f} | {r['worker_cpu_s']:.1f} | "
                         f"{r['parent_cpu_s']:.1f} | {us:.2f} |")
    ratio = {k: med("A", k) / med("B", k) for k in ("end_to_end_s", "worker_cpu_s")}
    lines += [
        "",
        f"Median ratios A/B: end to end {ratio['end_to_end_s']:.1f}x, workers' CPU "
        f"{ratio['worker_cpu_s']:.1f}x, per tick "
        f"{statistics.median(ticks['A']) / statistics.median(ticks['B']):.1f}x.",
        f"Same samples, trial for trial, bit for bit: {same[0]} of {same[1]} trials.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
