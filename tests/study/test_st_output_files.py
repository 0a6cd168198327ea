"""No command replaces or deletes a file it did not create (study.output_files).

Each output path a command takes (``--out`` of analyze, power, export and the Section 6
simulations; ``simulate study``'s ``--data``) is tried with a study file, a symlink to one and a
read-only file of the user's at an output's name: each is refused with one line (exit 2),
before any work, and is left byte for byte as it was; ``--force`` replaces the user's ordinary
files but never a study file, a folder or a link's target.
"""

import json
import os
import sqlite3
import stat
from pathlib import Path

import pytest
from st_helpers import tiny_dict, to_toml

from app.cli.main import main
from lqrl.errors import InputError
from study.folder_lock import FolderLock
from study.output_files import RECORD_NAME, CreatedFile, OutputFolder, is_study_file

# the simulated studies run on the run's shared Dask cluster (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("shared_dask")

DESIGNS = Path(__file__).resolve().parents[2] / "analysis" / "designs"


@pytest.fixture(scope="module")
def simulated_folder(tmp_path_factory):
    """A folder with a study of three simulated participants of the tiny protocol (the fewest
    analyze accepts)."""
    root = tmp_path_factory.mktemp("sim")
    (root / "tiny.toml").write_text(to_toml(tiny_dict()))
    assert main(["simulate", "study", "--participants", "3", "--seed", "3",
                 "--recorded-only", "--protocol", str(root / "tiny.toml"),
                 "--data", str(root / "data")]) == 0
    return root / "data"


def _study_file(path: Path) -> bytes:
    """A real SQLite database at ``path`` (what any study file is); returns its bytes."""
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE trials (x)")
    con.execute("INSERT INTO trials VALUES (42)")
    con.commit()
    con.close()
    return path.read_bytes()


def _snapshot(folder: Path) -> dict[str, tuple]:
    """Every entry below ``folder``: kind, target or bytes, mode."""
    out = {}
    for p in sorted(folder.rglob("*")):
        st = os.lstat(p)
        if stat.S_ISLNK(st.st_mode):
            out[str(p)] = ("link", os.readlink(p))
        elif stat.S_ISDIR(st.st_mode):
            out[str(p)] = ("dir", stat.S_IMODE(st.st_mode))
        else:
            out[str(p)] = ("file", p.read_bytes(), stat.S_IMODE(st.st_mode))
    return out


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# -- the writer itself ------------------------------------------------------------------------
def test_written_files_get_the_users_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        OutputFolder(tmp_path).write({"report.html": b"<html></html>"})
    finally:
        os.umask(old)
    path = tmp_path / "report.html"
    assert path.read_bytes() == b"<html></html>"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert not list(tmp_path.glob("*.part"))


def test_a_file_it_wrote_is_replaced_and_one_it_did_not_is_refused(tmp_path):
    folder = OutputFolder(tmp_path)
    folder.write({"a.csv": b"1"})
    folder.write({"a.csv": b"2"})  # its own, unchanged: replaced
    assert (tmp_path / "a.csv").read_bytes() == b"2"
    (tmp_path / "a.csv").write_bytes(b"edited by the user")
    with pytest.raises(InputError, match="a.csv is already there.*--force"):
        folder.write({"a.csv": b"3"})
    assert (tmp_path / "a.csv").read_bytes() == b"edited by the user"
    (tmp_path / "b.csv").write_bytes(b"the user's")
    with pytest.raises(InputError, match="b.csv"):
        folder.write({"a.csv": b"3", "b.csv": b"3"})  # nothing written: checked first
    assert (tmp_path / "a.csv").read_bytes() == b"edited by the user"
    OutputFolder(tmp_path, force=True).write({"a.csv": b"3", "b.csv": b"3"})
    assert (tmp_path / "b.csv").read_bytes() == b"3"


def test_a_file_made_read_only_after_it_was_written_is_no_longer_replaced(tmp_path):
    folder = OutputFolder(tmp_path)
    folder.write({"a.csv": b"1"})
    (tmp_path / "a.csv").chmod(0o444)
    with pytest.raises(InputError, match="a.csv"):
        folder.write({"a.csv": b"2"})
    assert (tmp_path / "a.csv").read_bytes() == b"1"


@pytest.mark.parametrize("force", [False, True])
def test_a_study_file_a_folder_and_a_fifo_are_never_replaced_even_with_force(tmp_path, force):
    data = _study_file(tmp_path / "results.json")
    (tmp_path / "report.html").mkdir()
    os.mkfifo(tmp_path / "power.csv")
    folder = OutputFolder(tmp_path, force=force)
    for name in ("results.json", "report.html", "power.csv"):
        with pytest.raises(InputError, match=name):
            folder.write({name: b"x"})
    assert (tmp_path / "results.json").read_bytes() == data
    assert (tmp_path / "report.html").is_dir()
    assert stat.S_ISFIFO(os.lstat(tmp_path / "power.csv").st_mode)


