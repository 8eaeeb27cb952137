"""`linslam report` on hostile and damaged results folders (issue 20, items 2, 7 and 9).

One small results folder is run once for the module (two trials on a 30-pose graph, in the noise
section, whose trajectory figure reads the trials' estimate and truth files); each test copies
it and damages the copy. Every test drives the real CLI and checks the exit code, that stderr is
one line naming the file and value, that no traceback is printed, and what the report says.
"""

from __future__ import annotations

import json
import os
import shutil
import warnings
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from linslam.cli import main
from reports.html import markdown_to_html
from reports.sections import CATALOGUE as BUILDERS
from tests.linslam.cli.test_hardening import one_error_line, run_cli

HOSTILE_URLS = ("javascript:alert(1)", "JaVaScRiPt:alert(2)", "\\u0001javascript:alert(3)",
                "javascript&#58;alert(4)", "jav&#x09;ascript:alert(5)", "data:text/html,x",
                "vbscript:msgbox(6)", "javascript%3Aalert(7)", "file:///etc/passwd")
"""Link and image targets a report must never make live (TOML escapes, as a config holds them)."""

LM_LABEL = 'lm|evil ![a](b"onerror="alert(8)) <script>alert(9)</script>'
LINEAR_LABEL = "[j](JaVaScRiPt:alert(10)) | *x*"
GRAPH_LABEL = "m|x"

HOSTILE = f'''
name = "hostile"
section = "noise"
description = "{' '.join(f'[l{k}]({u}) ![i{k}]({u})' for k, u in enumerate(HOSTILE_URLS))} \
<img src=x onerror=alert(11)> [fine](https://example.org/a) ![ok](figures/none.png)"
seeds = [0]
[[graphs]]
label = "{GRAPH_LABEL}"
kind = "manhattan"
n = 30
[[methods]]
name = "gtsam-lm"
label = {json.dumps(LM_LABEL)}
[[methods]]
name = "linear-best"
label = {json.dumps(LINEAR_LABEL)}
'''


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The module's results folder (run once)."""
    folder = tmp_path_factory.mktemp("hostile")
    config = folder / "hostile.toml"
    config.write_text(HOSTILE, encoding="utf-8")
    assert main(["run", str(config), "-o", str(folder / "results"), "--no-progress"]) == 0
    return folder / "results"


@pytest.fixture
def results(built: Path, tmp_path: Path) -> Path:
    """A fresh copy of the module's results folder."""
    return Path(shutil.copytree(built, tmp_path / "results", symlinks=True))


def trial_of(results: Path, method: str = LM_LABEL) -> tuple[str, Path]:
    """(trial id, trial file) of the method's trial."""
    for path in sorted((results / "trials").glob("*.json")):
        if json.loads(path.read_text(encoding="utf-8"))["row"]["method"] == method:
            return path.stem, path
    raise AssertionError(method)


def edit_row(path: Path, **values: Any) -> None:
    record = json.loads(path.read_text(encoding="utf-8"))
    record["row"].update(values)
    path.write_text(json.dumps(record), encoding="utf-8")


def one_warning_line(err: str, *needles: str) -> str:
    """stderr holds exactly one line, `linslam: warning: ...`, with every needle in it."""
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("linslam: warning: "), err
    for needle in needles:
        assert needle in lines[0], (needle, err)
    return lines[0]


def report(capsys: pytest.CaptureFixture[str], results: Path, out: Path) -> tuple[int, str]:
    """`linslam report RESULTS -o OUT` in process: (exit code, stderr). A Python warning (which
    the console script would print on stderr, and pytest would hide) fails the test."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, _, err = run_cli(capsys, "report", results, "-o", out)
    assert not caught, [f"{w.category.__name__}: {w.message}" for w in caught]
    return code, err


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under `folder` with its size and modification time."""
    return {str(p.relative_to(folder)): (p.lstat().st_size, p.lstat().st_mtime_ns)
            for p in folder.rglob("*")}


def table_rows(out: Path) -> pd.DataFrame:
    (csv,) = (out / "tables").glob("*-main-table.csv")
    return pd.read_csv(csv)


# ----- item 2: nothing a config says reaches report.html as markup -----------------------------

