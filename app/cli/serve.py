"""``lqrl-study serve``: the study on the twin (default) or the OpenWrist, with its two browser UIs.

Starts the controller process, opens (or creates) the study file in ``--data``, binds the
experimenter console to 127.0.0.1:``--console-port`` and the participant display to
``--participant-host``:``--participant-port``, prints both addresses and runs until Ctrl-C.
Ctrl-C (or SIGTERM) stops cleanly, in a few seconds, at any moment: a running trial is stored and
marked aborted ("stopped by the experimenter"), the controller process is stopped by serve (it
ignores the terminal's Ctrl-C itself) and leaves the robot disabled, nothing is restarted, the
study file is closed. A second Ctrl-C changes nothing: the stop is already under way.

Exit status: 0 after a clean stop by Ctrl-C or SIGTERM once serve was running; 130 when Ctrl-C
(or SIGTERM) came during start-up (what had started is stopped again, nothing is served);
1 when the controller could not confirm that it disabled the robot on the way out (it did not
answer and was killed; on the OpenWrist the Q8-USB watchdog cuts the amplifiers), or when the
controller process or the robot failed at the start (one line names the fault: ControllerFault,
RobotFault); 2 for a mistake in the command line, the protocol or the data folder (one line
says which).
"""

from __future__ import annotations

import contextlib
import functools
import gc
import io
import signal
import sys
import threading
from pathlib import Path

from app.console.page import Console
from app.console.review_view import ReviewView
from app.participant.display import ParticipantDisplay
from app.runtime.keeper import ControllerKeeper
from app.runtime.publisher import Publisher
from app.runtime.rooms import StudyApp
from app.web.access import (
    console_access,
    new_token,
    participant_access,
    publish_token_file,
    reserve_token_file,
)
from app.web.servers import bind, check_free
from lqrl.errors import Fault, InputError
from study.folder_lock import FolderLock

STUDY_FILE = "lqrl-study.sqlite"


def _process_factory(robot: str, cancel: threading.Event | None = None):
    from hardware.realtime.process import ControllerProcess

    participant = "spring" if robot == "twin" else "none"

    def make():  # a start in progress gives up when serve is told to stop (``cancel``)
        return ControllerProcess(robot, participant=participant, cancel=cancel)

    return make


def _open_store(data: Path, protocol):
    from study.store import Store

    path = data / STUDY_FILE
    store = Store(path, create=not path.exists(), protocol=protocol)
    # this serve holds the folder's lock: a trial still incomplete was cut off by a crash
    for t in store.abort_interrupted():
        print(f"{path}: {t['participant']} step {t['step'] + 1} was cut off ({t['detail']}): "
              "marked aborted, it will be offered again", file=sys.stderr, flush=True)
    return store


