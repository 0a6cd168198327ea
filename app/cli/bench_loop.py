"""``lqrl-study bench --loop``: the 1 kHz controller with the twin, idle, bare, with the UI
streaming and with ``serve --lsl``'s outlets fed (an inlet reading them, as LabRecorder would),
and the twin's unpaced speed."""

from __future__ import annotations

import json
import os
import threading
import time

import numpy as np

from benchmarks.loop import measure


class _LslFed:
    """``serve --lsl``'s outlets (app.lab.lsl) on one controller, with an inlet in this process
    reading the samples stream; ``stats()``: samples pushed and received, and how far the
    received time stamps are from their ticks (origin + t on the LSL clock)."""

    def __init__(self, proc):
        import pylsl

        from app.lab.lsl import SAMPLES_STREAM, LslOutlets, use_loopback_only

        use_loopback_only(f"lqrl-bench-{os.getpid()}")  # nothing leaves this machine
        self.proc = proc
        self.outlets = LslOutlets("bench", self._origin, source="bench")
        self.outlets.event("session_start", "bench", {"participant": "bench"})
        found = pylsl.resolve_byprop("name", SAMPLES_STREAM, 1, 10.0)
        self.inlet = pylsl.StreamInlet(found[0], max_buflen=60)
        self.inlet.open_stream(10.0)
        self.received, self.worst = 0, 0.0
        self.feed_cpu = 0.0  # CPU seconds of the recorder's side (samples: status, rows, queue)
        self._origins: set[float] = set()  # every trial origin the outlets were given
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _origin(self):
        origin = self.proc.status().origin
        self._origins.add(origin)
        return origin

    def samples(self, batch, trial) -> None:
        began = time.thread_time()
        self.outlets.samples(batch, trial)
        self.feed_cpu += time.thread_time() - began

    def _read(self) -> None:
        while not self._stop.is_set():
            chunk, stamps = self.inlet.pull_chunk(timeout=0.2)
            if stamps:  # each stamp is some origin + t on the LSL clock: how far from it?
                at = np.asarray(stamps) - np.asarray(chunk)[:, 0] - self.outlets.offset
                origins = np.fromiter(self._origins, float)
                err = np.abs(at[:, None] - origins[None, :]).min(axis=1)
                self.worst = max(self.worst, float(err.max()))
                self.received += len(stamps)

    def close(self) -> None:
        """Let the inlet take what was pushed (the feeding has stopped), then close."""
        deadline, seen = time.monotonic() + 5.0, -1
        while time.monotonic() < deadline and (self.received < self.outlets.pushed
                                               or seen != self.outlets.pushed):
            seen = self.outlets.pushed
            time.sleep(0.2)
        self._stop.set()
        self._thread.join(2.0)
        self.outlets.close()

    def stats(self) -> dict:
        pushed = max(self.outlets.pushed, 1)
        return {"lsl_pushed": self.outlets.pushed, "lsl_received": self.received,
                "lsl_stamp_error_max_us": 1e6 * self.worst,
                "lsl_cpu_us_per_sample": 1e6 * (self.outlets.cpu + self.feed_cpu) / pushed}


def run(args) -> int:
    results = measure(seconds=args.seconds, listener=_LslFed)
    if args.json:
        print(json.dumps(results))
        return 0
    from rich.console import Console
    from rich.table import Table

    loop = results["loop"]
    table = Table(title=f"1 kHz controller loop with the twin ({args.seconds:g} s each, "
                        f"priority: {loop['priority']}, tick: {loop['tick']})")
    for h in ("condition", "rate (Hz)", "p50 late (µs)", "p99 late (µs)", "max late (µs)",
              "missed", "tick's work p50 / p99 (µs)"):
        table.add_column(h, justify="left" if h == "condition" else "right")
    for name in ("idle", "bare", "with_ui", "with_listener"):
        v = loop[name]
        label = "with LSL" if name == "with_listener" else name.replace("_", " ")
        table.add_row(label, f"{v['rate_hz']:.3f}", f"{v['late_p50_us']:.1f}",
                      f"{v['late_p99_us']:.1f}", f"{v['late_max_us']:.0f}", str(v["missed"]),
                      f"{v['busy_p50_us']:.1f} / {v['busy_p99_us']:.1f}")
    console = Console()
    console.print(table)
    console.print(f"idle between trials: the controller takes "
                  f"{loop['idle']['cpu_pct_of_a_core']:.0f} % of a core "
                  "(it sleeps its whole wait there; in a trial it spins the last 0.3 ms)")
    lsl = loop["with_listener"]
    console.print(f"LSL: {lsl['lsl_pushed']} samples pushed, {lsl['lsl_received']} received by "
                  f"an inlet, time stamps at most {lsl['lsl_stamp_error_max_us']:.1f} µs from "
                  f"their ticks, {lsl['lsl_cpu_us_per_sample']:.1f} µs of this process's CPU "
                  f"per sample; p99 with LSL / bare: "
                  f"{loop['p99_ratio_listener_over_bare']:.2f} (target ≤ 2)")
    console.print(f"p99 with UI / bare: {loop['p99_ratio_ui_over_bare']:.2f} (target ≤ 2); "
                  f"twin unpaced: {results['twin_realtime_factor']:.0f}× real time "
                  f"({results['twin_realtime_factor_cpu']:.0f}× per CPU second; target ≥ 50), "
                  f"whole trial: {results['trial_realtime_factor']:.0f}×; "
                  f"load average {results['machine']['load_avg_1min']:.1f} on "
                  f"{results['machine']['cpus']} CPUs")
    return 0
