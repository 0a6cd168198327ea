"""The ``lqrl-study`` command line: the parser (``build_parser``) and ``main``, which runs one
command (each command's work is in its own ``cmd_*`` module) and turns its errors into exit codes.

Errors a person can cause end in one line on stderr and exit code 2 (docs/design.md §5).
"""

from __future__ import annotations

import _thread
import argparse
import importlib
import math
import signal
import sys
import threading

from app.cli import startup
from lqrl.errors import Fault, InputError, one_line

SCENARIOS = ("best-case", "observation-model", "hypothesis-space", "study")


DESCRIPTION = """\
Run and analyse the LQR+L user study (Losey & O'Malley, ACM THRI 2019) on an OpenWrist wrist
robot or its simulated twin: the experimenter console and the participant display (serve), the
paper's Section 6 simulations and simulated studies (simulate), the statistics and figures
(analyze), the data for sharing (export), how many participants (power), and speed (bench)."""
EPILOG = """\
examples:
  lqrl-study serve                      the study on the simulated twin; open the console URL
  lqrl-study analyze data/              statistics, figures and report in data/report/
  lqrl-study simulate study --participants 12 --data data/sim
  lqrl-study <command> --help           each command's options

A mistake in a command line, a protocol or a data folder ends with one line and exit status 2;
a failure of something a command relies on (a Dask scheduler, say) with one line and status 1.
Ctrl-C stops serve cleanly (status 0; 130 during its start-up) and any other command (130)."""


def _version() -> str:
    """The installed package's version (PEP 566 metadata)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lqrl-study")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def _number(cast, minimum, what: str, strict: bool = False, maximum=None):
    """An argparse type: ``cast`` of the text, finite, at least (or, strict, above)
    ``minimum`` and at most ``maximum``."""
    def parse(text: str):
        shown = text if len(text) <= 40 else text[:37] + "..."
        try:
            value = cast(text)
        except ValueError:
            kind = "a whole number" if cast is int else "a number"
            raise argparse.ArgumentTypeError(f"{what} must be {kind}, got {shown!r}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{what} must be a finite number, got {shown}")
        if not (value > minimum if strict else value >= minimum):
            sign = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"{what} must be {sign} {minimum}, got {shown}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"{what} must be <= {maximum}, got {shown}")
        return value
    return parse


_seed = _number(int, 0, "seed", maximum=2**32 - 1)  # numpy's and SQLite's integers hold it
_positive_int = _number(int, 1, "the value")
_positive_float = _number(float, 0, "the value", strict=True)
_port = _number(int, 1, "the port", maximum=65535)


def _person_change(text: str) -> tuple[str, tuple[float, float]]:
    """``--person TRAIT=MEDIAN,SIGMA``: one change of the simulated population, its trait and
    range checked by ``person.population.population`` (here: before any cluster starts)."""
    from person.population import population  # its kernels only load when asked for

    name, sep, values = text.partition("=")
    parts = values.split(",")
    try:
        if not sep or not name.strip() or len(parts) != 2:
            raise ValueError
        median, sigma = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--person takes TRAIT=MEDIAN,SIGMA (e.g. hold=1.0,0.6), got {text!r}") from None
    try:
        population({name.strip(): (median, sigma)})
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return name.strip(), (median, sigma)


def _person_flag(parser: argparse.ArgumentParser, scope: str) -> None:
    """--person: change the simulated population (a sensitivity analysis of the person model)."""
    parser.add_argument("--person", type=_person_change, action="append", default=[],
                        metavar="TRAIT=MEDIAN,SIGMA",
                        help=f"{scope}draw the simulated people with this trait's median and "
                             "log-normal spread changed (delay: mean,sd); repeatable; the "
                             "traits and their sources: person/population.py POPULATION")


def _n_list(text: str) -> list[int]:
    """``power --participants``: comma-separated whole numbers, each >= 3."""
    parse = _number(int, 3, "each number of participants")
    return [parse(part.strip()) for part in text.split(",") if part.strip()] or [parse(text)]

#: a whole-protocol simulated participant is 21 trials: ~8.5 s of 2 cores and ~190 MB of samples
#: (benchmarks/results/study.md: 12 in 102 s, 9.2 MB a trial); 1000 is ~2.5 h and ~190 GB
MAX_SIMULATED_PARTICIPANTS = 1000


def _participants(text: str) -> int:
    n = _positive_int(text)
    if n > MAX_SIMULATED_PARTICIPANTS:
        raise argparse.ArgumentTypeError(
            f"at most {MAX_SIMULATED_PARTICIPANTS} simulated participants per study, got {text} "
            "(each takes ~9 s of 2 cores and ~190 MB of samples)")
    return n


def _scheduler(text: str) -> str:
    """``--scheduler``: a Dask scheduler's address (``study.engine.check_address``)."""
    from study.engine import check_address

    try:
        return check_address(text, None)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _engine_flags(parser: argparse.ArgumentParser, scope: str, more: str) -> None:
    """--workers and --scheduler: where simulations run (study.engine, Dask)."""
    parser.add_argument("--workers", type=_positive_int, default=None,
                        help=f"{scope}local Dask worker processes (default and at most: the "
                             "core count; a local cluster even with $DASK_SCHEDULER_ADDRESS set)")
    parser.add_argument("--scheduler", type=_scheduler, default=None,
                        metavar="tcp://HOST:PORT",
                        help=f"an existing Dask scheduler (default: $DASK_SCHEDULER_ADDRESS, "
                             f"else a local cluster{more})")


