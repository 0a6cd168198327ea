"""`lqrl-study power`: how many participants the study needs — the power of every test that
`analyze` reports, for each N, from a design file, a study folder or simulated participants.

--design and --from run their vectorised tests in this process (a thousand datasets take a
fraction of a second; starting a Dask cluster would take longer) unless --workers or
--scheduler ask for the engine; --simulate runs its pool of simulated participants, and then
the tests, on the Dask engine (``study.engine``).
"""

from __future__ import annotations

import contextlib
import signal
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from lqrl.errors import InputError

#: Superpower's ANOVA_power, seconds per simulated 3 × 3 within-design dataset (issue 14's
#: measurement; R is not installed here)
SUPERPOWER_S_PER_DATASET = 0.024


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _check_flags(args) -> None:
    if args.resample and not args.from_dir:
        raise InputError("--resample goes with --from DIR (a bootstrap of its participants)")
    if args.skip_damaged and not args.from_dir:
        raise InputError("--skip-damaged goes with --from DIR (the study files it reads)")
    if args.pool is not None and not args.simulate:
        raise InputError("--pool goes with --simulate (the simulated participants to resample)")
    if args.protocol is not None and not args.simulate:
        raise InputError("--protocol goes with --simulate (--from reads the study's own "
                         "protocol, --design has none)")


def _out_dir(args) -> Path:
    if args.out:
        return Path(args.out)
    return Path(args.from_dir) / "power" if args.from_dir else Path("data") / "power"


def _table(res: dict, measure: str) -> Table:
    from analysis import labels
    from analysis.power import output as power_output

    t = Table(title=f"{labels.MEASURE.get(measure, measure)}: power (± Monte Carlo SE) by N",
              title_justify="left", show_edge=False, pad_edge=False)
    t.add_column("test", justify="left", no_wrap=True)
    for n in res["participants"]:
        t.add_column(f"N={n}", justify="right")
    t.add_column(f"N for {res['target']:g}", justify="right")
    rows = [r for r in power_output.rows(res) if r["measure"] == measure]
    seen: dict[tuple, list] = {}
    for r in rows:
        seen.setdefault((r["family"], r["effect"], r["task"], r["A"], r["B"]), []).append(r)
    for group in seen.values():
        cells = [f"{labels.apa(r['power'])}±{labels.apa(r['mcse'])}" for r in group]
        smallest = group[0]["smallest_n"]
        t.add_row(power_output.label(group[0]), *cells,
                  "[bold]" + str(smallest) + "[/bold]" if smallest else "–")
    return t


@contextlib.contextmanager
def _bars(console: Console):
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console, transient=True,
                  disable=not console.is_terminal) as bar:
        def follower(description: str):
            task = bar.add_task(description, total=None)

            def on_done(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)
            return on_done
        yield follower


def _engine(args):
    """The Dask engine for --simulate, or when --workers/--scheduler ask for it; else None."""
    if args.simulate or args.workers is not None or args.scheduler is not None:
        from study.engine import Engine

        return Engine(workers=args.workers, scheduler=args.scheduler,
                      preload=["analysis.power.estimate"])
    return None


def run(args) -> int:
    _check_flags(args)
    engine = _engine(args)
    if engine is not None:
        engine.prefork()  # the workers' imports beside this process's own (below)
    from analysis.power import estimate as power
    from analysis.power import output as power_output

    power.check_settings(args.participants, args.sims, args.alpha, args.target,
                         args.correction)
    out = _out_dir(args)
    force = getattr(args, "force", False)
    power_output.output_folder(out, force)  # checked before any work: a refusal costs nothing
    signal.signal(signal.SIGTERM, _interrupt)  # like Ctrl-C: stop the workers, write nothing
    console = Console(stderr=bool(args.json), highlight=False)
    status = Console(stderr=True)
    source = protocol = None  # every input is read (and checked) before anything starts
    if args.design:
        source = power.design_source(args.design)
    elif args.from_dir:
        source = power.study_source(args.from_dir, resample=args.resample,
                                    skip_damaged=args.skip_damaged)
    else:
        from study.protocol import load_protocol

        protocol = load_protocol(args.protocol)
    if source is not None:
        power.check_source(source, args.participants)
    with engine if engine is not None else contextlib.nullcontext(), _bars(status) as follow:
        info = engine.info if engine is not None else dict(power.IN_PROCESS)
        where = ("in this process" if engine is None else
                 f"on Dask, scheduler {info['scheduler']}, {info['workers']} workers")
        status.print(f"lqrl-study: power analysis {where}", highlight=False)
        if source is None:
            source = power.simulated_source(protocol, args.pool or 24,
                                            args.seed, engine,
                                            on_done=follow("simulated participants"),
                                            person=dict(args.person))
        res = power.power_analysis(source, args.participants, sims=args.sims, seed=args.seed,
                                   alpha=args.alpha, target=args.target,
                                   correction=args.correction, engine=engine,
                                   on_done=follow("datasets (chunks)"))
    written = power_output.write(res, out, force)
    if args.json:
        sys.stdout.write(power_output.dumps(res) + "\n")
        sys.stdout.flush()
    if res["source"].get("synthetic") or res["source"]["kind"] == "simulate":
        console.print("[bold yellow]SYNTHETIC DATA[/bold yellow]: effects from simulated "
                      "participants — they plan a study of the simulation, not of people.")
    for m in res["measures"]:
        console.print(_table(res, m))
    per = res["seconds_per_dataset"]
    console.print(f"engine: {res['engine']['scheduler']} ({res['engine']['workers']} "
                  f"worker(s)); {res['sims']} datasets × {len(res['participants'])} N in "
                  f"{res['seconds']:.2f} s, {per * 1e3:.3f} ms per dataset "
                  f"({SUPERPOWER_S_PER_DATASET / per:.0f}× Superpower's 24 ms)")
    console.print("note: simple effects and per-task pairwise tests count only when the "
                  "interaction is significant (analyze's rule); 'all' rows only when it is not.")
    console.print(f"written: {written['power.html']} (power.json, power.csv, power.png, "
                  "power.svg beside it)")
    return 0