class Served:
    """Everything ``serve`` runs, built and started; ``close()`` stops it all (robot safe).

    ``listeners`` hear every stored sample batch and the session's events (app.lab.listeners).
    """

    def __init__(self, args, make_process, listeners=()):
        from study.session import SessionManager

        console_host = "127.0.0.1"  # never another interface (and a token for other pages)
        if args.console_port == args.participant_port:
            raise InputError("--console-port and --participant-port must differ")
        check_free(console_host, args.console_port, "--console-port")
        check_free(args.participant_host, args.participant_port, "--participant-port")
        from study.protocol import load_protocol

        data = Path(args.data)
        protocol = load_protocol(args.protocol) if args.protocol else None
        self.store = self.app = self.publisher = self.console = None
        self.listeners = list(listeners)
        self.lsl = None  # serve --lsl's outlets (app.lab.lsl)
        self.process = None
        self.servers = []
        self.token = new_token()  # the console's per-run secret (app.web.access)
        # reserved first, before the data folder is touched: a path where anything already is,
        # or one inside the data folder, is refused (never overwritten, never removed later)
        token_file = getattr(args, "console_token_file", None)  # None: not asked for
        self.token_file = (reserve_token_file(Path(token_file), data)
                           if token_file is not None else None)
        self.urls = (f"http://{console_host}:{args.console_port}/?token={self.token}",
                     f"http://{args.participant_host}:{args.participant_port}")
        # one process per data folder, for the whole run (checks --data: a folder whose parent
        # exists); a second serve or simulate study on it is refused, naming this one
        self.lock = None
        try:
            self.lock = FolderLock.acquire(data, "lqrl-study serve")
            session_cls = functools.partial(SessionManager, robot=args.robot)  # on each trial
            self._build(args, make_process, console_host, session_cls, data, protocol)
        except BaseException:
            self.close()
            raise

    def _build(self, args, make_process, console_host, session_cls, data, protocol):
        # servers first, then the controller (the servers' start-up does not compete with the
        # loop's first ticks), then the study file (not created when the robot cannot start)
        def log(message: str) -> None:
            print(message, file=sys.stderr, flush=True)

        console_server = bind(console_host, args.console_port, "--console-port",
                              label="lqrl-study console",
                              access=console_access(args.console_port, self.token, log))
        self.servers.append(console_server)
        participant_server = bind(args.participant_host, args.participant_port,
                                  "--participant-port", label="lqrl-study",
                                  access=participant_access(args.participant_host,
                                                            args.participant_port, log))
        self.servers.append(participant_server)
        self.process = make_process()
        self.process.start()
        self.store = _open_store(data, protocol)
        keeper = ControllerKeeper(make_process, process=self.process)
        if getattr(args, "lsl", False):  # liblsl is loaded only when asked for
            from app.lab.lsl import LslOutlets

            self.lsl = LslOutlets(self.store.protocol().name,
                                  lambda: keeper.status().origin,
                                  source=str(self.store.path.resolve()))
            self.listeners.append(self.lsl)
        limits = self.process.limits
        twin = args.robot == "twin"
        display = self.display = ParticipantDisplay(
            participant_server, limits=limits, on_handle=keeper.set_handle if twin else None)
        mirror = ParticipantDisplay(console_server, limits=limits, on_handle=None, panel=False,
                                    root="/live")
        mirror.show_learned(True)  # the experimenter sees what the robot has learned
        app = self.app = StudyApp(self.store, keeper, session_cls, log=log,
                                  listeners=self.listeners, display=display, mirror=mirror,
                                  participant_server=participant_server)
        review = ReviewView(console_server, self.store, live=mirror, busy=app.desk.running,
                            limits=limits)
        console = self.console = Console(console_server, desk=app.desk, model=app.model,
                                         presence=app.presence,
                                         show_learned=app.participant.show_learned,
                                         review=review, twin=twin)

        def slow(frame, status, display_stats):
            app.presence.beat()
            console.update(frame, status, display_stats)
            if frame is not None:
                mirror.update(frame)
            display.set_message(app.participant.message() or display.message_for(status))

        self.publisher = Publisher(keeper.tee.pull, keeper.tee.status, display=display.update,
                                   console=slow)
        app.start()
        self.publisher.start()
        if self.token_file is not None:  # last: a lab script waiting for it finds serve ready
            publish_token_file(self.token_file, self.urls[0], self.token)

    def close(self, reason: str = "stopped by the experimenter") -> bool:
        """Stop everything; ``reason`` marks a running trial. False when a controller was
        running and could not confirm that it released (disabled) the robot."""
        process = self.app.keeper.tee.process if self.app is not None else self.process
        if self.token_file is not None:
            left = self.token_file.remove()  # only the very file it wrote, still unchanged
            if left:
                print(f"lqrl-study: {left}", file=sys.stderr, flush=True)
        if self.publisher is not None:
            self.publisher.stop()
        if self.app is not None:
            self.app.shutdown(reason)
        elif self.process is not None:
            self.process.stop()
        if self.lsl is not None:  # after the last trial's markers
            self.lsl.close()
        for server in self.servers:
            with contextlib.redirect_stdout(io.StringIO()):  # viser's "Server stopped"
                server.stop()
        if self.store is not None:
            self.store.close()
        if self.lock is not None:
            self.lock.release()
        return process is None or process.released is not False