def _force_flag(parser: argparse.ArgumentParser, text: str) -> None:
    """``--force``: the user's leave to replace output files lqrl-study did not write
    (``study.output_files``)."""
    parser.add_argument("--force", action="store_true", help=text)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="lqrl-study", description=DESCRIPTION, epilog=EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"lqrl-study {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("serve", help="run the study: experimenter console + participant display")
    s.add_argument("--robot", choices=("twin", "openwrist"), default="twin")
    s.add_argument("--data", default="data", help="data folder (default: data/)")
    s.add_argument("--protocol", default=None, help="protocol TOML file (default: the paper's)")
    s.add_argument("--console-port", type=_port, default=8080)
    s.add_argument("--participant-port", type=_port, default=8081)
    s.add_argument("--participant-host", default="127.0.0.1",
                   help="interface for the participant display (console is always 127.0.0.1)")
    s.add_argument("--console-token-file", default=None, metavar="PATH",
                   help="write the console's URL and per-run token there (JSON, mode 0600) "
                        "for lab scripts; removed when serve stops")
    s.add_argument("--lsl", action="store_true",
                   help="open Lab Streaming Layer outlets 'lqrl-study samples' (1 kHz) and "
                        "'lqrl-study markers' for LabRecorder (off by default)")

    m = sub.add_parser("simulate", help="the paper's Section 6 simulations, or a simulated study")
    m.add_argument("scenario", choices=SCENARIOS, metavar="SCENARIO",
                   help="one of: " + ", ".join(SCENARIOS))
    m.add_argument("--out", default=None, help="output folder (default: data/simulations/)")
    m.add_argument("--seed", type=_seed, default=0)
    m.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    m.add_argument("--participants", type=_participants, default=12,
                   help=f"(study) how many, 1 to {MAX_SIMULATED_PARTICIPANTS}")
    m.add_argument("--data", default="data", help="(study) data folder")
    _engine_flags(m, "(study) ", "")
    m.add_argument("--protocol", default=None, help="(study) protocol TOML file")
    m.add_argument("--recorded-only", action="store_true",
                   help="(study) skip the familiarisation trials (simulated people do not learn)")
    m.add_argument("--robot", dest="sim_robot", choices=("twin", "linear"), default="twin",
                   help="(study) the OpenWrist twin, or its linearised joints (faster)")
    _person_flag(m, "(study) ")
    _force_flag(m, "replace an earlier simulated study of this seed, or result files an earlier "
                   "run did not write (never a study of real people)")

    b = sub.add_parser("bench", help="measure strategy steps, or the 1 kHz loop with --loop")
    b.add_argument("--loop", action="store_true", help="the controller loop at 1 kHz")
    b.add_argument("--seconds", type=_number(float, 0, "--seconds", strict=True, maximum=3600),
                   default=5.0, help="(loop) per condition, at most 3600")
    b.add_argument("--json", action="store_true")

    e = sub.add_parser("export", help="write a study's records as tidy CSV")
    e.add_argument("data_dir", metavar="DATA_DIR")
    e.add_argument("--out", default=None, help="export folder (default: DATA_DIR/export/)")
    e.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="the tidy tables as CSV (default) or Parquet, with codebook.json")
    e.add_argument("--bids", default=None, metavar="OUT",
                   help="write the study as one BIDS dataset at OUT instead (docs/sharing.md)")
    e.add_argument("--authors", default=None, metavar='"A. ONE; B. TWO"',
                   help="(--bids) the dataset's authors, separated by ';' "
                        "(default: a placeholder to fill in before sharing)")
    e.add_argument("--license", default=None, metavar="SPDX",
                   help="(--bids) the dataset's license, e.g. CC0-1.0 "
                        "(default: a placeholder to fill in before sharing)")
    _force_flag(e, "replace a study's export folder (or --bids OUT) that holds files an "
                   "earlier export did not write (never one holding a study file)")

    a = sub.add_parser("analyze", help="the paper's statistics, figures and tables")
    a.add_argument("data_dir", metavar="DATA_DIR")
    a.add_argument("--out", default=None, help="report folder (default: DATA_DIR/report/; for a "
                   "BIDS dataset DATA_DIR/derivatives/lqrl-study/report/)")
    a.add_argument("--json", action="store_true", help="print results.json on stdout")
    a.add_argument("--skip-damaged", action="store_true",
                   help="analyse the other study files when one is damaged (named in the notes)")
    a.add_argument("--paper", action="store_true",
                   help="put the study next to the paper: Section 7.5's 18 pairwise findings "
                        "and 3 interaction F values, each marked reproduced or not")
    _force_flag(a, "replace report files an earlier report did not write, or that changed since "
                   "(never a study file)")

    w = sub.add_parser("power", help="how many participants: the power of every test analyze "
                                     "reports, for each N")
    source = w.add_mutually_exclusive_group(required=True)
    source.add_argument("--design", metavar="FILE.toml",
                        help="cell means, sd and r of one measure (as Superpower's ANOVA_design)")
    source.add_argument("--from", dest="from_dir", metavar="DIR",
                        help="a pilot or finished study folder: its observed effects")
    source.add_argument("--simulate", action="store_true",
                        help="a pool of simulated participants run through the protocol")
    w.add_argument("--resample", action="store_true",
                   help="(--from) bootstrap whole participants instead of a multivariate normal")
    w.add_argument("--skip-damaged", action="store_true",
                   help="(--from) read the other study files when one is damaged, as analyze")
    w.add_argument("--pool", type=_participants, default=None,
                   help=f"(--simulate) simulated participants in the pool (default 24, at most "
                        f"{MAX_SIMULATED_PARTICIPANTS})")
    w.add_argument("--participants", type=_n_list, default=[6, 9, 12, 18, 24],
                   metavar="N,N,...", help="the numbers of participants to evaluate")
    w.add_argument("--sims", type=_positive_int, default=1000, help="datasets per N")
    w.add_argument("--seed", type=_seed, default=0)
    w.add_argument("--alpha", type=_positive_float, default=0.05)
    w.add_argument("--target", type=_positive_float, default=0.8, help="the power wanted")
    w.add_argument("--correction", choices=("gg", "none"), default="gg",
                   help="sphericity correction of the ANOVAs (default gg, as analyze)")
    w.add_argument("--protocol", default=None, help="(--simulate) protocol TOML file")
    _person_flag(w, "(--simulate) ")
    w.add_argument("--out", default=None,
                   help="output folder (default: DIR/power/ with --from, else data/power/)")
    w.add_argument("--json", action="store_true", help="print power.json on stdout")
    _force_flag(w, "replace output files an earlier run did not write, or that changed since "
                   "(never a study file)")
    _engine_flags(w, "(--simulate) ", "; with --design/--from: run the tests there")
    return p