def test_force_replaces_a_symlink_itself_never_its_target(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_bytes(b"keep me")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "a.csv").symlink_to(target)
    with pytest.raises(InputError, match="a.csv"):
        OutputFolder(tmp_path / "out").write({"a.csv": b"new"})
    OutputFolder(tmp_path / "out", force=True).write({"a.csv": b"new"})
    assert target.read_bytes() == b"keep me"
    assert not (tmp_path / "out" / "a.csv").is_symlink()


def test_stale_files_of_an_earlier_run_are_removed_only_when_unchanged(tmp_path):
    folder = OutputFolder(tmp_path)
    folder.write({"a.csv": b"1", "b.csv": b"1", "c.csv": b"1"})
    (tmp_path / "b.csv").write_bytes(b"edited")
    folder.write({"a.csv": b"2"})
    folder.remove_stale(["a.csv"])
    assert not (tmp_path / "c.csv").exists()
    assert (tmp_path / "b.csv").read_bytes() == b"edited"
    assert set(json.loads((tmp_path / RECORD_NAME).read_text())) == {"a.csv"}


def test_a_study_file_is_recognised_by_its_content_and_a_fifo_never_opened(tmp_path):
    _study_file(tmp_path / "x.txt")
    (tmp_path / "x.sqlite").write_text("not a database")
    os.mkfifo(tmp_path / "f.sqlite")
    assert is_study_file(tmp_path / "x.txt")
    assert not is_study_file(tmp_path / "x.sqlite")
    assert not is_study_file(tmp_path / "f.sqlite")  # returns at once: no open() of a FIFO


# -- a file that must not exist yet (the token file) ------------------------------------------
def test_created_file_refuses_anything_already_there(tmp_path):
    (tmp_path / "file").write_text("user's")
    (tmp_path / "dir").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "file")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    for name, kind in [("file", "a file"), ("dir", "a folder"), ("link", "a symlink"),
                       ("dangling", "a symlink")]:
        with pytest.raises(InputError, match=f"{kind} is already there"):
            CreatedFile.reserve(tmp_path / name, "--x")
    assert (tmp_path / "file").read_text() == "user's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "dir", "file", "link"]


def test_created_file_is_removed_only_while_it_is_the_same_file(tmp_path):
    path = tmp_path / "t.json"
    f = CreatedFile.reserve(path, "--x")
    f.publish(b"secret")
    assert path.read_bytes() == b"secret" and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert f.remove() is None and not path.exists()

    f = CreatedFile.reserve(path, "--x")
    f.publish(b"secret")
    path.unlink()
    path.write_bytes(b"someone else's")  # replaced while serve ran
    assert "left it alone" in f.remove()
    assert path.read_bytes() == b"someone else's"
    assert [p.name for p in tmp_path.iterdir()] == ["t.json"]  # no temporary file left


def test_created_file_left_unpublished_leaves_nothing(tmp_path):
    f = CreatedFile.reserve(tmp_path / "t.json", "--x")
    assert f.remove() is None
    assert not list(tmp_path.iterdir())


def test_created_file_never_overwrites_what_appeared_meanwhile(tmp_path):
    path = tmp_path / "t.json"
    f = CreatedFile.reserve(path, "--x")
    data = _study_file(path)  # put there between the check and the write
    with pytest.raises(InputError, match="was left alone"):
        f.publish(b"secret")
    assert path.read_bytes() == data
    assert [p.name for p in tmp_path.iterdir()] == ["t.json"]


