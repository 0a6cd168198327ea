"""``lqrl-study bench``: per-step compute time of LQR+L, Share, Deform and Replan, in one run."""

from __future__ import annotations

import json

from benchmarks.strategies import measure


def run(args) -> int:
    results = measure()
    if args.json:
        print(json.dumps(results))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title="strategy step time (best-case task, push on every step)")
    for h in ("strategy", "median (µs)", "p99 (µs)"):
        table.add_column(h, justify="left" if h == "strategy" else "right")
    for name, v in results.items():
        table.add_row(name, f"{v['median_us']:.1f}", f"{v['p99_us']:.1f}")
    Console().print(table)
    ratio = results["replan"]["median_us"] / results["lqrl"]["median_us"]
    Console().print(f"Replan / LQR+L: {ratio:,.0f}x (paper: 86.3 ms / 0.022 ms = 3,923x)")
    return 0
