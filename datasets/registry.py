"""The registry of real pose-graph data sets: where they come from, their checksums, fetching.

Data sets live in a data directory, never in the project: `LINSLAM_DATA` when set, else the
per-user cache folder `$XDG_CACHE_HOME/linslam` (default `~/.cache/linslam`). `fetch` downloads
missing files from their public sources into a temporary file in that directory, checks the
SHA-256 and only then renames it into place, so a failed or corrupted download never leaves a
file behind, and a present file (even one failing its checksum) is only replaced by a good
download. The transport is a parameter (`downloader(url, dest)`, default `urllib_download`,
looked up when `fetch` runs), so the checks can be exercised offline.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
import urllib.error
import urllib.request
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from linslam.errors import InputError
from linslam.graph import PoseGraph

Downloader = Callable[[str, Path], None]
"""downloader(url, dest): write the bytes at `url` to the file `dest` (raise OSError on failure)."""

_SE_SYNC = "https://github.com/david-m-rosen/SE-Sync/raw/master/data/"
_SE_SYNC_CITE = (
    "as distributed with SE-Sync: D. M. Rosen, L. Carlone, A. S. Bandeira, J. J. Leonard, "
    "'SE-Sync: A certifiably correct algorithm for synchronization over the special Euclidean "
    "group', IJRR 38(2-3), 2019"
)


@dataclass(frozen=True)
class Dataset:
    """One real data set."""

    name: str
    """Registry name (`linslam datasets ...`, `resimulate:NAME`)."""
    file: str
    """File name in the data directory."""
    format: Literal["g2o", "toro"]
    """File format."""
    poses: int
    """Number of poses."""
    edges: int
    """Number of edges."""
    sha256: str
    """SHA-256 of the file."""
    url: str
    """Public source of the file."""
    citation: str
    """Who recorded or made it, and where it was published."""


DATASETS: dict[str, Dataset] = {
    d.name: d
    for d in (
        Dataset(
            "intel", "intel.g2o", "g2o", 1728, 2512,
            "3e0724c048e0ba524be9dd268a8b78e19a2497043143584cbb61310638b15c4b",
            _SE_SYNC + "intel.g2o",
            "Intel Research Lab (Seattle), recorded by D. Haehnel; A. Howard and N. Roy, "
            "'The Robotics Data Set Repository (Radish)', 2003; " + _SE_SYNC_CITE,
        ),
        Dataset(
            "manhattan", "manhattan.g2o", "g2o", 3500, 5453,
            "6ae8d30971720c1af24a00c4b2dd5c5ddafbbbe488bfc771145c47decbffb248",
            _SE_SYNC + "manhattan.g2o",
            "M3500: E. Olson, J. Leonard, S. Teller, 'Fast iterative alignment of pose graphs "
            "with poor initial estimates', ICRA 2006; " + _SE_SYNC_CITE,
        ),
        Dataset(
            "city10000", "city10000.g2o", "g2o", 10000, 20687,
            "df5988994339e990be198a36e7f640e31a5a1b26df3ed400363fafc49d5ca630",
            _SE_SYNC + "city10000.g2o",
            "City10000: M. Kaess, A. Ranganathan, F. Dellaert, 'iSAM: Incremental smoothing "
            "and mapping', IEEE T-RO 24(6), 2008; " + _SE_SYNC_CITE,
        ),
        Dataset(
            "intel_toro", "intel_toro.graph", "toro", 1228, 1505,
            "c715e7b5c9035080582e67bbaa1f9aca6b2bf7f166046333be0218c9923fa37c",
            "https://github.com/israni/Submapping--Graph-SLAM/raw/master/Datasets/"
            "INTEL_P_toro.graph",
            "Intel Research Lab in TORO format (file INTEL_P_toro.graph of "
            "israni/Submapping--Graph-SLAM); TORO: G. Grisetti, C. Stachniss, S. Grzonka, "
            "W. Burgard, 'A tree parameterization for efficiently computing maximum likelihood "
            "maps using gradient descent', RSS 2007",
        ),
    )
}


@dataclass(frozen=True)
class Status:
    """The state of one data set in the data directory."""

    name: str
    """Registry name."""
    path: Path
    """Where the file is (or would be)."""
    state: Literal["ok", "missing", "mismatch", "unchecked"]
    """ok: present with the right checksum; mismatch: present with another; unchecked: present,
    checksum not computed."""
    sha256: str | None = None
    """The file's actual SHA-256 when computed."""

    @property
    def present(self) -> bool:
        return self.state != "missing"

    @property
    def verified(self) -> bool | None:
        """True/False once checked, None when missing or not checked."""
        return {"ok": True, "mismatch": False}.get(self.state)