class _Page(HTMLParser):
    """Every start tag with its attributes, and the cells of each table row."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.rows: list[list[str]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def parse_page(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def live_scheme(url: str) -> bool:
    """Whether a browser would follow `url` to a scheme other than http(s)."""
    cleaned = "".join(c for c in url if c not in "\t\n\r").strip("".join(map(chr, range(33))))
    head = cleaned.split("/", 1)[0].split("?", 1)[0].split("#", 1)[0]
    return ":" in head and not cleaned.lower().startswith(("http:", "https:"))


def test_hostile_description_and_labels_stay_text(capsys, results, tmp_path):
    out = tmp_path / "report"
    before = snapshot(tmp_path)
    code, err = report(capsys, results, out)
    assert code == 0 and err == ""
    assert {k: v for k, v in snapshot(tmp_path).items() if not k.startswith("report")} == before
    page = parse_page(out / "report.html")
    names = {tag for tag, _ in page.tags}
    assert "script" not in names
    for tag, attrs in page.tags:
        assert not [a for a in attrs if a.startswith("on")], (tag, attrs)
        for key in ("href", "src"):
            assert not live_scheme(attrs.get(key) or ""), (tag, attrs)
    links = [attrs["href"] for tag, attrs in page.tags if tag == "a"]
    assert "https://example.org/a" in links  # the safe kinds survive
    figures = [attrs["src"] for tag, attrs in page.tags if tag == "img"]
    assert any(src.startswith("figures/") and (out / src).exists() for src in figures)
    rows = [r for r in page.rows if r and r[0] == GRAPH_LABEL]
    header = next(r for r in page.rows if r[:2] == ["graph", "method"])
    assert len(rows) == 2 and all(len(r) == len(header) for r in rows), page.rows
    lm_cell, linear_cell = sorted((r[1] for r in rows), key=lambda c: not c.startswith("lm"))
    assert lm_cell.startswith("lm|evil ") and lm_cell.endswith("<script>alert(9)</script>")
    assert linear_cell == "[j](JaVaScRiPt:alert(10)) | x"
    assert "| m\\|x |" in (out / "report.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("url", [u.replace("\\u0001", "\x01") for u in HOSTILE_URLS]
                         + [" javascript:x", "java\tscript:x", "javascript&colon;x"])
def test_no_scheme_but_http_survives_in_links_or_images(url):
    page = markdown_to_html(f"[a]({url}) ![b]({url})\n\n| c |\n|---|\n| [d]({url}) |\n")
    parser = _Page()
    parser.feed(page)
    assert not [attrs for tag, attrs in parser.tags if tag in ("a", "img")], page


SCALING = """
name = "pipes"
section = "scaling"
seeds = [0]
[[graphs]]
label = "m"
kind = "manhattan"
sweep = { n = [20, 40] }
[[methods]]
name = "linear-best"
label = "lin|best"
"""
"""Two graph sizes, so the scaling section writes its table of fitted slopes per method."""


def test_a_pipe_in_a_label_never_splits_a_hand_written_table_row(capsys, tmp_path):
    config = tmp_path / "pipes.toml"
    config.write_text(SCALING, encoding="utf-8")
    assert main(["run", str(config), "-o", str(tmp_path / "results"), "--no-progress"]) == 0
    capsys.readouterr()
    out = tmp_path / "report"
    assert report(capsys, tmp_path / "results", out) == (0, "")
    page = parse_page(out / "report.html")
    header = next(r for r in page.rows if r[:1] == ["method"])
    slopes = [r for r in page.rows if r[:1] == ["lin|best"]]
    assert len(slopes) == 1 and len(slopes[0]) == len(header) == 4, page.rows


@pytest.mark.parametrize("section", [*BUILDERS, "no-such-section"])
def test_every_section_kind_reports_any_results_quietly(capsys, results, tmp_path, section):
    """A config may name any section for any graphs (here: one generated graph, no optimum):
    no section may print a warning or a traceback for data it did not expect."""
    spec = json.loads((results / "spec.json").read_text(encoding="utf-8"))
    (results / "spec.json").write_text(json.dumps({**spec, "section": section}), encoding="utf-8")
    assert report(capsys, results, tmp_path / "report") == (0, "")


# ----- item 7 (report side): a stored path is read only inside the results folder -------------

def _outside_copy(results: Path, tid: str) -> str:
    """A copy of the trial's estimate beside (outside) the results folder; its relative path."""
    shutil.copy(results / "trials" / f"{tid}.g2o", results.parent / "outside.g2o")
    return "../outside.g2o"


