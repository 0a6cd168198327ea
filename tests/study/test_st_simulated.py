"""Simulated studies end to end: a real study file, synthetic answers, export, the CLI."""

import csv
import json
import sqlite3

import numpy as np
import pytest
from st_helpers import tiny_dict, to_toml

from app.cli.main import main
from hardware.control.samples import INTERACTING, RAMP, sample_dtype
from lqrl.trajectories import WristFamily
from study.answers import Experience, experience, synthetic_answers, topic_scores
from study.protocol import load_protocol
from study.store import SCRATCH_PAGE_SIZE, Store, find_studies


def test_the_toml_helper_round_trips_the_tiny_protocol(tiny_toml, tiny_protocol):
    assert load_protocol(tiny_toml).fingerprint == tiny_protocol.fingerprint


@pytest.fixture(scope="module")
def simulated(tmp_path_factory, dask_cluster):
    """Two participants of the tiny protocol, simulated through the CLI on the run's Dask
    cluster (two workers)."""
    root = tmp_path_factory.mktemp("sim")
    proto = root / "tiny.toml"
    proto.write_text(to_toml(tiny_dict()))
    code = main(["simulate", "study", "--participants", "2", "--seed", "7",
                 "--scheduler", dask_cluster, "--data", str(root / "data"),
                 "--protocol", str(proto)])
    assert code == 0
    return root, proto


def test_simulated_study_is_a_complete_synthetic_study(simulated):
    root, _ = simulated
    (path,) = find_studies(root / "data")
    with Store(path) as store:
        trials = store.trials()
        assert len(trials) == store.count_trials() == 2 * 21
        assert set(trials["status"]) == {"complete"}
        assert trials["synthetic"].all() and store.participants()["synthetic"].all()
        p = store.protocol()
        n = int(round(p.duration / p.dt))
        assert (trials["n_samples"] == n).all()
        assert (trials["robot"] == "twin").all()  # simulate study's default robot
        fields = [d.name for d in p.demographics]
        assert fields and store.participants()[fields].isna().all(axis=None)  # none: n/a
        s = store.samples(int(trials["trial_id"].iloc[-1]))
        assert s.dtype == sample_dtype(3, 7) and np.allclose(np.diff(s["t"]), p.dt)
        answers = store.answers()
        assert len(answers) == 2 * 3 * 8 and answers["synthetic"].all()
        assert answers["value"].between(1, 7).all()
        assert store.integrity_check() == "ok"
    assert not list((root / "data").glob("*.partial*"))
    # built with its journal in memory, it ends a study like any other: WAL, 64 KiB pages
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert con.execute("PRAGMA page_size").fetchone()[0] == SCRATCH_PAGE_SIZE == 65536
    con.close()


def test_the_same_seed_gives_the_same_study(simulated, tmp_path, shared_dask):
    root, proto = simulated
    assert main(["simulate", "study", "--participants", "2", "--seed", "7",
                 "--data", str(tmp_path), "--protocol", str(proto)]) == 0
    with Store(find_studies(root / "data")[0]) as a, Store(find_studies(tmp_path)[0]) as b:
        assert a.answers()["value"].tolist() == b.answers()["value"].tolist()
        ta, tb = a.trials(), b.trials()
        columns = ["trial_id", "participant", "step", "strategy", "task", "kind", "n_samples"]
        assert ta[columns].equals(tb[columns])  # written in the same order, whoever finished
        for trial in ta["trial_id"]:
            assert a.samples(int(trial)).tobytes() == b.samples(int(trial)).tobytes()


