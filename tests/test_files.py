"""ndclf.files: a failed write leaves the old file and no temporary file; permissions follow the
umask (mkstemp alone would make shipped files 0600)."""

import os

import pytest

from ndclf.files import atomic_write, atomic_write_text


def test_atomic_write_replaces_whole_file_or_leaves_old_one(tmp_path):
    path = tmp_path / "sub" / "f.json"
    assert atomic_write_text(path, "old") == path and path.read_text() == "old"

    def broken(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, broken)
    assert path.read_text() == "old"
    assert sorted(p.name for p in path.parent.iterdir()) == ["f.json"]
    atomic_write_text(path, "new")
    assert path.read_text() == "new"
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
