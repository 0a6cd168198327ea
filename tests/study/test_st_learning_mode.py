"""The learning-mode option: which parameters LQR+L learns in each task (``[tasks.X] learn``)."""

import dataclasses

import numpy as np
import pytest
from st_helpers import paper_dict, to_toml

from hardware.control.controller import run_trial
from hardware.robots.sim import LinearJoints
from lqrl.errors import InputError
from person.models import RealisticParticipant
from study.protocol import load_protocol, parse_protocol


def test_the_paper_protocol_learns_shape_and_timing_in_separate_modes_like_the_program():
    p = load_protocol()
    assert {name: t.learn for name, t in p.tasks.items()} == {
        "training": "shape", "global": "shape", "local": "shape", "timing": "timing"}
    shape = p.trial_spec("lqrl", "global").strategy_options["alpha"]
    timing = p.trial_spec("lqrl", "timing").strategy_options["alpha"]
    assert shape == [1.0] * 6 + [0.0] and timing == [0.0] * 6 + [1.0]
    assert "alpha" not in p.trial_spec("share", "global").strategy_options  # LQR+L only


def test_learn_both_keeps_every_rate_and_the_choice_is_part_of_the_study(tmp_path):
    raw = paper_dict()
    for task in raw["tasks"].values():
        task["learn"] = "both"
    both = parse_protocol(raw, "both")
    assert both.trial_spec("lqrl", "global").strategy_options["alpha"] == [1.0] * 7
    assert both.fingerprint != load_protocol().fingerprint
    (tmp_path / "p.toml").write_text(to_toml(raw))
    assert load_protocol(tmp_path / "p.toml").learning_rates(1.0, "both") == [1.0] * 7
    stored = parse_protocol(both.to_dict(), "stored")  # the stored form keeps the choice
    assert stored.fingerprint == both.fingerprint and stored.tasks["timing"].learn == "both"


@pytest.mark.parametrize("value", ["path", "all", 3])
def test_a_bad_learning_mode_is_one_input_error(value):
    raw = paper_dict()
    raw["tasks"]["global"]["learn"] = value
    with pytest.raises(InputError, match=r"tasks\.global\.learn"):
        parse_protocol(raw, "bad.toml")


@pytest.mark.parametrize("task, frozen, moving", [("global", [6], [0, 1]),
                                                  ("timing", [0, 1, 2, 3, 4, 5], [6])])
def test_a_trial_learns_only_its_modes_parameters(task, frozen, moving):
    spec = dataclasses.replace(load_protocol().trial_spec("lqrl", task), duration=4.0,
                               ramp=0.5)
    robot = LinearJoints([0.01254, 0.00739, 0.0030], [0.0252, 0.0019, 0.0029])
    s = run_trial(robot, spec, RealisticParticipant(seed=3))
    theta = s["theta"]
    assert np.all(theta[:, frozen] == theta[0, frozen])
    assert np.any(np.abs(theta[-1, moving] - theta[0, moving]) > 1e-3)
