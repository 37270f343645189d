"""The shared atomic-write helper: all or nothing under the real name, no temporary left behind."""
import os
import stat

import pytest

from atomic_io import atomic_write, write_text


def test_a_clean_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")
    assert write_text(path, "new\n") == path
    assert path.read_text() == "new\n"
    assert os.listdir(tmp_path) == ["a.json"]


def test_a_failed_write_keeps_the_old_content_and_removes_the_temporary(tmp_path):
    path = tmp_path / "a.bin"
    path.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="mid-write"):
        with atomic_write(path, "wb") as fh:
            fh.write(b"half")
            raise RuntimeError("mid-write")
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["a.bin"]


def test_the_file_gets_the_umasks_permissions_and_mkdir_creates_the_folder(tmp_path):
    old = os.umask(0o022)
    try:
        path = write_text(tmp_path / "sub" / "b.txt", "x", fsync=False, mkdir=True)
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_a_bad_mode_is_named():
    with pytest.raises(ValueError, match="'a'"):
        with atomic_write("x", "a"):
            pass
