"""The CLI on hostile configs, optimum-cache entries and data directories (issue 20, items 5, 6,
9, 10, 12, 13, 15): a poisoned or foreign cache entry, a file in the current folder that would
shadow a data set, nesting deep enough to overflow a recursive parser, seeds and data files that
would fail every trial, a tampered data set, a config of gigabytes, warnings in Python's format
and a sweep whose validation takes a minute.

Each test runs the command (in process through `linslam.cli.main`, or as the console script
where the process matters: memory limits, how warnings print) and checks the exit code, that
stderr is one `linslam: error:` or `linslam: warning:` line naming the file, key or value, that
no traceback is printed and that nothing else was written.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from datasets import registry
from linslam.cost import graph_cost
from linslam.io import read_g2o, write_g2o
from tests.linslam.cli.test_hardening import EXE, graph_file, loop_graph, one_error_line, run_cli


def one_warning_line(err: str, *needles: str) -> str:
    """stderr holds exactly one line, `linslam: warning: ...`, with every needle in it."""
    assert "Traceback" not in err and "UserWarning" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("linslam: warning: "), err
    for needle in needles:
        assert needle in lines[0], (needle, err)
    return lines[0]


def write_config(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


METHOD = '[[methods]]\nname = "linear-best"\n'


# ----- item 5 (and 9, 15): the optimum cache -----------------------------------------------------


@pytest.fixture
def cached(tmp_path, capsys, monkeypatch) -> tuple[Path, Path, Path]:
    """(graph, estimate = LM's solution, the graph's optimum cache entry), the cache filled by
    one `eval --reference best` in $LINSLAM_CACHE."""
    monkeypatch.setenv("LINSLAM_CACHE", str(tmp_path / "cache"))
    graph = graph_file(tmp_path)
    estimate = tmp_path / "est.g2o"
    code, _, err = run_cli(capsys, "solve", graph, "--method", "gtsam-lm", "-o", estimate)
    assert code == 0, err
    code, _, err = eval_best(capsys, estimate, graph)
    assert code == 0 and err == "", err
    (entry,) = (tmp_path / "cache" / "optima").glob("*.json")
    return graph, estimate, entry


def eval_best(capsys, estimate: Path, graph: Path) -> tuple[int, str, str]:
    return run_cli(capsys, "eval", estimate, "--graph", graph, "--reference", "best", "--json")


def poison(entry: Path, graph: Path) -> float:
    """Replace the entry's poses by a worse point and its f* by their cost (a self-consistent
    entry that is not the optimum); returns that f*."""
    record = json.loads(entry.read_text())
    poses_file = entry.with_name(record["poses_file"])
    vertices = read_g2o(poses_file)
    assert vertices.initial is not None
    worse = vertices.initial + np.random.default_rng(1).normal(0, 0.3, vertices.initial.shape)
    write_g2o(poses_file, vertices, worse)
    f_star = graph_cost(read_g2o(graph), worse)
    record.update(f_star=f_star,
                  poses_sha256=hashlib.sha256(poses_file.read_bytes()).hexdigest())
    entry.write_text(json.dumps(record))
    return f_star


def test_poisoned_cache_entry_is_flagged_and_recomputed_from_the_estimate(capsys, cached):
    graph, estimate, entry = cached
    poisoned = poison(entry, graph)
    code, out, err = eval_best(capsys, estimate, graph)
    assert code == 0
    one_warning_line(err, f"estimate {estimate}", str(entry), "below the best-known optimum")
    result = json.loads(out)
    assert result["f_star"] < poisoned
    assert result["f_ratio"] == pytest.approx(1.0, abs=1e-6) and result["f_ratio"] >= 1 - 1e-9
    record = json.loads(entry.read_text())  # the better optimum replaces the entry
    assert f"estimate {estimate}" in record["start_costs"]
    assert record["f_star"] == pytest.approx(result["f_star"])
    code, out, err = eval_best(capsys, estimate, graph)  # and is trusted from then on
    assert code == 0 and err == "" and json.loads(out)["optimum_from_cache"]


def test_entry_written_by_other_code_is_not_trusted(capsys, cached):
    graph, estimate, entry = cached
    record = json.loads(entry.read_text())
    record["code_version"] = "written-by-older-code"
    entry.write_text(json.dumps(record))
    code, out, err = eval_best(capsys, estimate, graph)
    assert code == 0 and not json.loads(out)["optimum_from_cache"]
    one_warning_line(err, str(entry), "code_version", "written-by-older-code")
    assert json.loads(entry.read_text())["code_version"] != "written-by-older-code"


def test_deeply_nested_cache_json_is_a_warning_and_a_recompute(capsys, cached):
    graph, estimate, entry = cached
    entry.write_text("[" * 100_000 + "]" * 100_000)
    code, out, err = eval_best(capsys, estimate, graph)
    assert code == 0 and json.loads(out)["f_ratio"] == pytest.approx(1.0, abs=1e-6)
    one_warning_line(err, str(entry), "nested too deeply")
    assert "f_star" in json.loads(entry.read_text())  # rewritten


def test_cache_warning_is_one_linslam_line_from_the_process(cached, tmp_path):
    graph, estimate, entry = cached
    entry.write_text(entry.read_text()[:50])  # truncated
    proc = subprocess.run([str(EXE), "eval", str(estimate), "--graph", str(graph),
                           "--reference", "best"], capture_output=True, text=True,
                          env=os.environ | {"LINSLAM_CACHE": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr
    one_warning_line(proc.stderr, "recomputing the best-known optimum", str(entry))
    assert "f/f* 1" in proc.stdout


def test_run_recomputes_a_poisoned_optimum_from_a_trial_estimate(capsys, tmp_path):
    graph = graph_file(tmp_path)
    cache = tmp_path / "cache"
    config = write_config(tmp_path, f'[[graphs]]\nfile = "{graph}"\noptimum = true\n'
                          '[[methods]]\nname = "gtsam-lm"\n')
    code, _, err = run_cli(capsys, "run", config, "-o", tmp_path / "first", "--no-progress",
                           "--optimum-cache", cache)
    assert code == 0, err
    (entry,) = cache.glob("*.json")
    poison(entry, graph)
    code, _, err = run_cli(capsys, "run", config, "-o", tmp_path / "second", "--no-progress",
                           "--optimum-cache", cache)
    assert code == 0 and "Traceback" not in err and "UserWarning" not in err, err
    (warning,) = [line for line in err.splitlines() if "warning" in line]
    assert warning.startswith("linslam: warning: estimate of gtsam-lm has cost"), err
    (record,) = [json.loads(p.read_text()) for p in (tmp_path / "second" / "trials").glob("*.json")]
    assert record["row"]["f_ratio"] == pytest.approx(1.0, abs=1e-6)


# ----- item 6: a bare file name is a data set of the data directory -----------------------------


def test_bare_file_name_is_read_from_the_data_directory_only(capsys, tmp_path, monkeypatch):
    data, here = tmp_path / "data", tmp_path / "here"
    data.mkdir()
    here.mkdir()
    write_g2o(data / "g.g2o", loop_graph(30))
    write_g2o(here / "g.g2o", loop_graph(40))  # would shadow the data set
    monkeypatch.setenv("LINSLAM_DATA", str(data))
    monkeypatch.chdir(here)

    def poses_of(file: str, out: str) -> int:
        config = write_config(tmp_path, f'[[graphs]]\nfile = "{file}"\noptimum = false\n'
                              + METHOD, f"{out}.toml")
        code, _, err = run_cli(capsys, "run", config, "-o", tmp_path / out, "--no-progress")
        assert code == 0, err
        (record,) = [json.loads(p.read_text()) for p in (tmp_path / out / "trials").glob("*.json")]
        return int(record["row"]["poses"])

    assert poses_of("g.g2o", "bare") == 30
    assert poses_of("./g.g2o", "explicit") == 40  # a path with a folder is taken as given
    os.remove(data / "g.g2o")
    config = write_config(tmp_path, '[[graphs]]\nfile = "g.g2o"\n' + METHOD, "gone.toml")
    code, out, err = run_cli(capsys, "run", config, "-o", tmp_path / "gone", "--no-progress")
    assert code == 2 and out == ""
    one_error_line(err, str(data / "g.g2o"), "not found")


# ----- items 9, 13: configs a parser cannot take -------------------------------------------------


@pytest.mark.parametrize("nesting", [
    "a = " + "[" * 5000 + "]" * 5000,
    "a = " + "{b = " * 5000 + "1" + "}" * 5000,
], ids=["arrays", "inline-tables"])
def test_deeply_nested_config_is_one_line(capsys, tmp_path, nesting):
    config = write_config(tmp_path, nesting + "\n")
    code, out, err = run_cli(capsys, "run", config, "-o", tmp_path / "out")
    assert code == 2 and out == ""
    one_error_line(err, str(config), "nested too deeply")
    assert not (tmp_path / "out").exists()


def test_config_of_gigabytes_is_refused_without_reading_it(tmp_path):
    config = tmp_path / "huge.toml"
    with open(config, "wb") as fh:
        fh.truncate(2 << 30)  # sparse: 2 GiB that take no disk

    def small_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))

    # under a 1 GiB address-space limit, reading the file whole would fail with MemoryError
    proc = subprocess.run([str(EXE), "run", str(config), "-o", str(tmp_path / "out")],
                          capture_output=True, text=True, preexec_fn=small_memory)
    assert proc.returncode == 2 and proc.stdout == ""
    one_error_line(proc.stderr, str(config), "larger than 1048576 bytes")
    assert not (tmp_path / "out").exists()


# ----- item 10: validated in full before any trial -----------------------------------------------


@pytest.mark.parametrize("seeds, needle", [
    ("[-3]", "seed -3"),
    ("[0, 9223372036854775808]", "seed 9223372036854775808"),
])
def test_seed_out_of_range_is_refused_before_any_trial(capsys, tmp_path, seeds, needle):
    config = write_config(tmp_path, f'seeds = {seeds}\n[[graphs]]\nkind = "manhattan"\n'
                          'n = 30\n' + METHOD)
    code, out, err = run_cli(capsys, "run", config, "-o", tmp_path / "out")
    assert code == 2 and out == ""
    one_error_line(err, str(config), "seeds", needle)
    assert not (tmp_path / "out").exists()


def test_quick_seed_out_of_range_is_refused(capsys, tmp_path):
    config = write_config(tmp_path, '[quick]\nseeds = [-1]\n[[graphs]]\nkind = "manhattan"\n'
                          'n = 30\n' + METHOD)
    code, _, err = run_cli(capsys, "run", config, "-o", tmp_path / "out", "--quick")
    assert code == 2
    one_error_line(err, str(config), "quick.seeds", "seed -1")


def test_resimulate_without_its_data_set_is_refused_before_any_trial(capsys, tmp_path,
                                                                     monkeypatch):
    empty = tmp_path / "no-data"
    empty.mkdir()
    monkeypatch.setenv("LINSLAM_DATA", str(empty))
    config = write_config(tmp_path, '[[graphs]]\nkind = "resimulate:intel"\nn = 30\n' + METHOD)
    code, out, err = run_cli(capsys, "run", config, "-o", tmp_path / "out")
    assert code == 2 and out == ""
    one_error_line(err, str(config), "graphs[0].kind", str(empty / "intel.g2o"))
    assert not (tmp_path / "out").exists()


def test_graph_beyond_the_machines_memory_is_refused_before_any_trial(capsys, tmp_path):
    config = write_config(tmp_path, '[[graphs]]\nkind = "intel"\nn = 1000000000\n' + METHOD)
    code, _, err = run_cli(capsys, "run", config, "-o", tmp_path / "out")
    assert code == 2
    one_error_line(err, str(config), "graphs[0]", "GB of memory")
    assert not (tmp_path / "out").exists()


# ----- item 12: a tampered data set --------------------------------------------------------------


@pytest.fixture
def tampered(shared_data, tmp_path, monkeypatch) -> Path:
    """A data directory (LINSLAM_DATA) whose intel_toro.graph fails its checksum; downloads
    copy the shared file instead of using the network."""
    data = tmp_path / "data"
    data.mkdir()
    target = data / "intel_toro.graph"
    target.write_bytes((shared_data / "intel_toro.graph").read_bytes() + b"# edited\n")
    monkeypatch.setenv("LINSLAM_DATA", str(data))

    def copy_from_shared(url: str, dest: Path) -> None:
        assert url == registry.DATASETS["intel_toro"].url
        shutil.copyfile(shared_data / "intel_toro.graph", dest)

    monkeypatch.setattr(registry, "urllib_download", copy_from_shared)
    return target


@pytest.mark.parametrize("action", ["fetch", "verify"])
def test_mismatching_data_set_exits_2_naming_the_file(capsys, tampered, action):
    before = tampered.read_bytes()
    code, out, err = run_cli(capsys, "datasets", action, "intel_toro")
    assert code == 2
    assert out.split()[:2] == ["intel_toro", "mismatch"]
    one_error_line(err, str(tampered), "fetch --force intel_toro")
    assert tampered.read_bytes() == before


def test_fetch_force_repairs_a_tampered_data_set(capsys, tampered):
    code, out, err = run_cli(capsys, "datasets", "fetch", "--force", "intel_toro")
    assert code == 0 and err == ""
    assert out.split()[:2] == ["intel_toro", "ok"]
    assert registry.sha256_file(tampered) == registry.DATASETS["intel_toro"].sha256
    assert sorted(p.name for p in tampered.parent.iterdir()) == ["intel_toro.graph"]
    code, _, err = run_cli(capsys, "datasets", "verify", "intel_toro")
    assert code == 0 and err == ""


def test_fetch_force_with_a_bad_download_keeps_the_present_file(capsys, tampered, monkeypatch):
    before = tampered.read_bytes()
    monkeypatch.setattr(registry, "urllib_download",
                        lambda url, dest: dest.write_bytes(b"an error page\n"))
    code, _, err = run_cli(capsys, "datasets", "fetch", "--force", "intel_toro")
    assert code == 2
    one_error_line(err, "checksum mismatch", "intel_toro")
    assert tampered.read_bytes() == before
    assert sorted(p.name for p in tampered.parent.iterdir()) == ["intel_toro.graph"]


def test_force_is_only_for_fetch_and_goes_anywhere_in_it(capsys, tampered):
    code, _, err = run_cli(capsys, "datasets", "verify", "--force")
    assert code == 2
    one_error_line(err, "--force")
    code, out, err = run_cli(capsys, "datasets", "fetch", "intel_toro", "--force")
    assert code == 0 and err == "" and out.split()[:2] == ["intel_toro", "ok"]


# ----- item 15: validating a large sweep -------------------------------------------------------


def test_a_sweep_of_ten_thousand_variants_resolves_each_config_type_once(tmp_path, monkeypatch):
    """Validation cost was per variant: each resolved its config's type hints again (about
    2 ms each, 80 s for 40,000 variants). Counted here, not timed: a timed test would measure
    the machine's load."""
    import typing

    from experiments.spec import load_spec

    axis = ", ".join(repr(1.0 + k) for k in range(100))
    eps = ", ".join(repr(1e-6 * (1 + k)) for k in range(100))
    config = write_config(tmp_path, '[[graphs]]\nkind = "manhattan"\nn = 30\n'
                          '[[methods]]\nname = "linear-best"\n'
                          f"sweep = {{ axis_length = [{axis}], eps_thres = [{eps}] }}\n")
    load_spec(config)  # imports the back-ends once
    resolved: list[object] = []
    get_type_hints = typing.get_type_hints

    def counting(obj, *args, **kwargs):
        resolved.append(obj)
        return get_type_hints(obj, *args, **kwargs)

    monkeypatch.setattr(typing, "get_type_hints", counting)
    spec = load_spec(config)
    assert len(spec.trials()) == 10_000
    assert len(resolved) < 10, f"type hints resolved {len(resolved)} times for one config type"
