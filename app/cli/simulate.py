"""``lqrl-study simulate best-case|observation-model|hypothesis-space``: the paper's Section 6.

Runs the scenario and summarises it (``analysis.section6.summary``), writes its figures (PNG), table
(CSV) and summary (JSON) to the output folder (default data/simulations/), and prints the table,
or with ``--json`` only one JSON object.
"""

from __future__ import annotations

import json

import pandas as pd

from analysis.plotting import render
from analysis.section6 import summary as simulations
from analysis.section6.summary import FIGURES
from study.output_files import OutputFolder


def _print_table(title: str, table: pd.DataFrame) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title)
    for h in table.columns:
        t.add_column(h, justify="left" if h in ("strategy", "condition") else "right")
    for row in table.itertuples(index=False):
        t.add_row(*[f"{v:.4g}" if isinstance(v, float) else str(v) for v in row])
    Console().print(t)


def run(args) -> int:
    stem = args.scenario.replace("-", "_")
    out = OutputFolder("data/simulations" if args.out is None else args.out,
                       what="the simulation's results", force=getattr(args, "force", False))
    out.check([f"{stem}.csv", f"{stem}.json", *(f"{n}.png" for n in FIGURES[args.scenario])])
    summary, figures = simulations.simulate(args.scenario, seed=args.seed)
    table = simulations.table(args.scenario, summary)
    result = simulations.as_json(args.scenario, summary)
    # the CSV as Python's csv module writes it (RFC 4180 line ends), numbers to 6 digits
    files = {f"{stem}.csv": table.to_csv(index=False, float_format="%.6g",
                                         lineterminator="\r\n").encode(),
             f"{stem}.json": json.dumps(result, indent=2).encode()}
    files |= {f"{name}.png": render(fig)["png"] for name, fig in figures.items()}
    out.write(files)
    if args.json:
        print(json.dumps(result))
    else:
        _print_table(f"Section 6: {args.scenario} (seed {args.seed}) → {out.path}", table)
    return 0