def _handler(args) -> str:
    if args.command == "simulate":
        return "app.cli.simulate_study" if args.scenario == "study" else "app.cli.simulate"
    if args.command == "bench":
        return "app.cli.bench_loop" if args.loop else "app.cli.bench"
    return f"app.cli.{args.command}"


#: how long after a dropped Ctrl-C it is raised again: time for the main thread to leave the
#: callback (another callback catching it instead just starts the wait again)
REDELIVER_AFTER = 0.05  # s


def reraise_dropped_interrupts(unraisable) -> None:
    """``sys.unraisablehook`` while a command runs: a KeyboardInterrupt that Python had to drop
    (raised inside a ctypes callback, a ``__del__`` or a weakref callback) is delivered again
    to the main thread ``REDELIVER_AFTER`` later, through whatever handles Ctrl-C then
    (KeyboardInterrupt, or ``serve``'s stop); anything else goes to the usual hook. numba
    loads its compiled kernels through llvmlite's ctypes callbacks, at start-up and on a
    kernel's first use, so a Ctrl-C could land in one and be lost (seen: ``serve`` came up and
    ran on, once in 51 tries of Ctrl-C 0.2-1.2 s after launch; ``_load`` now keeps
    start-up's). Redelivered from a timer thread, not here: a signal raised in the hook would
    be handled, and dropped, in the hook."""
    if issubclass(unraisable.exc_type, KeyboardInterrupt):
        timer = threading.Timer(REDELIVER_AFTER, _thread.interrupt_main)
        timer.daemon = True
        timer.start()
        return
    sys.__unraisablehook__(unraisable)


