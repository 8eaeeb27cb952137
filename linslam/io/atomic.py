"""Atomic file writes: a result is either completely there or not at all.

`atomic_write(path)` yields a text stream on a temporary file in the target's folder and renames
it over the target only when the block finishes without an exception, so an interrupted run
never leaves a half-written result and never destroys the previous one. Inside an
`atomic_group()` block the renames wait until the whole block has succeeded, so a set of files
(graph, truth, labels, GPS) appears together or not at all.

The file gets the mode a plain `open(path, "w")` would give it: the replaced file's mode, else
0o666 minus the umask. A symbolic link in the place of the file is replaced by the file, never
followed: what the link points to is left as it is (links among the parent folders are
followed, as the operating system does). Every operating-system failure (no space left, a file
size limit, a parent that is a file, no permission) becomes an `InputError` naming `path` as the
user gave it, never the temporary file, and the temporary file is removed.

The temporary file is `.NAME.PID.XXXXXXXX.tmp` (PID: the writing process). A process killed
while writing leaves it behind; the next write into that folder removes the temporary files of
this naming whose process is no longer alive, and those of the older naming without a PID
(`.NAME.XXXXXXXX.tmp`) beside an existing NAME once they are `STALE_UNNAMED_S` old.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import re
import stat
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from linslam.errors import InputError

#: (temporary file, final target, the path as the user gave it) of writes waiting for their group
_Pending = list[tuple[str, Path, str]]
_GROUP: contextvars.ContextVar[_Pending | None] = contextvars.ContextVar(
    "linslam_atomic_group", default=None
)

STALE_UNNAMED_S = 600.0
"""Age after which a temporary file of the older naming (no PID in it) counts as left behind."""

_RESCAN_S = 60.0
_LARGE_FOLDER = 1000
"""A folder of more than `_LARGE_FOLDER` entries is searched for left-behind temporary files at
most once per `_RESCAN_S` seconds per process (a run writes thousands of trial files into one
folder); a smaller one on every write."""

#: `.NAME.` then an optional `PID.`, then mkstemp's eight random characters and `.tmp`
_TEMP_NAME = re.compile(r"\.(?P<name>.+?)\.(?:(?P<pid>[0-9]+)\.)?[a-z0-9_]{8}\.tmp", re.ASCII)
_SCANNED: dict[str, float] = {}
"""The last search of each large folder (time.monotonic())."""


def _umask() -> int:
    """The process umask (from /proc on Linux, else by setting and restoring it)."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _write_error(err: OSError, shown: str) -> InputError:
    reason = err.strerror or str(err)
    return InputError(f"cannot write: {reason}", source=shown)


def resolve_target(path: str | os.PathLike[str]) -> Path:
    """The file a write to `path` replaces: `path` itself, its parent folders' links resolved
    (a link in the final place is replaced, not followed)."""
    target = Path(path)
    return Path(os.path.realpath(target.parent)) / target.name


def _is_real_dir(path: Path) -> bool:
    """A folder in that very place (a link to a folder is a link: it would be replaced)."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def check_writable(path: str | os.PathLike[str]) -> None:
    """An `InputError` now (before any work) when `path` cannot be written as a file: it is a
    folder, or one of its parents exists but is not a folder."""
    shown = os.fspath(path)
    target = Path(path)
    if _is_real_dir(target):
        raise InputError("cannot write: is a directory", source=shown)
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"cannot write: {parent} is not a directory", source=shown)
            return


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: another user's live process
        return True
    return True


def _left_behind(entry: os.DirEntry[str], now: float) -> bool:
    """A temporary file of `atomic_write`'s naming whose writer is gone."""
    match = _TEMP_NAME.fullmatch(entry.name)
    if match is None or not entry.is_file(follow_symlinks=False):
        return False
    pid = match["pid"]
    if pid is not None:
        return not _alive(int(pid))
    # the older naming is common to any mkstemp user: only beside the file it was meant for
    beside = os.path.join(os.path.dirname(entry.path), match["name"])
    try:
        old = now - entry.stat(follow_symlinks=False).st_mtime > STALE_UNNAMED_S
    except OSError:
        return False
    return old and os.path.lexists(beside)


def _remove_stale(folder: str | os.PathLike[str]) -> tuple[list[str], int]:
    """(names removed, entries seen) of `remove_stale_temporaries`."""
    now = time.time()
    removed, seen = [], 0
    with contextlib.suppress(OSError), os.scandir(folder) as entries:
        for entry in entries:
            seen += 1
            if _left_behind(entry, now):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
                    removed.append(entry.name)
    return removed, seen


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> list[str]:
    """Remove the temporary files a killed writer left in `folder`; returns their names.
    Never fails: an unreadable folder or a file that is already gone is skipped."""
    return _remove_stale(folder)[0]


def _tidy(folder: Path) -> None:
    """`remove_stale_temporaries(folder)`; for a large folder at most once per `_RESCAN_S`."""
    key = os.path.realpath(folder)
    now = time.monotonic()
    last = _SCANNED.get(key)
    if last is not None and now - last < _RESCAN_S:
        return
    _, seen = _remove_stale(folder)
    if seen > _LARGE_FOLDER:
        _SCANNED[key] = now
    else:
        _SCANNED.pop(key, None)


def _new_file_mode(target: Path) -> int:
    """The mode `open(target, "w")` would give: a replaced regular file keeps its mode; a new
    file (or one replacing a link) gets 0o666 minus the umask."""
    try:
        info = os.lstat(target)
    except FileNotFoundError:
        info = None
    if info is not None and stat.S_ISREG(info.st_mode):
        return info.st_mode & 0o7777
    return 0o666 & ~_umask()


def _replace(tmp: str, target: Path, shown: str) -> None:
    try:
        os.replace(tmp, target)  # renames over a link itself, never its target
    except OSError as err:
        raise _write_error(err, shown) from None


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO]:
    """Write `path` atomically (text mode by default; pass "wb" for bytes)."""
    shown = os.fspath(path)
    target = Path(path)
    check_writable(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        _tidy(target.parent)
        file_mode = _new_file_mode(target)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp",
                                   dir=target.parent)
    except OSError as err:
        raise _write_error(err, shown) from None
    group = _GROUP.get()
    try:
        os.fchmod(fd, file_mode)
        kwargs: dict[str, Any] = {} if "b" in mode else {"encoding": "utf-8", "newline": "\n"}
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if group is None:
            _replace(tmp, target, shown)
        else:
            group.append((tmp, target, shown))
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise _write_error(err, shown) from None
        raise


@contextlib.contextmanager
def atomic_group() -> Iterator[None]:
    """Every `atomic_write` in the block is renamed into place only when the whole block
    succeeds; when any write (or anything else in the block) fails, none is, and every
    temporary file is removed. A group inside a group joins the outer one.

    Before the first rename every target is checked again (a folder in a target's place fails
    there), so a failure while renaming is limited to what the operating system refuses at the
    last moment.
    """
    if _GROUP.get() is not None:
        yield
        return
    pending: _Pending = []
    token = _GROUP.set(pending)
    try:
        yield
        for _, target, shown in pending:
            if _is_real_dir(target):
                raise InputError("cannot write: is a directory", source=shown)
        while pending:
            tmp, target, shown = pending[0]
            _replace(tmp, target, shown)
            pending.pop(0)
    finally:
        _GROUP.reset(token)
        for tmp, _, _ in pending:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
