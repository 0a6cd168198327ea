"""Test helpers for the app: a short protocol and a stand-in for the controller process.

``ThreadProcess`` keeps the ``hardware.realtime.process.ControllerProcess`` contract (start_trial,
abort_trial, estop, reenable, heartbeat, set_handle, drain, status) but runs the real
``hardware.control.controller.Controller`` in a thread, faster than real time, so that the app's own
logic (tee, recorder, session, faults) is tested in-process and quickly. Its ``die()`` makes it
look like a crashed process.
"""

from __future__ import annotations

import re
import socket
import threading
import time
from pathlib import Path

import numpy as np

from hardware.control.controller import Controller
from hardware.control.trial import build_family, build_strategy
from hardware.realtime.status import HALTED, ControllerStatus, State
from hardware.robots.sim import LinearJoints
from person.models import Participant
from study.protocol import PAPER


def short_protocol(folder: Path, *, strategies=("lqrl",), duration=1.0, ramp=0.2,
                   drop_tasks=()) -> Path:
    """The paper's protocol with short trials, fewer strategies and tasks, no familiarisation
    repeats."""
    text = PAPER.read_text()
    for task in drop_tasks:
        text = re.sub(rf"(?ms)^\[tasks\.{task}\].*?(?=^\[)", "", text)
    text = re.sub(r"(?m)^strategies = .*$",
                  "strategies = [" + ", ".join(f'"{s}"' for s in strategies) + "]", text)
    text = re.sub(r"(?m)^duration = .*$", f"duration = {duration}", text)
    text = re.sub(r"(?m)^ramp = 5\.0.*$", f"ramp = {ramp}", text)
    text = re.sub(r"(?m)^practice_trials = .*$", "practice_trials = 0", text)
    path = folder / "short.toml"
    path.write_text(text)
    return path


AUTHORS = "A. Researcher; B. Researcher"  # the credits of the tests' BIDS exports


class SerialEngine:
    """``study.engine.Engine``'s map, in this process: the tests' simulated studies are small."""

    info = {"workers": 1, "scheduler": "this process"}
    in_process = True

    def map(self, fn, items, keys=None, on_done=None):
        items = list(items)
        keys = list(range(len(items))) if keys is None else list(keys)
        for done, (key, item) in enumerate(zip(keys, items, strict=True)):
            if on_done is not None:
                on_done(done, len(items))
            yield key, fn(item)


#: s, the bound of a wait for something that is expected to happen: it comes in well under a
#: second on a quiet machine, and the wait ends as soon as it does; the bound is only for a
#: machine loaded past what anyone runs tests on (issue 22: 3-20 s bounds were missed under load)
PATIENCE = 120.0


