"""What ``lqrl-study bench --loop`` measures: the 1 kHz controller with the twin, in its own
process, idle between trials (its wait all sleep, no spin: docs/design.md §3), then in a trial
(a) bare and (b) while a viser server in this process streams the state at 50 Hz to
a connected client and, when the caller gives a listener, (c) while every drained batch also
goes to that listener (``serve --lsl``'s outlets, with an inlet reading them) — in the same
run — and the twin's speed unpaced.

All phases run the same trial (LQR+L, the realistic simulated participant pushing) and this
process drains the ring at the same rate; only the viser streaming or the listener differs.
The numbers come from the recorded samples (their measured times and lateness) and the loop's
miss counter.
"""

from __future__ import annotations

import contextlib
import os
import platform
import sys
import threading
import time

import numpy as np
import psutil

from hardware.control.controller import run_trial
from hardware.control.motion import HOLD_GAIN
from hardware.control.samples import LATE
from hardware.control.trial import TrialSpec
from hardware.realtime.process import ControllerProcess
from hardware.realtime.status import State
from hardware.robots.twin import OpenWristTwin
from person.models import RealisticParticipant

TRAINING = ((0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0), (0.4, 0.3, 0.1, 0.0, 0.0, 0.0, 1.0))


def _spec(duration: float, ramp: float = 1.0) -> TrialSpec:
    return TrialSpec("lqrl", TRAINING[0], TRAINING[1], tuple(map(tuple, HOLD_GAIN)),
                     duration=duration, ramp=ramp)


def twin_speed(seconds: float = 35.0) -> dict:
    """Unpaced: the twin alone (read, write, advance at 1 kHz) and a whole trial on it
    (controller, LQR+L, realistic participant), as × real time — by the wall clock, and for
    the twin also per CPU second (what a busy shared machine cannot take away)."""
    tw = OpenWristTwin(q0=[0.1, 0.2, -0.1])
    tw.enable()
    steps = int(seconds / tw.dt)
    tau = np.zeros(3)
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        r = tw.read()
        tw.write(tau)
        tw.advance()
    twin_s, twin_cpu = time.perf_counter() - start, time.process_time() - cpu
    spec = _spec(seconds, ramp=5.0)
    start = time.perf_counter()
    run_trial(OpenWristTwin(), spec, RealisticParticipant(seed=0))
    trial_s = time.perf_counter() - start
    del r
    return {"twin_realtime_factor": seconds / twin_s,
            "twin_realtime_factor_cpu": seconds / twin_cpu,
            "trial_realtime_factor": seconds / trial_s,
            "twin_us_per_step": 1e6 * twin_s / steps,
            "twin_cpu_us_per_step": 1e6 * twin_cpu / steps,
            "trial_us_per_tick": 1e6 * trial_s / steps}


class _Streamer(threading.Thread):
    """Drains the controller at ``hz``; with a viser server, also streams to it; with a
    listener, hands it every batch (as the recorder does, ``listener.samples(batch, trial)``)."""

    #: the trial the listener is told the samples belong to
    TRIAL = {"participant": "bench", "step": 0, "strategy": "lqrl", "task": "training",
             "attempt": 1, "trial_id": 1, "kind": "practice"}

    def __init__(self, proc: ControllerProcess, hz: float, server=None, listener=None):
        super().__init__(daemon=True)
        self.proc, self.period, self.server = proc, 1.0 / hz, server
        self.listener = listener
        self.chunks: list[np.ndarray] = []
        self.frames = 0
        self.running = threading.Event()
        self.running.set()
        self.collect = False
        if server is not None:
            self.trail = server.scene.add_point_cloud(
                "/trail", points=np.zeros((500, 3), np.float32),
                colors=np.full((500, 3), 200, np.uint8), point_size=0.01, precision="float32")
            self.pose = server.scene.add_frame("/pose", axes_length=0.1)
            self.text = server.gui.add_text("state", initial_value="")

    def run(self) -> None:
        trail = np.zeros((500, 3), np.float32)
        next_t = time.monotonic()
        while self.running.is_set():
            s = self.proc.drain()
            if self.collect and len(s):
                self.chunks.append(s)
            if self.listener is not None and len(s):
                self.listener.samples(s, self.TRIAL)
            if self.server is not None and len(s):
                q = s["q"][-500:]
                trail = np.roll(trail, -len(q), axis=0)
                trail[-len(q):] = q
                with self.server.atomic():
                    self.trail.points = trail
                    self.pose.position = tuple(float(v) for v in q[-1])
                    self.text.value = f"t = {s['t'][-1]:.3f} s"
                self.frames += 1
            next_t += self.period
            time.sleep(max(0.0, next_t - time.monotonic()))


def _client(port: int, stop: threading.Event) -> threading.Thread:
    """A websocket client like a browser tab's, reading (and dropping) what viser sends."""
    import viser
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    def run():
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"],
                     max_size=None) as ws:
            while not stop.is_set():
                try:
                    ws.recv(timeout=0.1)
                except TimeoutError:
                    continue
                except ConnectionClosed:
                    return

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def _ensure_trial(proc: ControllerProcess, seconds: float) -> None:
    """A trial past its ramp is running (re-enabled and restarted if a fault ended it)."""
    st = proc.status()
    if st.trial_running and st.state is State.RUNNING:
        return
    if st.halted:
        proc.heartbeat()
        proc.reenable()
        time.sleep(0.1)
    proc.start_trial(_spec(duration=seconds + 30.0))
    time.sleep(1.5)  # past the ramp, the participant at work


