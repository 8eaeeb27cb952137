"""The real-data registry: data directory, checksums, and fetch's error paths (offline).

`fetch` takes its transport as a parameter; these tests pass small functions that write given
bytes (or fail) instead of downloading, which is the only part that cannot run offline.
"""

from __future__ import annotations

import shutil
import urllib.error
from pathlib import Path

import pytest

from datasets import registry
from datasets.registry import DATASETS, data_dir, fetch, list_datasets, sha256_file, verify
from linslam.errors import InputError


def test_data_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("LINSLAM_DATA", str(tmp_path / "d"))
    assert data_dir() == tmp_path / "d"
    monkeypatch.delenv("LINSLAM_DATA")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert data_dir() == tmp_path / "cache" / "linslam"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert data_dir() == Path.home() / ".cache" / "linslam"


def test_checksums_agree_with_the_shared_sha256sums(shared_data):
    sums = dict(reversed(line.split()) for line in (shared_data / "SHA256SUMS").read_text()
                .splitlines() if line.strip())
    for entry in DATASETS.values():
        assert sums[entry.file] == entry.sha256
        assert entry.url.startswith("https://github.com/")


def test_verify_on_the_shared_directory(shared_data):
    results = verify("all", shared_data)
    assert [r.name for r in results] == list(DATASETS)
    assert all(r.state == "ok" and r.verified for r in results), results


def test_registry_counts_match_the_files(shared_data):
    for name, entry in DATASETS.items():
        graph = registry.load(name, shared_data)
        assert (graph.n_poses, graph.n_edges) == (entry.poses, entry.edges), name
        assert graph.name == name


def test_list_reports_missing_and_corrupted_files(shared_data, tmp_path):
    shutil.copy(shared_data / "intel.g2o", tmp_path / "intel.g2o")
    bad = bytearray((shared_data / "manhattan.g2o").read_bytes())
    bad[100] = ord("7") if bad[100] != ord("7") else ord("8")
    (tmp_path / "manhattan.g2o").write_bytes(bytes(bad))
    rows = {r.name: r for r in list_datasets(tmp_path)}
    assert rows["intel"].state == "ok"
    assert rows["manhattan"].state == "mismatch" and rows["manhattan"].verified is False
    assert rows["manhattan"].sha256 == sha256_file(tmp_path / "manhattan.g2o")
    assert rows["city10000"].state == "missing" and not rows["city10000"].present
    assert rows["city10000"].verified is None
    unchecked = {r.name: r for r in list_datasets(tmp_path, check=False)}
    assert unchecked["intel"].state == "unchecked" and unchecked["intel"].present


def test_unknown_names_and_missing_files_raise_input_error(tmp_path):
    with pytest.raises(InputError, match="unknown data set"):
        verify("nope", tmp_path)
    with pytest.raises(InputError, match="datasets fetch intel"):
        registry.path("intel", tmp_path)


def _writer(data: bytes):
    calls = []

    def download(url: str, dest: Path) -> None:
        calls.append(url)
        dest.write_bytes(data)

    download.calls = calls  # type: ignore[attr-defined]
    return download


def test_fetch_rejects_a_bad_download_and_leaves_nothing_behind(tmp_path):
    download = _writer(b"not the intel data set\n")
    with pytest.raises(InputError, match="checksum mismatch") as err:
        fetch("intel", tmp_path, downloader=download)
    assert DATASETS["intel"].url in str(err.value)
    assert download.calls == [DATASETS["intel"].url]
    assert list(tmp_path.iterdir()) == []


def test_fetch_reports_network_failure_and_leaves_nothing_behind(tmp_path):
    def offline(url: str, dest: Path) -> None:
        dest.write_bytes(b"partial")
        raise urllib.error.URLError("Temporary failure in name resolution")

    with pytest.raises(InputError, match="could not download 'manhattan'.*name resolution"):
        fetch(["manhattan"], tmp_path, downloader=offline)
    assert list(tmp_path.iterdir()) == []


def test_fetch_installs_a_good_download_and_skips_present_files(shared_data, tmp_path):
    target = tmp_path / "new"
    download = _writer((shared_data / "intel_toro.graph").read_bytes())
    (result,) = fetch("intel_toro", target, downloader=download)
    assert result.state == "ok"
    assert sha256_file(target / "intel_toro.graph") == DATASETS["intel_toro"].sha256
    assert sorted(p.name for p in target.iterdir()) == ["intel_toro.graph"]

    def must_not_download(url: str, dest: Path) -> None:
        raise AssertionError("a present file was downloaded again")

    (again,) = fetch("intel_toro", target, downloader=must_not_download)
    assert again.state == "ok"


def test_fetch_does_not_overwrite_a_mismatching_file_unless_forced(shared_data, tmp_path):
    (tmp_path / "intel.g2o").write_bytes(b"edited\n")
    (kept,) = fetch("intel", tmp_path, downloader=_writer(b"x"))
    assert kept.state == "mismatch"
    assert (tmp_path / "intel.g2o").read_bytes() == b"edited\n"
    good = (shared_data / "intel.g2o").read_bytes()
    (fixed,) = fetch("intel", tmp_path, downloader=_writer(good), force=True)
    assert fixed.state == "ok" and (tmp_path / "intel.g2o").read_bytes() == good
