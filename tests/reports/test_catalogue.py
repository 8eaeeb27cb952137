"""The catalogue of report sections: one entry per section kind a config may name."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from experiments.results import SECTIONS
from experiments.spec import load_spec
from linslam.errors import InputError
from reports.sections import CATALOGUE, report_order
from reports.sections.reproduce import PARTS

ROOT = Path(__file__).resolve().parents[2]


def test_catalogue_names_exactly_the_kinds_a_config_may_name():
    assert sorted(CATALOGUE) == sorted(SECTIONS)
    assert len(SECTIONS) == len(set(SECTIONS))


@pytest.mark.parametrize("kind", list(CATALOGUE))
def test_every_entry_has_a_builder_and_a_title(kind):
    entry = CATALOGUE[kind]
    assert callable(entry.build) and entry.title.strip()


def test_report_order_is_catalogue_order_then_the_rest():
    assert [report_order(k) for k in CATALOGUE] == list(range(len(CATALOGUE)))
    assert report_order("no-such-section") == report_order("") == len(CATALOGUE)


def _config(section: str) -> str:
    return (f'section = "{section}"\n[[graphs]]\nkind = "manhattan"\nn = 20\n'
            '[[methods]]\nname = "linear"\n')


@pytest.mark.parametrize("kind", list(CATALOGUE))
def test_the_spec_accepts_every_catalogued_kind(tmp_path, kind):
    path = tmp_path / "c.toml"
    path.write_text(_config(kind), encoding="utf-8")
    assert load_spec(path).section == kind


def test_the_spec_refuses_any_other_kind(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(_config("foo"), encoding="utf-8")
    with pytest.raises(InputError, match="unknown section 'foo'"):
        load_spec(path)


def test_reproduce_parts_have_a_builder_and_a_judge():
    assert list(PARTS) == ["c1", "c2", "c3", "c4", "c5"]
    assert all(callable(p.build) and callable(p.judge) for p in PARTS.values())


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_reports_import_only_the_record_schema_of_experiments():
    imported = set().union(*(_imported_modules(p) for p in (ROOT / "reports").rglob("*.py")))
    assert {m for m in imported if m.split(".")[0] == "experiments"} <= {"experiments.results"}


def test_experiments_never_import_reports():
    imported = set().union(*(_imported_modules(p) for p in (ROOT / "experiments").rglob("*.py")))
    assert not {m for m in imported if m.split(".")[0] == "reports"}