def _phase(proc: ControllerProcess, streamer: _Streamer, seconds: float) -> dict:
    _ensure_trial(proc, seconds)
    before = proc.status().missed
    streamer.chunks.clear()
    streamer.collect = True
    time.sleep(seconds)
    streamer.collect = False
    after = proc.status()
    s = np.concatenate(streamer.chunks) if streamer.chunks else None
    if s is None or len(s) < 2:
        return {"rate_hz": 0.0, "late_p50_us": float("nan"), "late_p99_us": float("nan"),
                "late_max_us": float("nan"), "missed": int(after.missed - before),
                "ticks": 0, "fault": after.fault or "no samples came out"}
    t, late = s["t"], s["late"].astype(float) * 1e6
    rate = (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 else 0.0
    return {
        "rate_hz": float(rate), "rate_error_pct": float(100 * abs(rate - 1000.0) / 1000.0),
        "late_p50_us": float(np.percentile(late, 50)),
        "late_p99_us": float(np.percentile(late, 99)),
        "late_max_us": float(late.max()), "missed": int(after.missed - before),
        "late_ticks": int(np.count_nonzero(s["flags"] & LATE)), "ticks": int(len(t)),
        "seconds": float(t[-1] - t[0]),
        # a tick's work (its start to its sample out) over the loop's last ≈ 4 s
        "busy_p50_us": after.busy_p50_us, "busy_p99_us": after.busy_p99_us,
        "fault": after.fault if after.halted else None,
    }


def _cpu_seconds(pid: int) -> float:
    """CPU seconds (user + system) the process has used so far."""
    times = psutil.Process(pid).cpu_times()
    return times.user + times.system


def _idle(proc: ControllerProcess, seconds: float) -> dict:
    """Between trials, the robot holding its pose: the loop's timing over its last ticks and
    the share of a core the controller process takes."""
    time.sleep(1.0)  # past the start-up's first ticks
    c0, t0 = _cpu_seconds(proc.pid), time.monotonic()
    time.sleep(seconds)
    c1, t1 = _cpu_seconds(proc.pid), time.monotonic()
    st = proc.status()
    return {**st.timing(), "busy_p50_us": st.busy_p50_us, "busy_p99_us": st.busy_p99_us,
            "cpu_pct_of_a_core": 100.0 * (c1 - c0) / (t1 - t0)}


def measure_loop(seconds: float = 5.0, stream_hz: float = 50.0, listener=None) -> dict:
    """The loop's rate, lateness and misses, bare, with the viser server streaming and, given
    ``listener(proc)`` (it returns an object with ``samples``, ``close()`` and a ``stats()``
    dict), with that listener fed."""
    import viser

    proc = ControllerProcess("twin", participant="realistic", seed=0)
    proc.start()
    server = stop_client = None
    try:
        idle = _idle(proc, seconds)
        drainer = _Streamer(proc, stream_hz)
        drainer.start()
        bare = _phase(proc, drainer, seconds)
        drainer.running.clear()
        drainer.join()

        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: keep stdout for --json
            server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        stop_client = threading.Event()
        _client(server.get_port(), stop_client)
        streamer = _Streamer(proc, stream_hz, server)
        streamer.start()
        time.sleep(0.5)
        with_ui = _phase(proc, streamer, seconds)
        with_ui["frames_per_s"] = streamer.frames / (seconds + 0.5)
        streamer.running.clear()
        streamer.join()
        if listener is not None:  # a fresh trial: the same part of it as the bare phase
            proc.abort_trial()
            time.sleep(0.1)
            sink = listener(proc)
            try:
                feeder = _Streamer(proc, stream_hz, listener=sink)
                feeder.start()
                with_listener = _phase(proc, feeder, seconds)
                feeder.running.clear()
                feeder.join()
            finally:
                sink.close()
            with_listener.update(sink.stats())
        last = proc.status()
        priority = last.priority.label
        tick = "compiled" if last.compiled else "python"  # what the loop reports it runs
    finally:
        if stop_client is not None:
            stop_client.set()
        if server is not None:
            with contextlib.redirect_stdout(sys.stderr):
                server.stop()
        proc.stop()
    p99_ratio = with_ui["late_p99_us"] / max(bare["late_p99_us"], 1e-3)
    out = {"idle": idle, "bare": bare, "with_ui": with_ui, "p99_ratio_ui_over_bare": p99_ratio,
           "priority": priority, "stream_hz": stream_hz,
           # the controller's tick: "compiled" (``hardware.control.compiled_tick``) or the
           # Python tick of record (e.g. with LQRL_TICK=python in the environment)
           "tick": tick}
    if listener is not None:
        out["with_listener"] = with_listener
        out["p99_ratio_listener_over_bare"] = (with_listener["late_p99_us"]
                                               / max(bare["late_p99_us"], 1e-3))
    return {"loop": out}


def python_speed(n: int = 20000) -> float:
    """µs of CPU for 100 Python float multiply-adds: how fast this machine runs Python now
    (the twin's step is a few hundred such operations)."""
    start = time.process_time()
    x = 0.0
    for _ in range(n):
        for _ in range(100):
            x = x * 0.5 + 1.0
    return 1e6 * (time.process_time() - start) / n


def machine() -> dict:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cpus": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "processor": platform.processor() or "?",
            "load_avg_1min": float(load[0]), "python_100_flops_us": python_speed()}


def measure(seconds: float = 5.0, listener=None) -> dict:
    """Everything ``bench --loop`` reports, in one run (``listener``: see ``measure_loop``)."""
    out = {"machine": machine()}
    out.update(measure_loop(seconds, listener=listener))
    out.update(twin_speed())
    # the twin's step in units of "100 Python float multiply-adds" on this machine: divide a
    # machine's own python_100_flops_us into 1e3 / this to estimate its real-time factor
    out["twin_step_in_100_flops"] = out["twin_cpu_us_per_step"] / out["machine"][
        "python_100_flops_us"]
    return out
