"""``lqrl-study simulate`` for the Section 6 scenarios: outputs, JSON keys, bad input."""

import functools
import json
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.section6 import summary as simulations
from app.cli import main as cli
from lqrl.errors import InputError
from study.scenarios import best_case, hypothesis_space
from study.scenarios.kitchen import CONDITIONS, DEFAULT_PERSON, PEOPLE, Person

#: the shape (keys in order, value types) of each scenario's --json and its CSV header, as the
#: code printed them before the Section 6 summaries moved to analysis/ (commit a6241a4)
BEFORE = json.loads((Path(__file__).parents[1] / "analysis" / "data" /
                     "results_before_frames.json").read_text())


def shape(obj):
    """Keys (in order) and the types of the values, the values themselves left out."""
    if isinstance(obj, dict):
        return {k: shape(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [shape(v) for v in obj]
    return type(obj).__name__


def assert_as_before(scenario, printed, out, added=()):
    """The keys that existed before keep their shape; ``added`` keys are new (issue 13)."""
    kept = {k: v for k, v in printed.items() if k not in added}
    assert json.dumps(shape(kept)) == json.dumps(BEFORE["simulate_json_shape"][scenario])
    stem = scenario.replace("-", "_")
    assert json.loads((out / f"{stem}.json").read_text()) == printed
    csv = (out / f"{stem}.csv").read_bytes().decode()
    assert csv.split("\r\n")[0] == BEFORE["simulate_csv_head"][scenario]


def run_cli(*argv):
    return subprocess.run([sys.executable, "-m", "app.cli.main", *argv], capture_output=True,
                          text=True, timeout=120)


def test_observation_model_writes_figure_table_and_prints_exact_json(tmp_path, capsys):
    assert cli.main(["simulate", "observation-model", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert_as_before("observation-model", out, tmp_path, added=("sensitivity",))
    assert list(out) == ["strategies", "sensitivity"]
    assert set(out["strategies"]) == {"share", "lqrl_ideal", "lqrl_actual"}
    for v in out["strategies"].values():
        assert set(v) == {"total_cost", "corrections"}
        assert v["total_cost"] > 0 and isinstance(v["corrections"], int)
    # every simulated person of the kitchen, in order, with each condition's total cost; the
    # default person's row is the headline's
    sens = out["sensitivity"]
    assert [Person(**e["person"]) for e in sens] == list(PEOPLE) and len(sens) >= 3
    for e in sens:
        assert list(e) == ["person", "share", "lqrl_ideal", "lqrl_actual"]
        assert all(e[c] > 0 for c in CONDITIONS)
    default = sens[PEOPLE.index(DEFAULT_PERSON)]
    assert {c: default[c] for c in CONDITIONS} == {
        c: v["total_cost"] for c, v in out["strategies"].items()}
    assert (tmp_path / "observation_model.png").read_bytes()[:4] == b"\x89PNG"
    table = (tmp_path / "observation_model.csv").read_text().splitlines()
    assert table[0].startswith("condition,total_cost") and len(table) == 4


def test_best_case_and_hypothesis_space_json_keys(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(best_case, "run", functools.partial(best_case.run, duration=2.0,
                                                            timing_calls=20))
    monkeypatch.setattr(hypothesis_space, "run", functools.partial(hypothesis_space.run,
                                                                   weights=(0.0, 0.5)))
    assert cli.main(["simulate", "best-case", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert_as_before("best-case", out, tmp_path)
    assert set(out["strategies"]) == {"lqrl", "deform", "replan"}
    for v in out["strategies"].values():
        assert set(v) == {"final_trajectory_error", "final_parameter_error", "human_effort",
                          "update_us_median"}
    assert (tmp_path / "best_case.png").exists() and (tmp_path / "best_case.csv").exists()
    assert cli.main(["simulate", "hypothesis-space", "--out", str(tmp_path), "--json"]) == 0
    assert_as_before("hypothesis-space", json.loads(capsys.readouterr().out), tmp_path)
    assert cli.main(["simulate", "hypothesis-space", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "Section 6: hypothesis-space" in printed and "0.5" in printed  # the rich table
    sweep = json.loads((tmp_path / "hypothesis_space.json").read_text())["sweep"]
    assert [e["hidden_weight"] for e in sweep] == [0.0, 0.5]
    assert set(sweep[0]) == {"hidden_weight", "share", "lqrl_ideal", "lqrl_actual"}


@pytest.mark.parametrize("argv", [
    ["simulate", "worst-case"],
    ["simulate", "best-case", "--seed", "minus-one"],
    ["simulate", "best-case", "--seed", "-3"],
])
def test_bad_scenario_or_seed_is_one_line_and_exit_2(argv):
    r = run_cli(*argv)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "error" in r.stderr
    assert "Traceback" not in r.stderr


def test_unwritable_out_is_one_line_and_exit_2(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    r = run_cli("simulate", "observation-model", "--out", str(blocker / "sub"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "--out" in r.stderr
    assert not (blocker.parent / "observation_model.csv").exists()


def test_unknown_scenario_from_python_is_an_input_error():
    with pytest.raises(InputError, match="unknown scenario 'nope'; choose best-case, "
                                         "observation-model or hypothesis-space"):
        simulations.simulate("nope")
