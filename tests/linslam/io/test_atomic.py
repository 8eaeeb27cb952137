"""Atomic writes: all or nothing, the mode a plain open gives, links replaced (never followed),
left-behind temporary files removed, errors named."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time

import pytest

from linslam.errors import InputError
from linslam.io.atomic import (
    STALE_UNNAMED_S,
    atomic_group,
    atomic_write,
    check_writable,
    remove_stale_temporaries,
)


def _names(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_failed_block_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "r.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as fh:
            fh.write("new")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old" and _names(tmp_path) == ["r.txt"]


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_file_gets_the_umask_mode(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        with atomic_write(tmp_path / "f.txt") as fh:
            fh.write("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "f.txt").stat().st_mode) == mode


def test_replaced_file_keeps_its_mode(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    target.chmod(0o640)
    with atomic_write(target) as fh:
        fh.write("new")
    assert stat.S_IMODE(target.stat().st_mode) == 0o640 and target.read_text() == "new"


def test_symlink_is_replaced_never_followed(tmp_path):
    (tmp_path / "d").mkdir()
    real = tmp_path / "d" / "real.txt"
    real.write_text("old")
    real.chmod(0o600)
    link = tmp_path / "link.txt"
    link.symlink_to(os.path.relpath(real, tmp_path))
    old = os.umask(0o022)
    try:
        with atomic_write(link) as fh:
            fh.write("new")
    finally:
        os.umask(old)
    assert not link.is_symlink() and link.read_text() == "new"
    assert stat.S_IMODE(link.stat().st_mode) == 0o644  # a new file's mode, not the target's
    assert real.read_text() == "old" and stat.S_IMODE(real.stat().st_mode) == 0o600
    assert _names(tmp_path / "d") == ["real.txt"]


def test_link_to_a_folder_is_replaced_and_a_linked_parent_followed(tmp_path):
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "to_dir").symlink_to(tmp_path / "elsewhere")
    check_writable(tmp_path / "to_dir")  # a link, not a folder: it would be replaced
    with atomic_write(tmp_path / "to_dir") as fh:
        fh.write("x")
    assert (tmp_path / "to_dir").read_text() == "x" and _names(tmp_path / "elsewhere") == []
    (tmp_path / "via").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    with atomic_write(tmp_path / "via" / "f.txt") as fh:
        fh.write("y")
    assert (tmp_path / "elsewhere" / "f.txt").read_text() == "y"


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_temporaries_of_dead_writers_are_removed_on_the_next_write(tmp_path):
    dead = tmp_path / f".out.g2o.{_dead_pid()}.abcd1234.tmp"
    live = tmp_path / f".out.g2o.{os.getppid()}.abcd1234.tmp"  # pytest's parent is alive
    old_style = tmp_path / ".out.g2o.k2j4h5g6.tmp"
    young_old_style = tmp_path / ".out.json.zz99yy88.tmp"
    orphan_old_style = tmp_path / ".notes.qq11ww22.tmp"  # nothing named notes beside it
    someone_elses = tmp_path / ".out.g2o.tmp"
    for path in (dead, live, old_style, young_old_style, orphan_old_style, someone_elses):
        path.write_text("partial")
    (tmp_path / "out.g2o").write_text("previous")
    (tmp_path / "out.json").write_text("previous")
    long_ago = time.time() - STALE_UNNAMED_S - 60
    for path in (old_style, orphan_old_style):
        os.utime(path, (long_ago, long_ago))
    with atomic_write(tmp_path / "other.txt") as fh:
        fh.write("x")
    assert _names(tmp_path) == sorted([live.name, young_old_style.name, orphan_old_style.name,
                                       someone_elses.name, "other.txt", "out.g2o", "out.json"])
    assert remove_stale_temporaries(tmp_path) == []


def test_the_temporary_names_its_writer(tmp_path):
    with atomic_write(tmp_path / "r.csv") as fh:
        fh.write("x")
        names = [n for n in _names(tmp_path) if n.endswith(".tmp")]
    assert len(names) == 1 and names[0].startswith(f".r.csv.{os.getpid()}.")
    assert _names(tmp_path) == ["r.csv"]


def test_parent_that_is_a_file_is_one_line_naming_the_target(tmp_path):
    (tmp_path / "afile").write_text("x")
    target = tmp_path / "afile" / "sub" / "out.txt"
    with pytest.raises(InputError) as info:
        check_writable(target)
    assert str(info.value).startswith(f"{target}: cannot write: ")
    assert "not a directory" in str(info.value)
    with pytest.raises(InputError, match="not a directory"):
        with atomic_write(target) as fh:
            fh.write("x")
    with pytest.raises(InputError, match="is a directory"):
        check_writable(tmp_path)


def test_os_error_while_writing_names_the_target_not_the_temporary(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(InputError) as info:
        with atomic_write(target) as fh:
            fh.write("partial")
            raise OSError(28, "No space left on device")
    assert str(info.value) == f"{target}: cannot write: No space left on device"
    assert _names(tmp_path) == []


def test_group_renames_only_when_every_write_succeeds(tmp_path):
    (tmp_path / "b.txt").write_text("old b")
    with pytest.raises(RuntimeError):
        with atomic_group():
            with atomic_write(tmp_path / "a.txt") as fh:
                fh.write("a")
            assert not (tmp_path / "a.txt").exists()  # waits for the group
            with atomic_write(tmp_path / "b.txt") as fh:
                fh.write("new b")
            raise RuntimeError("a later step fails")
    assert _names(tmp_path) == ["b.txt"] and (tmp_path / "b.txt").read_text() == "old b"
    with atomic_group():
        for name in ("a.txt", "b.txt"):
            with atomic_write(tmp_path / name) as fh:
                fh.write(name)
    assert [(tmp_path / n).read_text() for n in ("a.txt", "b.txt")] == ["a.txt", "b.txt"]
    assert _names(tmp_path) == ["a.txt", "b.txt"]


def test_group_checks_every_target_before_the_first_rename(tmp_path):
    with pytest.raises(InputError, match="c.txt: cannot write: is a directory"):
        with atomic_group():
            with atomic_write(tmp_path / "a.txt") as fh:
                fh.write("a")
            with atomic_write(tmp_path / "c.txt") as fh:
                fh.write("c")
            (tmp_path / "c.txt").mkdir()  # a folder appears in the place of the second file
    assert _names(tmp_path) == ["c.txt"]  # a.txt was not renamed, no temporary is left
