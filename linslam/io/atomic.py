"""Atomic file writes: a result is either completely there or not at all.

`atomic_write(path)` yields a text stream on a temporary file in the target's folder and renames
it over the target only when the block finishes without an exception, so an interrupted run
never leaves a half-written result and never destroys the previous one. Inside an
`atomic_group()` block the renames wait until the whole block has succeeded, so a set of files
(graph, truth, labels, GPS) appears together or not at all.

The file gets the mode a plain `open(path, "w")` would give it: the replaced file's mode, else
0o666 minus the umask. When `path` is a symbolic link, the file it points to is replaced and the
link stays a link. Every operating-system failure (no space left, a file size limit, a parent
that is a file, no permission) becomes an `InputError` naming `path` as the user gave it,
never the temporary file, and the temporary file is removed.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from linslam.errors import InputError

#: (temporary file, final target, the path as the user gave it) of writes waiting for their group
_Pending = list[tuple[str, Path, str]]
_GROUP: contextvars.ContextVar[_Pending | None] = contextvars.ContextVar(
    "linslam_atomic_group", default=None
)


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
    """The file a write to `path` replaces: symbolic links followed to their final target."""
    target = Path(path)
    if target.is_symlink():
        return Path(os.path.realpath(target))
    return target


def check_writable(path: str | os.PathLike[str]) -> None:
    """An `InputError` now (before any work) when `path` cannot be written as a file: it is a
    folder, or one of its parents exists but is not a folder."""
    shown = os.fspath(path)
    target = resolve_target(path)
    if target.is_dir():
        raise InputError("cannot write: is a directory", source=shown)
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"cannot write: {parent} is not a directory", source=shown)
            return


def _replace(tmp: str, target: Path, shown: str) -> None:
    try:
        os.replace(tmp, target)
    except OSError as err:
        raise _write_error(err, shown) from None


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO]:
    """Write `path` atomically (text mode by default; pass "wb" for bytes)."""
    shown = os.fspath(path)
    target = resolve_target(path)
    check_writable(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            file_mode = target.stat().st_mode & 0o7777
        except FileNotFoundError:
            file_mode = 0o666 & ~_umask()
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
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
            if target.is_dir():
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