def _load(name: str):
    """The command's module, with Ctrl-C only noted while it loads and raised once it has: a
    KeyboardInterrupt raised in the middle of the scientific stack's imports can be cleared
    there (seen: one landing in numpy.random's import vanished without a trace, and serve came
    up), where a handler that only notes it cannot be lost. Ctrl-C ignored (a background job)
    stays ignored."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is signal.SIG_IGN):
        return importlib.import_module(name)
    pressed = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.set())
    try:
        module = importlib.import_module(name)
    finally:
        signal.signal(signal.SIGINT, previous)
    if pressed.is_set():
        raise KeyboardInterrupt
    return module


#: what a command says at once, before the seconds its modules take to load (to a person at a
#: terminal: piped, stderr stays the one line of an error, and stdout says when serve is up)
STARTING = {"serve": "lqrl-study serve: starting (loading the study's modules, then the "
                     "controller and the two web servers)…"}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command in STARTING and sys.stderr.isatty():
        print(STARTING[args.command], file=sys.stderr, flush=True)
    previous, sys.unraisablehook = sys.unraisablehook, reraise_dropped_interrupts
    try:
        handler = _load(_handler(args))
        startup.release()
        return int(handler.run(args) or 0)
    except InputError as exc:
        print(f"lqrl-study: error: {one_line(str(exc), 2000)}", file=sys.stderr)
        return 2
    except Fault as exc:  # not the person's mistake: something the command relied on failed
        print(f"lqrl-study: fault: {one_line(str(exc), 2000)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("lqrl-study: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.unraisablehook = previous


def entry() -> None:
    """The ``lqrl-study`` program: ``main``, with the collector held back while it starts and
    left out of its end (``app.cli.startup``)."""
    startup.hold()
    code = main()
    startup.at_exit()
    sys.exit(code)


if __name__ == "__main__":
    entry()
