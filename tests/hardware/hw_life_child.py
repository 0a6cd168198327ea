"""Child scripts for test_hw_controller_life (run as their own process: a failure there may be a
segmentation fault, which must not take pytest down).

    python hw_life_child.py replace N    replace the controller N times while two threads read
                                         and write its shared memory; prints "ok" at the end
    python hw_life_child.py orphan FILE  start a controller, write its pid to FILE once it has
                                         mapped its shared memory, and die at once (as kill -9)
"""

from __future__ import annotations

import os
import sys
import threading
import time

from hardware.realtime.process import ControllerProcess


def replace(n: int) -> None:
    current = {"p": ControllerProcess("twin", participant="spring", priority=False)}
    current["p"].start()
    done = threading.Event()
    calls = [0, 0]

    def status_reader():  # the publisher and the console
        while not done.is_set():
            p = current["p"]
            p.status()
            p.lost  # noqa: B018 - reads the ring's counter
            calls[0] += 1

    def sample_reader():  # the recorder, the heartbeat and the drag handle
        while not done.is_set():
            p = current["p"]
            p.drain()
            p.heartbeat()
            p.set_handle([0.0, 0.1, 0.0])
            calls[1] += 1

    threads = [threading.Thread(target=f, daemon=True) for f in (status_reader, sample_reader)]
    for t in threads:
        t.start()
    for _ in range(n):
        old = current["p"]
        old.stop()  # the readers may be inside it right now
        new = ControllerProcess("twin", participant="spring", priority=False)
        new.start()
        current["p"] = new
    time.sleep(0.2)
    done.set()
    for t in threads:
        t.join()
    current["p"].stop()
    print(f"ok {calls[0]} {calls[1]}", flush=True)


def orphan(path: str) -> None:
    p = ControllerProcess("twin", participant="none", priority=False)
    threading.Thread(target=p.start, daemon=True).start()
    while p._proc is None or p._proc.pid is None:
        time.sleep(0.001)
    pid, ring = p._proc.pid, p._mem.ring.name
    while True:  # until the child has attached to the ring: it is building its loop now
        try:
            with open(f"/proc/{pid}/maps") as f:
                if ring in f.read():
                    break
        except FileNotFoundError:
            break
        time.sleep(0.001)
    with open(path, "w") as f:
        f.write(str(pid))
    os._exit(0)


if __name__ == "__main__":
    if sys.argv[1] == "replace":
        replace(int(sys.argv[2]))
    else:
        orphan(sys.argv[2])
