"""The protocol: the paper's study by default, TOML files with errors that name file and key."""

import numpy as np
import pytest

from hardware.control.trial import build_strategy
from lqrl.errors import InputError
from study.protocol import load_protocol, parse_protocol, protocol_from_json


def test_the_default_is_the_papers_study():
    p = load_protocol()
    assert p.strategies == ["share", "deform", "lqrl"]
    assert set(p.tasks) == {"training", "global", "local", "timing"}
    assert p.recorded_tasks == ["global", "local", "timing"]
    assert p.tasks["global"].theta0 == (0.2, 0.1, 0.0, 0.2, 0.2, 0.0, 1.0)
    assert p.tasks["timing"].theta_star[6] == 0.5
    assert p.tasks["timing"].theta0[5] == pytest.approx(np.pi / 8)
    assert (p.duration, p.ramp, p.practice_trials) == (35.0, 5.0, 1)
    assert [it.reverse for it in p.questionnaire] == [False, True] * 4
    assert len({it.topic for it in p.questionnaire}) == 4
    assert p.Q.shape == (6, 6) and p.R.shape == (3, 3)


def test_lqr_gains_land_near_the_authors_pd_gains():
    K = load_protocol().gain()
    np.testing.assert_allclose(np.diag(K[:, :3]), [6.25, 5.0, 5.0], rtol=1e-6)
    kd = np.diag(K[:, 3:])
    authors = np.array([0.29, 0.25, 0.0625])
    # an LQR cannot be less damped than ζ = 1/√2: Kd is at that bound, at most ~3x the PD's
    assert np.all(kd >= authors * 0.99) and np.all(kd <= authors * 3)
    p = load_protocol()
    M, b, kp = np.array(p.inertia), np.array(p.damping), np.diag(K[:, :3])
    np.testing.assert_allclose(kd, np.sqrt(b**2 + 2 * M * kp) - b, rtol=0.01)


def test_the_plant_is_the_twin_linearised_at_rest():
    from hardware.robots import owparams, wrist_model
    p = load_protocol()
    at_rest = wrist_model.mass_matrix(wrist_model.WristModel(), np.zeros(3)).diagonal()
    np.testing.assert_allclose(p.inertia, at_rest, rtol=0.01)
    np.testing.assert_allclose(p.damping, owparams.DAMPING)


def test_trial_spec_builds_each_strategy_with_the_papers_settings():
    p = load_protocol()
    spec = p.trial_spec("lqrl", "timing")
    assert spec.theta0 == p.tasks["timing"].theta0 and spec.duration == 35.0
    s = build_strategy(spec)
    np.testing.assert_array_equal(s.rule.rates(7), [0, 0, 0, 0, 0, 0, 1])  # learn = "timing"
    assert s.rule.lambda2 == 0.0 and s.rule.timing.step == 0.002
    assert build_strategy(p.trial_spec("share", "local")).quiet == 1.0
    d = build_strategy(p.trial_spec("deform", "global"))
    assert d.N == 1000 and d.mu == 0.001
    with pytest.raises(InputError, match="not in protocol"):
        p.trial_spec("replan", "global")
    with pytest.raises(InputError, match="not in protocol"):
        p.trial_spec("lqrl", "stirring")


def test_stored_form_round_trips_and_fingerprints_differ_when_the_study_differs():
    p = load_protocol()
    q = protocol_from_json(p.to_json())
    assert q.fingerprint == p.fingerprint
    np.testing.assert_array_equal(q.gain(), p.gain())
    raw = p.to_dict()
    raw["study"]["duration"] = 30.0
    assert parse_protocol(raw, "x").fingerprint != p.fingerprint


def _write(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


GOOD = (load_protocol().to_dict())


@pytest.mark.parametrize("edit, key, what", [
    (lambda r: r["tasks"]["global"].update(theta0=[0.1, 0.2]), "tasks.global.theta0",
     "7 numbers"),
    (lambda r: r["study"].update(duration=-1.0), "study.duration", "> 0"),
    (lambda r: r["study"].update(strategies=["lqrl", "replan"]), "study.strategies",
     "simulation only"),
    (lambda r: r["study"].update(strategies=["lqrl", "teleport"]), "study.strategies",
     "unknown strategy"),
    (lambda r: r["strategies"]["share"].update(speed=3), "strategies.share.speed",
     "unknown key"),
    (lambda r: r["cost"].update(R=[1.0, -1.0, 1.0]), "cost.R", "positive definite"),
    (lambda r: r["questionnaire"][1].update(reverse="yes"), "questionnaire[1].reverse",
     "true or false"),
    (lambda r: r["study"].update(ramp=40.0), "study.ramp", "shorter"),
    (lambda r: r.update(extra={}), "extra", "unknown section"),
    (lambda r: r.update({"\n": None}), '"\\n"', "unknown section"),  # found by the junk test
    (lambda r: r["strategies"]["share"].update(kp=[1.0, 1.0, 1.0]), "strategies.share.kd",
     "give both"),
])
def test_bad_protocol_names_the_file_the_key_and_the_problem(tmp_path, edit, key, what):
    import copy

    raw = copy.deepcopy(GOOD)
    edit(raw)
    with pytest.raises(InputError) as err:
        parse_protocol(raw, str(tmp_path / "bad.toml"))
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 'bad.toml'}: {key}") and what in msg and "\n" not in msg


def test_unreadable_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_protocol(tmp_path / "nope.toml")
    with pytest.raises(InputError, match="not valid TOML"):
        load_protocol(_write(tmp_path, "[study\nname = 1"))


def test_a_toml_file_loads(tmp_path):
    path = _write(tmp_path, """
[study]
name = "two"
strategies = ["lqrl", "share"]
duration = 10.0
ramp = 1.0
practice_trials = 0
[cost]
Q = [100.0, 100.0, 100.0, 1.0, 1.0, 1.0]
R = [1.0, 1.0, 1.0]
[plant]
inertia = [0.01, 0.01, 0.005]
[tasks.only]
theta0 = [0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0]
theta_star = [0.4, 0.3, 0.1, 0.0, 0.0, 0.0, 1.0]
[strategies.lqrl]
alpha = 0.5
[strategies.share]
kp = [6.25, 5.0, 5.0]
kd = [0.29, 0.25, 0.0625]
""")
    p = load_protocol(path)
    assert p.strategies == ["lqrl", "share"] and p.questionnaire == []
    assert build_strategy(p.trial_spec("lqrl", "only")).rule.rates(7)[0] == 0.5
    assert p.source == str(path)
    share = p.trial_spec("share", "only")  # its own PD gain (the authors'), LQR+L the LQR's
    np.testing.assert_allclose(np.asarray(share.gain)[:, 3:], np.diag([0.29, 0.25, 0.0625]))
    assert "kp" not in share.strategy_options
    np.testing.assert_allclose(p.trial_spec("lqrl", "only").gain, p.gain())
