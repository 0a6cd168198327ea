"""``lqrl-study serve`` (``app.cli.main.main``) with one addition for tests: once the app has
started,
it registers P01, starts its first trial and prints "trial running" when the trial's samples are
being stored — so that a test can press Ctrl-C mid-trial on the real command.

    python serve_driver.py serve --data D --protocol P --console-port C --participant-port Q
"""

from __future__ import annotations

import sys
import threading

from app_helpers import wait_for

from app.cli.main import main
from app.runtime import rooms as runtime


def _start_a_trial(app) -> None:
    app.desk.register("P01")
    app.desk.start_next()
    if wait_for(lambda: app.desk.session.progress()["samples"] > 200, 60):
        print("trial running", flush=True)


def _patched_start(original):
    def start(self):
        original(self)
        threading.Thread(target=_start_a_trial, args=(self,), daemon=True).start()

    return start


if __name__ == "__main__":  # not when the controller's spawn imports this file
    runtime.StudyApp.start = _patched_start(runtime.StudyApp.start)
    sys.exit(main(sys.argv[1:]))