def run(args) -> int:
    try:
        return _serve(args)
    finally:
        # serve is over: the interpreter's final garbage collections skip frozen objects —
        # unfrozen, the scientific stack's teardown took 2-6 s of a loaded 2-core machine
        gc.freeze()


def _serve(args) -> int:
    # the display's thread must get the interpreter quickly when it wakes: with the default
    # 5 ms switch interval a few busy threads (store, console, viser) delay it by tens of ms
    sys.setswitchinterval(0.001)
    stop = threading.Event()
    signals = _on_signals(stop)  # first: from here on Ctrl-C interrupts nothing half-done
    try:
        served = Served(args, _process_factory(args.robot, cancel=stop))
    except (InputError, Fault):
        if not stop.is_set():
            raise
        served = None  # the controller's start gave up: Served stopped what it had started
    if served is None or stop.is_set():
        if served is not None:
            served.close("serve was stopped while it started")
        print("lqrl-study: interrupted during start-up; nothing was left running",
              file=sys.stderr, flush=True)
        return 130
    try:
        exposed = ("" if args.participant_host in ("127.0.0.1", "localhost", "::1")
                   else "  (reachable from the network)")
        print(f"experimenter console: {served.urls[0]}", flush=True)
        print(f"participant display:  {served.urls[1]}{exposed}", flush=True)
        print(f"study file: {served.store.path}   robot: {args.robot}   Ctrl-C to stop",
              flush=True)
        if served.lsl is not None:
            print("LSL outlets: 'lqrl-study markers' now, 'lqrl-study samples' from a "
                  "participant's session on", flush=True)
        while not stop.wait(0.5):
            pass  # the servers and the controller run on their own threads; this one waits
        print("stopping: robot to its safe state, storing data…", file=sys.stderr, flush=True)
    finally:
        stats = served.publisher.stats() if served.publisher is not None else {}
        released = served.close("stopped by the experimenter" if signals.get("signal") in
                                (None, signal.SIGINT) else "serve was terminated (SIGTERM)")
    if stats.get("updates"):
        print(f"participant display: {stats['updates']} updates, {stats['rate_hz']:.1f} Hz, "
              f"tick→sent p50 {stats['delay_p50_ms']:.1f} ms, p99 {stats['delay_p99_ms']:.1f} ms, "
              f"max {stats['delay_max_ms']:.1f} ms (of which tick to pull p99 "
              f"{stats['in_ring_p99_ms']:.1f} ms)", file=sys.stderr, flush=True)
    if not released:
        print("lqrl-study: the controller did not confirm that it disabled the robot (it was "
              f"killed); check the robot. Data stored in {served.store.path}", file=sys.stderr,
              flush=True)
        return 1
    print(f"stopped: robot safe, data stored in {served.store.path}", file=sys.stderr,
          flush=True)
    return 0


def _on_signals(stop: threading.Event) -> dict:
    """Ctrl-C (SIGINT) and SIGTERM only set ``stop`` — never an exception in the middle of
    something — and the returned dict keeps the first one's number under "signal".

    The handler runs on the main thread between two of its bytecodes, and ``Event.set`` takes
    the event's lock, which the main thread itself may hold at that instant (it spends its
    time in ``stop.wait``): set there, it would wait for itself forever (seen once: serve
    deaf to Ctrl-C for good). So a new thread sets it, as soon as the handler has returned."""
    got: dict = {}

    def handler(signum, frame):
        got.setdefault("signal", signum)
        threading.Thread(target=stop.set, name="lqrl-stop", daemon=True).start()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return got
