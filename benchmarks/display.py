"""The participant display's update rate and the delay from a sample's tick to its message
leaving the server, with a real browser connected (targets: >= 30 Hz, <= 50 ms).

    .venv/bin/python -m benchmarks.display [--seconds 20] [--write]

Starts ``lqrl-study serve`` on the twin (the paper's protocol) in a fresh data folder, opens the
participant display and the experimenter console in Debian's headless Chromium (Playwright,
software WebGL), registers a participant, starts the first trial from the console and measures
for ``--seconds`` of the trial:

- in the browser: websocket messages arriving at the participant page per second;
- in serve (its publisher, printed when it stops): display updates per second and, for each
  update, tick -> sent = the controller's clock at the pull minus the newest sample's tick time,
  plus the time from the pull until the update was handed to the network (flushed);
- the 1 kHz loop's timing during the trial, as stored with the trial (rate, lateness, missed).

The browser takes most of a 2-core machine: this is the display's number, not the loop's
(the loop's own benchmark runs without a browser). ``--write`` records the result with the
machine in benchmarks/results/display.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "display.md"
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]
TARGET_HZ, TARGET_MS = 30.0, 50.0
SUMMARY = re.compile(r"participant display: (\d+) updates, ([\d.]+) Hz, tick→sent p50 ([\d.]+) "
                     r"ms, p99 ([\d.]+) ms, max ([\d.]+) ms \(of which tick to pull p99 "
                     r"([\d.]+) ms\)")


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_http(url: str, proc, timeout: float) -> None:
    import urllib.request

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"serve exited with code {proc.returncode}")
        try:
            with urllib.request.urlopen(url, timeout=1.0):
                return
        except OSError:
            time.sleep(0.2)
    raise SystemExit(f"{url} did not answer in {timeout} s")


def _field(page, label: str):
    return page.locator(f"xpath=//label[text()='{label}']/ancestor::div"
                        "[contains(@class,'mantine-Flex-root')][1]//input")


def _press(page, name: str) -> None:
    button = page.get_by_role("button", name=name)
    button.wait_for(state="visible")
    deadline = time.monotonic() + 60
    while not button.is_enabled() and time.monotonic() < deadline:
        time.sleep(0.1)
    button.click(force=True)


def _start_trial(console, participant) -> None:
    """Start the first trial; first leave a safe state the loaded machine may have caused
    (a stalled tick): re-enable, or restart the twin when re-enabling is refused."""
    for _ in range(4):
        console.get_by_text("Loop:").first.wait_for()
        time.sleep(1.0)
        reenable = console.get_by_role("button", name="Re-enable the robot")
        if reenable.is_enabled():
            reenable.click(force=True)
            time.sleep(2.0)
            if reenable.is_enabled():
                _press(console, "Restart the simulated robot")
                time.sleep(3.0)
                continue
        _press(console, "Start familiarisation trial")
        try:
            participant.get_by_text("Follow the green point").wait_for(timeout=20000)
            return
        except Exception:  # refused or tripped at once: try again
            continue
    raise SystemExit("the trial could not be started (the robot keeps tripping)")


def measure(seconds: float) -> dict:
    from playwright.sync_api import sync_playwright

    from study.store import Store

    load_start = os.getloadavg()[0]
    data = Path(tempfile.mkdtemp(prefix="lqrl-bench-display-"))
    cport, pport = _port(), _port()
    log = open(data / "serve.log", "w+")  # noqa: SIM115 - read after the process ends
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli.main", "serve", "--data", str(data), "--console-port",
         str(cport), "--participant-port", str(pport)], cwd=ROOT, stdout=log,
        stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    frames: list[float] = []
    try:
        _wait_http(f"http://127.0.0.1:{cport}", proc, 60)
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(
                tempfile.mkdtemp(prefix="lqrl-chromium-"), executable_path=CHROMIUM,
                headless=True, args=FLAGS, viewport={"width": 1280, "height": 800})
            ctx.set_default_timeout(90000)
            participant = ctx.new_page()
            participant.on("websocket", lambda ws: ws.on(
                "framereceived", lambda _payload: frames.append(time.monotonic())))
            participant.goto(f"http://127.0.0.1:{pport}")
            console = ctx.new_page()
            console.goto(f"http://127.0.0.1:{cport}")
            _field(console, "New code").fill("B01")
            _press(console, "Register new participant")
            console.get_by_text("Participant: B01").wait_for()
            participant.bring_to_front()
            _start_trial(console, participant)
            start = time.monotonic()
            while time.monotonic() - start < seconds:  # (time.sleep would not deliver events)
                participant.wait_for_timeout(50)
            end = time.monotonic()
            ctx.close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(30)
    log.seek(0)
    output = log.read()
    log.close()
    window = [t for t in frames if start <= t <= end]
    result = {"browser_messages_hz": len(window) / (end - start), "seconds": end - start,
              "load_start": load_start}
    m = SUMMARY.search(output)
    if m:
        result |= {"updates": int(m[1]), "display_hz": float(m[2]), "delay_p50_ms": float(m[3]),
                   "delay_p99_ms": float(m[4]), "delay_max_ms": float(m[5]),
                   "in_ring_p99_ms": float(m[6])}
    with Store(data / "lqrl-study.sqlite") as store:
        t = store.trials().iloc[-1]
        result |= {"loop_rate_hz": float(t["rate_hz"]), "loop_late_p99_us": float(
            t["late_p99_us"]), "loop_missed": int(t["missed"]), "trial_status": t["status"]}
    return result


def machine() -> str:
    load = os.getloadavg()
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}; "
            f"load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1/5/15 min)")


def write(result: dict) -> None:
    ok_hz = result.get("display_hz", 0) >= TARGET_HZ
    ok_ms = result.get("delay_p99_ms", 1e9) <= TARGET_MS
    lines = [
        "# Participant display: update rate and tick-to-sent delay",
        "",
        "`.venv/bin/python -m benchmarks.display --write` (serve on the twin, the participant",
        "display and the console open in headless Chromium with software WebGL, the first",
        f"trial measured for {result['seconds']:.0f} s).",
        "",
        f"Machine: {machine()}; at the start {result.get('load_start', float('nan')):.1f}.",
        "",
        "| measure | value | target |",
        "|---|---:|---:|",
        f"| display updates (serve) | {result.get('display_hz', float('nan')):.1f} Hz | "
        f"≥ {TARGET_HZ:.0f} Hz {'✓' if ok_hz else '✗'} |",
        f"| websocket messages at the browser | {result['browser_messages_hz']:.1f} /s | |",
        f"| tick → sent, p50 | {result.get('delay_p50_ms', float('nan')):.1f} ms | |",
        f"| tick → sent, p99 | {result.get('delay_p99_ms', float('nan')):.1f} ms | "
        f"≤ {TARGET_MS:.0f} ms {'✓' if ok_ms else '✗'} |",
        f"| tick → sent, max | {result.get('delay_max_ms', float('nan')):.1f} ms | |",
        f"| of which tick → pull, p99 | {result.get('in_ring_p99_ms', float('nan')):.1f}"
        " ms | |",
        f"| loop rate during the trial | {result['loop_rate_hz']:.1f} Hz | |",
        f"| loop lateness p99 | {result['loop_late_p99_us']:.0f} µs | |",
        f"| missed ticks | {result['loop_missed']} | |",
        "",
        "tick → sent: the controller's clock at the publisher's pull minus the newest sample's",
        "tick time, plus the time until the update was flushed to the websocket",
        "(app/runtime/publisher.py).",
        "One display update costs about 0.8 ms of CPU (measured on its own, no client); the rest",
        "of the delay is the publisher thread waiting for a core while Chromium's software",
        "WebGL (and, on this shared machine, other people's jobs) use both. The trial is the",
        "paper's 35 s",
        "one, stopped by Ctrl-C after the measurement (so it is stored as aborted). Timings on",
        "a shared machine are noisy: compare runs, not single numbers.",
        "",
    ]
    RESULTS.write_text("\n".join(lines))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--write", action="store_true")
    args = p.parse_args(argv)
    if not Path(CHROMIUM).exists():
        print(f"benchmarks.display: {CHROMIUM} is not installed", file=sys.stderr)
        return 2
    result = measure(args.seconds)
    print(json.dumps(result, indent=1))
    if args.write:
        write(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
