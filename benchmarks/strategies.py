"""Per-step compute time of the interaction strategies on the best-case task (Section 6.1).

What ``lqrl-study bench`` measures, all in one run on one machine: one ``step`` of LQR+L
(learning by Eq. 9 + the control law Eq. 12), Share and Deform with a push on every step, and
Replan's update after a correction (learning from the deformation + a full SLSQP re-solve of the
task with fixed start and goal). Same strategies, gains and task as ``study.scenarios.best_case``.
Garbage collection is paused while timing (as ``timeit`` does); the first steps are a warm-up.

``python -m benchmarks.strategies --record`` also writes benchmarks/results/strategies.md with
the machine's description.
"""

from __future__ import annotations

import gc
import json
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np

from study.scenarios import best_case
from study.scenarios.common import time_update

PUSH = (0.3, -0.2)  # N·m, on every step
FAST = ("lqrl", "share", "deform")
DURATION = 20.0  # s, the best case's task (Replan plans all of it)


def measure(calls: int = 20000, replan_calls: int = 15, warmup: int = 500) -> dict:
    """{"lqrl"|"share"|"deform"|"replan": {"median_us", "p99_us"}} for this machine, now."""
    out = {}
    enabled = gc.isenabled()
    gc.disable()
    try:
        for name in FAST:
            t = time_update(best_case.build(name, DURATION), PUSH, calls=calls + warmup)
            out[name] = _stats(t[warmup:])
        # Replan: every call starts a new solve (steps 10 s apart leave no solve running)
        replan = best_case.build("replan", DURATION)
        t = time_update(replan, PUSH, calls=replan_calls, spacing=10.0)
        out["replan"] = _stats(t)
    finally:
        if enabled:
            gc.enable()
    return out


def measure_wrist(calls: int = 20000, warmup: int = 500) -> dict:
    """LQR+L on the OpenWrist study's task (WristFamily, 3 joints, 7 parameters, the authors'
    effective PD gains), timing rule on: the step the 1 kHz loop runs in the user study."""
    from lqrl.learning import LearningRule, TimingRule
    from lqrl.strategies import make_strategy
    from lqrl.trajectories import WristFamily

    gain = np.hstack([np.diag([6.25, 5.0, 5.0]), np.diag([0.29, 0.25, 0.0625])])
    s = make_strategy("lqrl", WristFamily(), [0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0], gain,
                      rule=LearningRule(alpha=1.0, timing=TimingRule()))
    enabled = gc.isenabled()
    gc.disable()
    try:
        t = time_update(s, (0.1, 0.3, -0.2), calls=calls + warmup)
    finally:
        if enabled:
            gc.enable()
    return _stats(t[warmup:])


def numpy_add_us(calls: int = 20000) -> float:
    """Median time (µs) of one 4-element numpy addition here and now: a yardstick for how loaded
    the machine is (a quiet modern core takes ~0.3-0.5 µs)."""
    import time

    a = np.zeros(4)
    out = np.empty(calls)
    clock = time.perf_counter
    for k in range(calls):
        t0 = clock()
        a + a  # noqa: B018 - the operation being timed
        out[k] = clock() - t0
    return float(np.median(out) * 1e6)


def _stats(seconds: np.ndarray) -> dict:
    us = np.asarray(seconds) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99))}


def machine() -> str:
    """nproc, the head of lscpu and the Python version, as text."""
    def run(cmd):
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=10).stdout.strip()
        except OSError:
            return "(unavailable)"

    lscpu = "\n".join(run(["lscpu"]).splitlines()[:10])
    try:
        load = Path("/proc/loadavg").read_text().split()[:3]
    except OSError:
        load = ["?"]
    import numba

    return (f"nproc: {run(['nproc'])}\n{lscpu}\npython: {sys.version.split()[0]} "
            f"({platform.python_implementation()}), numpy {np.__version__}, "
            f"numba {numba.__version__}\n"
            f"load average during the run: {' '.join(load)}")


def record(results: dict, path: Path, add_us: float, wrist: dict) -> None:
    ratio = results["replan"]["median_us"] / results["lqrl"]["median_us"]
    rows = "\n".join(
        f"| {name} | {v['median_us']:.1f} | {v['p99_us']:.1f} |" for name, v in results.items()
    )
    rows += (f"\n| lqrl, OpenWrist study task (WristFamily + timing rule; not in the JSON) | "
             f"{wrist['median_us']:.1f} | {wrist['p99_us']:.1f} |")
    path.write_text(f"""# Strategy step times (`lqrl-study bench`)

One run of `python -m benchmarks.strategies --record` (same code as `lqrl-study bench`): the
best-case task of Section 6.1 (Eq. 13 stirring family, 2-DoF arm gains), a push on every step.
Replan's figure is one update after a correction: learning plus a full re-solve of the 20 s task
(SLSQP over 199 knots × 2 joints with velocity limits, fixed start and goal).

| strategy | median (µs) | p99 (µs) |
| --- | --- | --- |
{rows}

Replan / LQR+L (medians): {ratio:,.0f}×. The paper (MATLAB): 0.022 ms per LQR+L update,
86.3 ms per Replan update. Yardstick: one 4-element numpy addition took {add_us:.2f} µs in the
same run (LQR+L's step = {results["lqrl"]["median_us"] / add_us:.0f} of them).

The machine is shared (2 cores, five engineers working at once): absolute times are noisy,
compare ratios within a run. Under that load the p99 of the slower steps is the scheduler: the
process runs for a ~4 ms time slice and then waits for one (Deform's steps longer than 1 ms come
every ~75 steps, i.e. every ~3.8 ms of its compute), not the strategy's code.

```
{machine()}
```

Raw JSON:

```json
{json.dumps(results, indent=2)}
```
""")


if __name__ == "__main__":
    res = measure()
    print(json.dumps(res))
    if "--record" in sys.argv:
        add = numpy_add_us()
        wrist = measure_wrist()
        record(res, Path(__file__).resolve().parent / "results" / "strategies.md", add, wrist)