def wait_for(predicate, timeout: float, interval: float = 0.05) -> bool:
    """Whether ``predicate()`` became true within ``timeout`` s (checked every ``interval``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()


class _Spring(Participant):
    def __init__(self, owner):
        self.owner = owner

    def torque(self, t, x, xi, xi_star):
        h = self.owner.handle
        if h is None:
            return np.zeros(3)
        return 2.0 * (np.asarray(h) - x[:3])


class ThreadProcess:
    limits = None
    released: bool | None = None  # as ControllerProcess: not stopped yet

    def __init__(self, speed: float = 4.0, fail_start: str | None = None):
        self.speed = speed
        self.fail_start = fail_start
        self._lock = threading.Lock()
        self._rows: list[np.ndarray] = []
        self.state = State.IDLE
        self.fault = None
        self.alive = True
        self.handle = None
        self.heartbeats = 0
        self.calls: list[str] = []
        self._abort = threading.Event()
        self._thread = None
        self.t = 0.0

    def start(self):
        self.calls.append("start")
        if self.fail_start:
            from lqrl.errors import ControllerFault

            raise ControllerFault(self.fail_start)

    def stop(self):
        self.calls.append("stop")
        self._abort.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.state = State.SAFE

    def die(self):
        self._abort.set()
        self.alive = False

    def start_trial(self, spec):
        if not self.alive:
            raise RuntimeError("dead")
        if self.state in HALTED:
            raise RuntimeError("robot in safe state")
        self.calls.append("start_trial")
        robot = LinearJoints([0.0128, 0.0081, 0.00265], [0.0252, 0.0019, 0.0029])
        strategy = build_strategy(spec)
        robot.set_state(build_family(spec).state(np.asarray(spec.theta0), 0.0)[:3])
        robot.enable()
        ctl = Controller(robot, strategy, correct=build_family(spec),
                         theta_star=spec.theta_star, participant=_Spring(self), ramp=spec.ramp,
                         interaction_threshold=spec.interaction_threshold, dt=spec.dt)
        self._abort.clear()
        self.state = State.RAMP
        self._thread = threading.Thread(target=self._run, args=(ctl, spec), daemon=True)
        self._thread.start()

    def _run(self, ctl, spec):
        steps = int(round(spec.duration / spec.dt))
        k = 0
        t0 = time.monotonic()
        while k < steps and not self._abort.is_set():
            target = min(steps, int((time.monotonic() - t0) * self.speed / spec.dt))
            rows = []
            while k < target:
                rows.append(ctl.tick(k * spec.dt).copy())
                k += 1
            if rows:
                with self._lock:
                    self._rows.append(np.array(rows))
                    self.t = k * spec.dt
                    self.state = State.RAMP if self.t < spec.ramp else State.RUNNING
            time.sleep(0.002)
        with self._lock:
            if self.state in (State.RAMP, State.RUNNING):
                self.state = State.IDLE if self._abort.is_set() else State.DONE
        self._n, self._m = ctl.n, ctl.m

    def abort_trial(self):
        self.calls.append("abort_trial")
        self._abort.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def estop(self):
        self.calls.append("estop")
        self.abort_trial()
        self.state = State.SAFE

    def reenable(self):
        self.calls.append("reenable")
        self.state = State.IDLE

    def heartbeat(self):
        self.heartbeats += 1

    def set_handle(self, q):
        self.handle = None if q is None else np.asarray(q, float)

    def drain(self):
        from hardware.control.samples import from_rows

        with self._lock:
            rows, self._rows = self._rows, []
        if not rows:
            return None
        return from_rows(np.concatenate(rows), 3, 7)

    def status(self):
        with self._lock:
            running = self._thread is not None and self._thread.is_alive()
            return ControllerStatus(
                state=self.state, alive=self.alive, trial_running=running and self.alive,
                fault=self.fault, t=self.t, rate_hz=1000.0 * self.speed, late_p50_us=5.0,
                late_p99_us=20.0, late_max_us=50.0, missed=0)


# -- a page's websocket, without a browser ---------------------------------------------------------
CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 1.0],
          "fov": 0.9, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
          "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 0.0, 1.0]}


def raw_page(port: int, *, origin: str | None, query: str = "", host: str | None = None,
             cookie: str | None = None, headers: dict | None = None):
    """A websocket to a viser server on 127.0.0.1:``port`` as a page would open it (viser's
    subprotocol), with the given ``Origin`` (None: none), query string, ``Cookie``, further
    ``headers`` and the name it is reached by (``host``, default 127.0.0.1: the ``Host``
    header). Raises websockets' InvalidStatus when the server refuses the upgrade."""
    import socket

    import viser
    from websockets.sync.client import connect

    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    return connect(f"ws://{host or '127.0.0.1'}:{port}/{query}", sock=sock, origin=origin,
                   subprotocols=[f"viser-v{viser.__version__}"], open_timeout=10,
                   additional_headers={**({"Cookie": cookie} if cookie else {}),
                                       **(headers or {})})


def send(ws, message: dict) -> None:
    """One msgpack message, as the viser client sends them."""
    import msgspec

    ws.send(msgspec.msgpack.encode(message))


def become_client(ws) -> bytes:
    """Wait for the server's first message, then send the camera message after which viser
    counts the page as a connected client (its on_client_connect runs); returns that message."""
    first = ws.recv(timeout=10)
    send(ws, CAMERA)
    return first


def decode(frame: bytes) -> list[dict]:
    """The messages of one viser websocket frame (two lengths, zstd-compressed msgpack)."""
    import msgspec
    import zstandard

    inner = int.from_bytes(frame[:8], "little")
    size = int.from_bytes(frame[8:16], "little")
    body = zstandard.ZstdDecompressor().decompress(frame[16:16 + size], max_output_size=inner)
    return msgspec.msgpack.decode(body)["messages"]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bound to port 0, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
