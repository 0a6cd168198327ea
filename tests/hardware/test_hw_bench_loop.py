"""``bench --loop``'s report has the agreed shape (its numbers are measured, never asserted)."""

import json

from app.cli.main import main
from benchmarks import loop


def test_loop_benchmark_reports_both_conditions_from_one_run(monkeypatch, capsys):
    short = loop.twin_speed
    monkeypatch.setattr(loop, "twin_speed", lambda seconds=35.0: short(0.5))
    main(["bench", "--loop", "--seconds", "0.3", "--json"])
    out = json.loads(capsys.readouterr().out)  # stdout is the JSON only
    for name in ("bare", "with_ui", "with_listener"):
        for key in ("rate_hz", "late_p50_us", "late_p99_us", "late_max_us", "missed",
                    "busy_p50_us", "busy_p99_us"):
            assert key in out["loop"][name]
        assert out["loop"][name]["ticks"] > 100
    assert out["loop"]["with_ui"]["frames_per_s"] > 0
    from hardware.control import compiled_tick  # the tick the loop said it ran

    jit = compiled_tick.TICK == "compiled" and not compiled_tick.numba.config.DISABLE_JIT
    assert out["loop"]["tick"] == ("compiled" if jit else "python")
    idle = out["loop"]["idle"]  # between trials, before the first: timing and the CPU share
    for key in ("rate_hz", "late_p50_us", "late_p99_us", "late_max_us", "missed"):
        assert key in idle
    assert idle["rate_hz"] > 0 and idle["cpu_pct_of_a_core"] > 0
    lsl = out["loop"]["with_listener"]  # serve --lsl's outlets, read by an inlet
    assert lsl["lsl_received"] == lsl["lsl_pushed"] > 100
    assert lsl["lsl_stamp_error_max_us"] < 1.0
    assert out["twin_realtime_factor"] > 0 and out["machine"]["cpus"] >= 1