@pytest.mark.parametrize("key, stored", [
    ("estimate_file", "/etc/passwd"),
    ("truth_file", "/etc/passwd"),
    ("estimate_file", "outside"),   # ../outside.g2o, a valid estimate
    ("estimate_file", "link"),      # trials/<id>.g2o, a link to /etc/passwd
])
def test_a_path_leading_out_is_never_read(capsys, results, tmp_path, key, stored):
    tid, path = trial_of(results)
    if stored == "outside":
        stored = _outside_copy(results, tid)
    elif stored == "link":
        stored = f"trials/{tid}.g2o"
        (results / stored).unlink()
        (results / stored).symlink_to("/etc/passwd")
    edit_row(path, **{key: stored})
    out = tmp_path / "report"
    before = snapshot(tmp_path)
    code, err = report(capsys, results, out)
    assert code == 0
    assert {k: v for k, v in snapshot(tmp_path).items() if not k.startswith("report")} == before
    one_warning_line(err, f"trials/{tid}.json", key, json.dumps(stored), "outside")
    md = (out / "report.md").read_text(encoding="utf-8")
    assert f"- `trials/{tid}.json`: {key} {json.dumps(stored)} is outside the results folder" in md
    assert "root:" not in md and "root:" not in err
    assert table_rows(out)["n"].tolist() == [1]


def test_a_trial_file_linking_out_is_never_read(capsys, results, tmp_path):
    tid, path = trial_of(results)
    outside = tmp_path / "elsewhere.json"
    outside.write_text(path.read_text(encoding="utf-8"), encoding="utf-8")
    path.unlink()
    path.symlink_to(outside)
    code, err = report(capsys, results, tmp_path / "report")
    assert code == 0
    one_warning_line(err, f"trials/{tid}.json", "links out of the results folder")


def test_a_trial_id_naming_a_path_is_never_read(capsys, results, tmp_path):
    tid, path = trial_of(results)
    spec = json.loads((results / "spec.json").read_text(encoding="utf-8"))
    entry = next(t for t in spec["trials"] if t["trial_id"] == tid)
    entry["trial_id"] = "../../elsewhere"
    (results / "spec.json").write_text(json.dumps(spec), encoding="utf-8")
    shutil.copy(path, tmp_path / "elsewhere.json")
    code, err = report(capsys, results, tmp_path / "report")
    assert code == 0
    one_warning_line(err, "trials/../../elsewhere.json", "not a trial id")


def test_a_link_inside_the_folder_is_followed(capsys, results, tmp_path):
    tid, _ = trial_of(results)
    estimate = results / "trials" / f"{tid}.g2o"
    moved = results / "graphs" / "kept.g2o"
    estimate.rename(moved)
    estimate.symlink_to(Path("..") / "graphs" / "kept.g2o")
    out = tmp_path / "report"
    assert report(capsys, results, out) == (0, "")
    assert table_rows(out)["n"].tolist() == [1, 1]


def test_an_unreadable_estimate_is_noted_not_fatal(capsys, results, tmp_path):
    tid, _ = trial_of(results)
    (results / "trials" / f"{tid}.g2o").write_text("garbage line\n", encoding="utf-8")
    out = tmp_path / "report"
    code, err = report(capsys, results, out)
    assert code == 0
    one_warning_line(err, f"trials/{tid}.json", "estimate_file unreadable", "garbage")
    assert f"- `trials/{tid}.json`: estimate_file unreadable" in (out / "report.md").read_text()
    assert table_rows(out)["n"].tolist() == [1, 1]  # its numbers are in the record


# ----- item 9 (report part): a trial record of the wrong shape is listed as damaged ------------

TYPE_DAMAGE = [
    ("ate_rmse", {"value": 1.0}, "not a number"),
    ("ate_rmse", [1.0, 2.0], "not a number"),
    ("ate_rmse", "0.1", "not a number"),
    ("ate_rmse", "NaN", "not a number"),
    ("ate_rmse", "inf", "not a number"),
    ("ate_rmse", True, "not a number"),
    ("seed", "zero", "not an integer"),
    ("seed", 0.5, "not an integer"),
    ("poses", {"n": 30}, "not an integer"),
    ("timing", "no", "not true or false"),
    ("method", {"name": "x"}, "not a string"),
    ("status", ["ok"], "not a string"),
    ("graph", None, "has no value"),
    ("status", None, "has no value"),
    ("estimate_file", {"path": "x"}, "not a path"),
    ("truth_file", 5, "not a path"),
]