def test_export_writes_tidy_csv(simulated, tmp_path):
    root, _ = simulated
    out = tmp_path / "csv"
    assert main(["export", str(root / "data"), "--out", str(out)]) == 0
    (folder,) = [p for p in out.iterdir()]
    with open(folder / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 9 and {r["kind"] for r in rows} == {"recorded"}
    with open(folder / "answers.csv") as f:
        assert len(list(csv.DictReader(f))) == 2 * 24
    with open(folder / rows[0]["samples_file"]) as f:
        reader = csv.DictReader(f)
        ticks = list(reader)
    assert len(ticks) == 300 and "theta_g" in reader.fieldnames and "u_h_RU" in reader.fieldnames
    assert "ceded" in reader.fieldnames  # Share's ticks with the robot in the person's hands


def test_bad_folders_are_one_line_errors_and_nothing_is_written(tmp_path, capsys):
    (tmp_path / "notes.sqlite").write_text("not a database")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["export", str(tmp_path)]) == 2
    assert main(["export", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("lqrl-study: error:") for line in err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before



def test_a_study_from_a_changed_population_records_the_change_and_differs(tmp_path, capsys,
                                                                          shared_dask):
    """``--person``: the same people with one trait moved; the study file says so. (Trials of
    4 s: long enough after the ramp for the person's pushes, where the traits show.)"""
    proto = tmp_path / "short.toml"
    proto.write_text(to_toml(tiny_dict(duration=4.0, ramp=0.5)))
    args = ["simulate", "study", "--participants", "1", "--seed", "3",
            "--robot", "linear", "--recorded-only", "--json", "--protocol", str(proto)]
    assert main([*args, "--data", str(tmp_path / "a")]) == 0
    assert main([*args, "--data", str(tmp_path / "b"), "--person", "pause=1.2,0.25",
                 "--person", "hold=0.5,0.3"]) == 0
    summaries = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert summaries[0]["person"] == {}
    assert summaries[1]["person"] == {"pause": [1.2, 0.25], "hold": [0.5, 0.3]}
    stored = []
    for name in ("a", "b"):
        (path,) = find_studies(tmp_path / name)
        con = sqlite3.connect(path)
        stored.append(json.loads(con.execute(
            "SELECT value FROM meta WHERE key = 'simulated_person'").fetchone()[0]))
        con.close()
    assert stored == [{}, {"pause": [1.2, 0.25], "hold": [0.5, 0.3]}]
    with Store(find_studies(tmp_path / "a")[0]) as a, Store(find_studies(tmp_path / "b")[0]) as b:
        trial_a, trial_b = (int(s.trials()["trial_id"].iloc[0]) for s in (a, b))
        assert a.samples(trial_a).tobytes() != b.samples(trial_b).tobytes()


def test_a_population_change_that_makes_no_person_is_one_line_before_anything_runs(
        tmp_path, capsys):
    for change in ("hold=1.0", "nope=1,0.1", "delay=0.5,0.02"):
        with pytest.raises(SystemExit) as stop:  # argparse's exit, before any command runs
            main(["simulate", "study", "--participants", "1", "--data", str(tmp_path),
                  "--person", change])
        assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all("error: argument --person:" in line for line in err)
    assert "simulating on Dask" not in "".join(err) and not any(tmp_path.iterdir())

def _samples(reached, interacting=0.5, resisting=0.0):
    """Correct FE position 0.3 rad; the desired one moves from 0 to ``reached`` (θ stays 0);
    the robot pushes back with ``resisting`` N·m on FE while the person interacts."""
    n = 10_000
    s = np.zeros(n, sample_dtype(3, 7))
    s["t"] = np.arange(n) * 1e-3
    s["flags"][:1000] = RAMP
    s["xi_star"][:, 1] = 0.3
    s["xi"][:, 1] = np.linspace(0.0, reached, n)
    s["flags"][1000:1000 + int(interacting * 9000)] |= INTERACTING
    s["u_r"][1000:1000 + int(interacting * 9000), 1] = resisting
    return s


def test_the_answer_model_follows_what_the_participant_experienced():
    family = WristFamily()
    learned = experience(_samples(0.3, interacting=0.2), family, effort=0.1, strength=2.0)
    stuck = experience(_samples(0.0, interacting=0.9, resisting=1.5), family, effort=1.2,
                       strength=2.0)
    assert learned.learned > 0.8 and stuck.learned == 0.0
    assert learned.interacting < stuck.interacting
    assert learned.resisted == 0.0 and stuck.resisted == pytest.approx(0.75)
    assert learned.effort == pytest.approx(0.05) and stuck.effort == pytest.approx(0.6)
    p = load_protocol()
    rng = np.random.default_rng(0)
    good = [synthetic_answers(p, [learned], rng, 0.0) for _ in range(20)]
    bad = [synthetic_answers(p, [stuck], rng, 0.0) for _ in range(20)]
    mean = lambda answers, item: np.mean([a[item] for a in answers])  # noqa: E731
    for positive, negative in (("learned", "not_learned"), ("quick", "slow"),
                               ("little_effort", "much_force")):
        assert mean(good, positive) > mean(bad, positive) + 3
        assert mean(good, negative) < mean(bad, negative) - 3
    assert all(1 <= v <= 7 for a in good + bad for v in a.values())
    assert isinstance(learned, Experience)


def test_the_answer_model_counts_the_time_share_had_ceded_the_robot_as_interacting():
    from hardware.control.samples import CEDED

    family = WristFamily()
    s = _samples(0.0, interacting=0.0)
    s["flags"][1000:5500] |= CEDED  # the person moved the robot, unmeasured, half the trial
    assert experience(s, family, 0.0, 2.0).interacting == pytest.approx(0.5, abs=0.01)


def test_the_persons_effort_is_the_torque_they_applied_even_where_the_robot_cannot_see_it():
    # a push inside the deadband is invisible to the robot's sensors, not to the person
    from person.models import RealisticParticipant
    from person.population import Traits

    tr = Traits(delay=0.2, kp=np.full(3, 4.0), kv=np.zeros(3), strength=np.full(3, 0.1),
                engage=0.01, release=0.005, hold=100.0, pause=0.0, muscle=0.001, noise=0.0,
                noise_rel=0.0)
    p = RealisticParticipant(traits=tr)
    x, target = np.zeros(6), np.array([0.5, 0, 0, 0, 0, 0])
    for k in range(1000):
        p.torque(k * 1e-3, x, x, target)
    assert p.effort == pytest.approx(0.1 * 0.8, rel=0.01)  # 0.1 N·m from 0.2 s to 1 s
    assert p.contact == pytest.approx(0.8, abs=0.002)  # they had hold from 0.2 s on
    p.reset(1)
    assert p.effort == 0.0 and p.contact == 0.0


def test_a_robot_that_gives_way_but_keeps_its_trajectory_is_rated_half_quick():
    # Share: no push-back while they interact, but the trajectory never changes; the speed
    # items ask both how readily it responded and whether "it took a while to change"
    family = WristFamily()
    learns = experience(_samples(0.3, interacting=0.3), family, 0.1, 2.0)
    yields = experience(_samples(0.0, interacting=0.3), family, 0.1, 2.0)
    resists = experience(_samples(0.0, interacting=0.3, resisting=1.5), family, 0.1, 2.0)
    speed = [topic_scores([e])["speed"] for e in (learns, yields, resists)]
    assert speed[0] == pytest.approx(0.5 + 0.5 * learns.learned) and learns.learned > 0.8
    assert speed[1] == 0.5 and yields.learned == 0.0 and yields.resisted == 0.0
    assert speed[2] == 0.0  # pushed back with 0.75 of their strength: past the ½ that is slow


def test_holding_on_longer_is_more_effort_at_the_same_force():
    family = WristFamily()
    brief = experience(_samples(0.0), family, effort=0.1, strength=2.0, held=0.1)
    long = experience(_samples(0.0), family, effort=0.1, strength=2.0, held=0.6)
    e_brief, e_long = topic_scores([brief])["effort"], topic_scores([long])["effort"]
    assert e_brief - e_long == pytest.approx(0.25, abs=1e-9)  # ½ of the 0.5 more of the trial
    assert brief.held == 0.1 and long.held == 0.6


def test_a_simulated_study_measures_u_h_through_the_current_sense_filter_and_deadband():
    # the study's robot reports current sense, and the controller estimates u_h from it as on
    # the OpenWrist (Butterworth + deadband); a push inside the deadband is never seen. On the
    # old code (sensor="ideal") the person's torque went to the learning rule as it was.
    import dataclasses

    from hardware.control.controller import run_trial
    from hardware.control.estimator import DEADBAND, HumanTorqueEstimator
    from hardware.robots.factory import make_robot
    from person.models import RealisticParticipant
    from person.population import Traits
    from study.simulated import ROBOTS

    protocol = load_protocol()

    def twin():  # the simulated study's robot
        return make_robot("twin", seed=1, dt=protocol.dt, options=ROBOTS["twin"])

    robot = twin()
    assert robot.sensor == "current"
    estimator = robot.make_estimator()
    assert isinstance(estimator, HumanTorqueEstimator)
    np.testing.assert_array_equal(estimator.deadband, DEADBAND)
    weak = dataclasses.replace(Traits.sample(4), strength=np.full(3, 0.1), noise=0.0,
                               noise_rel=0.0)
    spec = dataclasses.replace(protocol.trial_spec("lqrl", "global"), duration=3.0, ramp=0.5)
    s = run_trial(robot, spec, RealisticParticipant(traits=weak))
    nobody = run_trial(twin(), spec, None)
    # a 0.1 N·m push is inside the deadband: measured exactly as no one, nothing learned
    np.testing.assert_array_equal(s["u_h"], nobody["u_h"])
    assert np.all(s["theta"] == s["theta"][0])
    strong = run_trial(twin(), spec, RealisticParticipant(seed=4))
    assert np.any(strong["theta"][-1] != strong["theta"][0])


def test_share_counts_the_time_it_has_ceded_the_robot_as_interaction():
    # with Share's gains off the motors idle: the current sense sees none of the person's
    # torque, yet they are moving the robot. The tick is flagged CEDED and counted.
    import dataclasses

    from analysis.metrics import interaction_time
    from hardware.control.controller import run_trial
    from hardware.control.samples import CEDED
    from hardware.robots.factory import make_robot
    from person.models import RealisticParticipant
    from study.simulated import ROBOTS

    protocol = load_protocol()
    spec = dataclasses.replace(protocol.trial_spec("share", "global"), duration=6.0, ramp=0.5)
    s = run_trial(make_robot("twin", seed=2, dt=protocol.dt, options=ROBOTS["twin"]),
                  spec, RealisticParticipant(seed=5))
    ceded = (s["flags"] & CEDED) != 0
    measured = np.linalg.norm(s["u_h"], axis=1) > protocol.interaction_threshold
    assert ceded.sum() > 10 * measured.sum() > 0
    assert np.all(s["u_r"][ceded] == 0.0)
    assert interaction_time(s, protocol.interaction_threshold) == pytest.approx(
        np.sum(ceded | measured) * protocol.dt)
