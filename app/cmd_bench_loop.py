"""``lqrl-study bench --loop``: the 1 kHz controller with the twin, bare and with the UI
streaming, and the twin's unpaced speed."""

from __future__ import annotations

import json

from benchmarks.loop import measure


def run(args) -> int:
    results = measure(seconds=args.seconds)
    if args.json:
        print(json.dumps(results))
        return 0
    from rich.console import Console
    from rich.table import Table

    loop = results["loop"]
    table = Table(title=f"1 kHz controller loop with the twin ({args.seconds:g} s each, "
                        f"priority: {loop['priority']})")
    for h in ("condition", "rate (Hz)", "p50 late (µs)", "p99 late (µs)", "max late (µs)",
              "missed"):
        table.add_column(h, justify="left" if h == "condition" else "right")
    for name in ("bare", "with_ui"):
        v = loop[name]
        table.add_row(name.replace("_", " "), f"{v['rate_hz']:.3f}", f"{v['late_p50_us']:.1f}",
                      f"{v['late_p99_us']:.1f}", f"{v['late_max_us']:.0f}", str(v["missed"]))
    console = Console()
    console.print(table)
    console.print(f"p99 with UI / bare: {loop['p99_ratio_ui_over_bare']:.2f} (target ≤ 2); "
                  f"twin unpaced: {results['twin_realtime_factor']:.0f}× real time "
                  f"({results['twin_realtime_factor_cpu']:.0f}× per CPU second; target ≥ 50), "
                  f"whole trial: {results['trial_realtime_factor']:.0f}×; "
                  f"load average {results['machine']['load_avg_1min']:.1f} on "
                  f"{results['machine']['cpus']} CPUs")
    return 0
