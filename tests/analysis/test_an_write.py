import os
import stat

from analysis.figures import write_atomic


def test_written_files_get_the_users_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        path = tmp_path / "report.html"
        write_atomic(path, b"<html></html>")
    finally:
        os.umask(old)
    assert path.read_bytes() == b"<html></html>"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert not list(tmp_path.glob("*.part"))