# -- each command's output paths ----------------------------------------------------------------
@pytest.fixture(params=["study file", "symlink to a study file", "read-only file"])
def intruder(request, tmp_path):
    """Put one of the three at a path: returns a function (path -> None)."""
    def put(path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        if request.param == "study file":
            _study_file(path)
        elif request.param == "symlink to a study file":
            _study_file(tmp_path / "elsewhere.sqlite")
            path.symlink_to(tmp_path / "elsewhere.sqlite")
        else:
            path.write_text("the user's own notes")
            path.chmod(0o444)
    return put


def test_power_refuses_to_replace_what_it_did_not_write_before_any_work(tmp_path, intruder,
                                                                       capsys):
    out = tmp_path / "power"
    intruder(out / "power.csv")
    before = _snapshot(tmp_path)
    code = main(["power", "--design", str(DESIGNS / "paper-cost.toml"), "--sims", "5",
                 "--participants", "6", "--out", str(out)])
    assert code == 2
    assert "power.csv" in _one_line_error(capsys)
    assert _snapshot(tmp_path) == before


def test_power_outputs_are_replaced_on_a_second_run_and_with_force(tmp_path, capsys):
    out = tmp_path / "power"
    args = ["power", "--design", str(DESIGNS / "paper-cost.toml"), "--sims", "5",
            "--participants", "6", "--out", str(out)]
    assert main(args) == 0 and main(args) == 0  # its own files: replaced without --force
    capsys.readouterr()
    (out / "power.csv").write_text("edited")
    assert main(args) == 2
    assert "--force" in _one_line_error(capsys)
    assert main([*args, "--force"]) == 0
    assert (out / "power.csv").read_text() != "edited"


def test_the_section_6_simulations_refuse_a_study_file_at_an_output(tmp_path, intruder, capsys):
    out = tmp_path / "sims"
    intruder(out / "hypothesis_space.csv")
    before = _snapshot(tmp_path)
    assert main(["simulate", "hypothesis-space", "--out", str(out)]) == 2
    assert "hypothesis_space.csv" in _one_line_error(capsys)
    assert _snapshot(tmp_path) == before


def test_a_simulated_study_is_not_replaced_without_force_and_never_a_non_study(tmp_path, capsys,
                                                                              tiny_toml):
    target = tmp_path / "simulated-study-seed1.sqlite"
    target.write_text("the user's own file")
    common = ["simulate", "study", "--participants", "1", "--seed", "1",
              "--recorded-only", "--protocol", str(tiny_toml), "--data", str(tmp_path)]
    for extra in ([], ["--force"]):
        assert main(common + extra) == 2
        assert "not a study file" in _one_line_error(capsys)
        assert target.read_text() == "the user's own file"
    target.unlink()
    assert main(common) == 0
    capsys.readouterr()
    first = target.read_bytes()
    assert main(common) == 2
    assert "--force" in _one_line_error(capsys)
    assert target.read_bytes() == first
    assert main(common + ["--force"]) == 0


def test_export_replaces_its_own_earlier_export_and_refuses_a_changed_one(simulated_folder,
                                                                          tmp_path, capsys):
    out = tmp_path / "export"
    assert main(["export", str(simulated_folder), "--out", str(out)]) == 0
    assert main(["export", str(simulated_folder), "--out", str(out)]) == 0  # its own: replaced
    capsys.readouterr()
    (stem,) = [p for p in out.iterdir() if p.is_dir()]
    (stem / "my-notes.txt").write_text("the analyst's notes")
    before = _snapshot(tmp_path)
    assert main(["export", str(simulated_folder), "--out", str(out)]) == 2
    assert "--force" in _one_line_error(capsys)
    assert _snapshot(tmp_path) == before
    _study_file(stem / "copy.sqlite")
    assert main(["export", str(simulated_folder), "--out", str(out), "--force"]) == 2
    assert "study file" in _one_line_error(capsys)
    (stem / "copy.sqlite").unlink()
    assert main(["export", str(simulated_folder), "--out", str(out), "--force"]) == 0
    assert not (stem / "my-notes.txt").exists()
    capsys.readouterr()


def test_export_and_analyze_refuse_a_study_file_at_their_out(simulated_folder, tmp_path,
                                                             intruder, capsys):
    intruder(tmp_path / "out")
    before = _snapshot(tmp_path)
    for command in ("export", "analyze"):
        assert main([command, str(simulated_folder), "--out", str(tmp_path / "out")]) == 2
        assert "--out" in _one_line_error(capsys)
    assert _snapshot(tmp_path) == before


def test_analyze_refuses_a_study_file_at_a_report_file_before_the_statistics(simulated_folder,
                                                                            tmp_path, intruder,
                                                                            capsys):
    out = tmp_path / "report"
    intruder(out / "results.json")
    before = _snapshot(tmp_path)
    assert main(["analyze", str(simulated_folder), "--out", str(out)]) == 2
    assert "results.json" in _one_line_error(capsys)
    assert _snapshot(tmp_path) == before


def test_a_data_folder_path_holding_a_file_is_refused_and_left_alone(tmp_path, intruder):
    """serve's and simulate study's --data: the folder lock refuses a file, a link to one or a
    read-only file there before anything is written (``study.folder_lock``)."""
    intruder(tmp_path / "data")
    before = _snapshot(tmp_path)
    with pytest.raises(InputError, match="--data .*is a file, not a folder"):
        FolderLock.acquire(tmp_path / "data", "lqrl-study serve")
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("what", ["symlink to a study file", "study file"])
def test_the_folder_lock_never_truncates_a_file_through_its_name(tmp_path, what):
    """The lock file is truncated when taken: a link at its name (to a study file elsewhere) or
    a study file of that name is refused, and left as it was."""
    data = tmp_path / "data"
    data.mkdir()
    if what == "study file":
        _study_file(data / ".lqrl-study.lock")
    else:
        _study_file(tmp_path / "study.sqlite")
        (data / ".lqrl-study.lock").symlink_to(tmp_path / "study.sqlite")
    before = _snapshot(tmp_path)
    with pytest.raises(InputError, match=".lqrl-study.lock is a (symlink|study file)"):
        FolderLock.acquire(data, "lqrl-study serve")
    assert _snapshot(tmp_path) == before