def data_dir() -> Path:
    """`LINSLAM_DATA`, else `$XDG_CACHE_HOME/linslam`, else `~/.cache/linslam`."""
    env = os.environ.get("LINSLAM_DATA")
    if env:
        return Path(env).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache).expanduser() / "linslam"


def get(name: str) -> Dataset:
    """The registry entry `name`; an `InputError` listing the names otherwise."""
    if name not in DATASETS:
        raise InputError(f"unknown data set {name!r}; known: " + ", ".join(DATASETS))
    return DATASETS[name]


def _names(names: str | Iterable[str] | None) -> list[str]:
    if names is None or names == "all":
        return list(DATASETS)
    chosen = [names] if isinstance(names, str) else list(names)
    for n in chosen:
        get(n)
    return chosen


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def path(name: str, directory: str | os.PathLike[str] | None = None) -> Path:
    """The file of data set `name`; an `InputError` saying how to get it when it is missing."""
    entry = get(name)
    p = Path(directory) if directory is not None else data_dir()
    target = p / entry.file
    if not target.exists():
        raise InputError(
            f"data set {name!r} not found at {target}; run `linslam datasets fetch {name}` "
            "or set LINSLAM_DATA to a directory holding it"
        )
    return target


def load(name: str, directory: str | os.PathLike[str] | None = None) -> PoseGraph:
    """Read data set `name` from the data directory (named after the registry entry)."""
    from linslam.io import read_graph

    return read_graph(path(name, directory)).replace(name=name)


def status(
    name: str, directory: str | os.PathLike[str] | None = None, check: bool = True
) -> Status:
    """Whether data set `name` is present and (with `check`) whether its checksum matches."""
    entry = get(name)
    target = (Path(directory) if directory is not None else data_dir()) / entry.file
    if not target.is_file():
        return Status(name, target, "missing")
    if not check:
        return Status(name, target, "unchecked")
    actual = sha256_file(target)
    return Status(name, target, "ok" if actual == entry.sha256 else "mismatch", actual)


def list_datasets(
    directory: str | os.PathLike[str] | None = None, check: bool = True
) -> list[Status]:
    """The state of every registered data set (`linslam datasets list`)."""
    return [status(n, directory, check) for n in DATASETS]


def verify(
    names: str | Iterable[str] | None = "all", directory: str | os.PathLike[str] | None = None
) -> list[Status]:
    """Check the checksums of the named data sets ("all" or None: every one)."""
    return [status(n, directory, check=True) for n in _names(names)]


def urllib_download(url: str, dest: Path, timeout: float = 60.0) -> None:
    """The default transport: stream `url` into `dest` with urllib."""
    request = urllib.request.Request(url, headers={"User-Agent": "linslam"})
    with urllib.request.urlopen(request, timeout=timeout) as response, open(dest, "wb") as fh:
        shutil.copyfileobj(response, fh, length=1 << 20)


def fetch(
    names: str | Iterable[str] | None = "all",
    directory: str | os.PathLike[str] | None = None,
    downloader: Downloader | None = None,
    force: bool = False,
) -> list[Status]:
    """Download the named data sets that are missing (all with `force`) and verify them.

    A file that is present is not downloaded again (a present file with a wrong checksum is
    reported as a mismatch, not overwritten, unless `force`). A download lands in a temporary
    file beside the target and is renamed into place only when its SHA-256 matches; otherwise
    it is deleted and an `InputError` names the data set, the URL and both checksums. A
    network failure is an `InputError` naming the URL and the reason. `downloader` None is
    this module's `urllib_download`.
    """
    download = downloader if downloader is not None else urllib_download
    target_dir = Path(directory) if directory is not None else data_dir()
    results = []
    for name in _names(names):
        entry = get(name)
        current = status(name, target_dir, check=True)
        if current.present and not force:
            results.append(current)
            continue
        target_dir.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{entry.file}.", suffix=".part", dir=target_dir)
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            try:
                download(entry.url, tmp)
            except (OSError, urllib.error.URLError) as err:
                reason = getattr(err, "reason", None) or err
                raise InputError(f"could not download {name!r} from {entry.url}: {reason}") from err
            actual = sha256_file(tmp)
            if actual != entry.sha256:
                raise InputError(
                    f"checksum mismatch for {name!r} downloaded from {entry.url}: expected "
                    f"sha256 {entry.sha256}, got {actual}; the download was deleted"
                )
            os.replace(tmp, target_dir / entry.file)
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        results.append(Status(name, target_dir / entry.file, "ok", actual))
    return results
