"""Synthetic recorded trials and study files for the analysis tests (the store's layout).

A module of its own (not conftest) so that the tests can import it by a unique name."""

import numpy as np

from hardware.control.samples import sample_dtype


def synthetic_samples(duration=10.0, fs=1000.0, n=3, m=7):
    """An empty trial of ``duration`` s at ``fs`` Hz with the times filled in."""
    t = np.arange(int(round(duration * fs))) / fs
    s = np.zeros(t.size, dtype=sample_dtype(n, m))
    s["t"] = t
    return s


STRATEGY_SPEED = {"share": 0.0, "deform": 0.3, "lqrl": 2.0}  # how fast θ approaches θ* (1/s)


def synthetic_trial(protocol, strategy, task, rng, duration=3.0, fs=200.0):
    """A structured fake trial: θ moves toward θ* at a strategy-dependent rate, the robot
    tracks ξ(θ) with a lag, the person pushes by the remaining error (with noise)."""
    from hardware.control.trial import build_family

    fam = build_family(protocol.trial_spec(strategy, task))
    t0 = protocol.tasks[task]
    th0, ths = np.array(t0.theta0), np.array(t0.theta_star)
    s = synthetic_samples(duration, fs, fam.n_joints, fam.n_params)
    t = s["t"]
    w = 1 - np.exp(-STRATEGY_SPEED[strategy] * rng.uniform(0.7, 1.3) * t)
    theta = th0 + w[:, None] * (ths - th0)
    xi = np.array([fam.state(th, tt) for th, tt in zip(theta, t, strict=True)])
    xs = fam.sample(ths, t)
    lag = int(0.05 * fs)
    x = np.vstack([np.repeat(xi[:1], lag, axis=0), xi[:-lag]]) + rng.normal(0, 1e-3, xi.shape)
    n = fam.n_joints
    s["q"], s["qd"] = x[:, :n], x[:, n:]
    s["xi"], s["xi_star"], s["theta"] = xi, xs, theta
    s["u_h"] = 2.0 * (xs - xi)[:, :n] + rng.normal(0, 2e-3, (t.size, n))
    s["u_r"] = 5.0 * (xi - x)[:, :n]
    return s


def write_study(path, n=4, seed=0, duration=3.0, fs=200.0, synthetic=True, skip=(),
                answers=True, codes=None, demographics=None):
    """A study file with ``n`` participants, every recorded condition and the questionnaire.

    ``skip``: (participant code, strategy, task) cells left without a complete trial;
    ``demographics``: code -> their answers to the protocol's demographic fields.
    """
    import json

    from study.protocol import load_protocol
    from study.store import Store

    protocol = load_protocol()
    rng = np.random.default_rng(seed)
    codes = codes or [f"P{k + 1:02d}" for k in range(n)]
    with Store(path, create=True, protocol=protocol, durable=False) as store:
        for code in codes:
            pid = store.add_participant(code, synthetic=synthetic, seed=seed,
                                        demographics=(demographics or {}).get(code))
            sid = store.add_session(pid, protocol.strategies, protocol.recorded_tasks, 9)
            step = 0
            for strategy in protocol.strategies:
                for task in protocol.recorded_tasks:
                    step += 1
                    fam_n = 3
                    tid, _ = store.begin_trial(
                        session_id=sid, participant_id=pid, step=step, block=0,
                        strategy=strategy, task=task, kind="recorded",
                        spec_json=json.dumps({}), n_joints=fam_n, n_params=7,
                        synthetic=synthetic)
                    s = synthetic_trial(protocol, strategy, task, rng, duration, fs)
                    store.append_samples(tid, s)
                    status = "aborted" if (code, strategy, task) in skip else "complete"
                    store.finish_trial(tid, status)
                if answers:
                    good = strategy == "lqrl"
                    vals = {}
                    for it in protocol.questionnaire:
                        agree = int(np.clip(round((6 if good else 3) + rng.normal(0, .8)), 1, 7))
                        vals[it.id] = 8 - agree if it.reverse else agree
                    store.add_answers(pid, sid, strategy, vals, synthetic=synthetic)
    return path
