"""``lqrl-study simulate best-case|observation-model|hypothesis-space``: the paper's Section 6.

Runs the scenario and summarises it (``analysis.simulations``), writes its figures (PNG), table
(CSV) and summary (JSON) to the output folder (default data/simulations/), and prints the table,
or with ``--json`` only one JSON object.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import pandas as pd

from analysis import simulations
from analysis.figures import render, write_atomic
from lqrl.errors import InputError


def _out_dir(path: str | None) -> Path:
    out = Path("data/simulations" if path is None else path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".probe.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(
            f"cannot write to the output folder {str(out)!r} ({exc.strerror or exc}); "
            "pass a writable folder with --out"
        ) from None
    return out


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
    out = _out_dir(args.out)
    summary, figures = simulations.simulate(args.scenario, seed=args.seed)
    stem = args.scenario.replace("-", "_")
    table = simulations.table(args.scenario, summary)
    result = simulations.as_json(args.scenario, summary)
    # the CSV as Python's csv module writes it (RFC 4180 line ends), numbers to 6 digits
    write_atomic(out / f"{stem}.csv", table.to_csv(index=False, float_format="%.6g",
                                                  lineterminator="\r\n").encode())
    write_atomic(out / f"{stem}.json", json.dumps(result, indent=2).encode())
    for name, fig in figures.items():
        write_atomic(out / f"{name}.png", render(fig)["png"])
    if args.json:
        print(json.dumps(result))
    else:
        _print_table(f"Section 6: {args.scenario} (seed {args.seed}) → {out}", table)
    return 0
