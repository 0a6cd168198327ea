"""``lqrl-study bench`` (strategy steps): one JSON object with median and p99 per strategy."""

import functools
import json

from app.cli import bench as cmd_bench
from app.cli import main as cli
from benchmarks import strategies


def test_bench_json_has_every_strategy_with_median_and_p99(capsys, monkeypatch):
    monkeypatch.setattr(cmd_bench, "measure", functools.partial(
        strategies.measure, calls=300, replan_calls=2, warmup=20))
    assert cli.main(["bench", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"lqrl", "share", "deform", "replan"}
    for v in out.values():
        assert set(v) == {"median_us", "p99_us"}
        assert 0 < v["median_us"] <= v["p99_us"]