@pytest.mark.parametrize("key, value, needle", TYPE_DAMAGE)
def test_a_value_of_the_wrong_type_lists_the_trial_as_damaged(capsys, results, tmp_path, key,
                                                               value, needle):
    tid, path = trial_of(results)
    edit_row(path, **{key: value})
    out = tmp_path / "report"
    code, err = report(capsys, results, out)
    assert code == 0
    one_warning_line(err, f"trials/{tid}.json", key, needle)
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "**1 trial damaged**" in md and f"- `trials/{tid}.json`: {key}" in md
    assert table_rows(out)["n"].tolist() == [1]


@pytest.mark.parametrize("text", [
    '["a record in a list"]', '"a string"', "{", "null", '{"schema": 2}',
    "row-is-a-list", "no-status",
])
def test_a_record_of_the_wrong_shape_lists_the_trial_as_damaged(capsys, results, tmp_path, text):
    tid, path = trial_of(results)
    record = json.loads(path.read_text(encoding="utf-8"))
    if text == "row-is-a-list":
        text = json.dumps({**record, "row": [record["row"]]})
    elif text == "no-status":
        del record["row"]["status"]
        text = json.dumps(record)
    path.write_text(text, encoding="utf-8")
    code, err = report(capsys, results, tmp_path / "report")
    assert code == 0
    one_warning_line(err, f"trials/{tid}.json", "not a complete trial record")


def test_damaged_spec_and_environment_annotations(capsys, results, tmp_path):
    spec = json.loads((results / "spec.json").read_text(encoding="utf-8"))
    spec.update(parts=[1, None, {"name": "main", "description": ["x"]}], description={"a": 1})
    (results / "spec.json").write_text(json.dumps(spec), encoding="utf-8")
    (results / "env.json").write_text('{"git": [1], "packages": "x", "python": {}}')
    assert report(capsys, results, tmp_path / "report") == (0, "")


def test_nothing_usable_is_one_error_and_keeps_the_old_report(capsys, results, tmp_path):
    for path in (results / "trials").glob("*.json"):
        edit_row(path, ate_rmse={"value": 1})
    out = tmp_path / "report"
    out.mkdir()
    (out / "report.md").write_text("the previous report\n")
    code, err = report(capsys, results, out)
    assert code == 2
    one_error_line(err, "trials/", ".json", "ate_rmse", "no usable trial")
    assert (out / "report.md").read_text() == "the previous report\n"
    assert sorted(p.name for p in out.iterdir()) == ["report.md"]


def test_a_folder_of_folders_skips_the_unusable_one(capsys, results, tmp_path):
    top = tmp_path / "all"
    shutil.copytree(results, top / "good", symlinks=True)
    shutil.copytree(results, top / "bad", symlinks=True)
    for path in (top / "bad" / "trials").glob("*.json"):
        edit_row(path, seed={"s": 0})
    out = tmp_path / "report"
    code, err = report(capsys, top, out)
    assert code == 0
    one_warning_line(err, str(top / "bad" / "trials"), "seed", "folder skipped")
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "**Results folders skipped**" in md and str(top / "bad") in md
    assert table_rows(out)["n"].tolist() == [1, 1]
    for path in (top / "good" / "trials").glob("*.json"):
        edit_row(path, seed={"s": 0})
    code, err = report(capsys, top, out)
    assert code == 2
    one_error_line(err, "trials/", "seed")


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                                max_size=3),
    max_leaves=6)


@settings(max_examples=10, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["ate_rmse", "rot_rmse", "total_s", "seed", "poses", "method",
                            "graph", "part", "status", "timing", "estimate_file", "truth_file",
                            "graph.n", "error", "extra_column"]),
       value=JSON_VALUES)
def test_any_json_value_in_a_row_never_gives_a_traceback(capsys, built, tmp_path, key, value):
    results = Path(shutil.copytree(built, tmp_path / f"fuzz-{os.urandom(4).hex()}",
                                   symlinks=True))
    _, path = trial_of(results)
    edit_row(path, **{key: value})
    code, err = report(capsys, results, results / "report")
    assert code in (0, 2) and "Traceback" not in err, err
    assert all(line.startswith(("linslam: warning: ", "linslam: error: "))
               for line in err.splitlines()), err
