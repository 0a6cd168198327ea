"""`simulate study` on a Dask cluster started separately (`dask scheduler`, two `dask worker`),
on loopback: the same study file as on a local cluster, and the engine it used reported."""

import json
from pathlib import Path

import pytest
from app_helpers import short_protocol

from app.cli.main import main
from study.store import Store, find_studies

pytestmark = pytest.mark.slow

@pytest.fixture
def cluster(dask_cluster):
    """The run's Dask cluster (tests/conftest.py): a scheduler and two one-thread workers,
    started as `dask scheduler` / `dask worker`, each in its own session, on 127.0.0.1."""
    return dask_cluster


@pytest.fixture
def tiny_toml(tmp_path):
    return short_protocol(tmp_path, strategies=("share", "deform", "lqrl"), duration=0.3,
                          ramp=0.1)


def _content(folder: Path):
    (path,) = find_studies(folder)
    with Store(path) as store:
        trials = store.trials()
        samples = [store.samples(int(t)).tobytes() for t in trials["trial_id"]]
        return store.answers()["value"].tolist(), trials["n_samples"].tolist(), samples


def test_a_separate_cluster_gives_the_same_study_as_a_local_one(cluster, tiny_toml, tmp_path,
                                                                 capsys, monkeypatch):
    common = ["simulate", "study", "--participants", "3", "--seed", "5", "--json",
              "--protocol", str(tiny_toml)]
    assert main(common + ["--data", str(tmp_path / "remote"), "--scheduler", cluster]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["engine"] == {"scheduler": cluster, "workers": 2}
    assert f"scheduler {cluster}, 2 workers" in captured.err
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster)  # the same, by the environment
    assert main(common + ["--data", str(tmp_path / "by-env")]) == 0
    assert json.loads(capsys.readouterr().out)["engine"]["scheduler"] == cluster
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS")
    assert main(common + ["--data", str(tmp_path / "local"), "--workers", "1"]) == 0
    local = json.loads(capsys.readouterr().out)["engine"]
    assert local["workers"] == 1 and local["scheduler"] != cluster
    remote = _content(tmp_path / "remote")
    assert remote == _content(tmp_path / "by-env") == _content(tmp_path / "local")
    assert len(remote[2]) >= 3 * 3


def test_workers_with_a_scheduler_is_a_one_line_error(cluster, tiny_toml, tmp_path, capsys):
    code = main(["simulate", "study", "--participants", "1", "--workers", "2",
                 "--scheduler", cluster, "--data", str(tmp_path), "--protocol", str(tiny_toml)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "local cluster" in err[0]
    assert not list(tmp_path.glob("*.sqlite*"))


def test_a_caller_with_a_running_event_loop_reaches_the_cluster(cluster, tiny_toml, tmp_path,
                                                                capsys):
    """From a thread whose event loop is running (a Jupyter cell; Playwright's sync API leaves
    its loop set so between calls, as in this suite's browser tests), the engine still probes
    and connects: asyncio.run would refuse there."""
    import asyncio

    argv = ["simulate", "study", "--participants", "1", "--seed", "5", "--json",
            "--protocol", str(tiny_toml), "--data", str(tmp_path), "--scheduler", cluster]

    async def cell() -> int:
        return main(argv)

    try:  # a browser test before this one in the same xdist worker left its loop running here
        asyncio.get_running_loop()
        code = main(argv)  # the same condition already (main must run on the main thread)
    except RuntimeError:
        code = asyncio.run(cell())
    assert code == 0
    assert json.loads(capsys.readouterr().out)["engine"] == {"scheduler": cluster, "workers": 2}
