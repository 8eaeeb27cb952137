"""No static report text states a measured figure.

Every string literal of `reports/*.py` and `reports/sections/*.py` (docstrings aside: they
document code, they are not report text) is scanned for figures a run measures: numbers with a
unit, percentages, multiples ("2.5x", "3 times") and counts of things ("113 combinations",
"862 edges"). A figure belongs in the report only as a formatted value (an f-string field,
read from the results or from a named module constant such as a threshold), never as text.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted([*(ROOT / "reports").glob("*.py"), *(ROOT / "reports" / "sections").glob("*.py")])

_NUMBER = r"(?<![\w.{}\-])\d+(?:[.,]\d+)*(?:e[-+]?\d+)?"
UNITS = ("m", "mm", "cm", "km", "rad", "deg", "s", "ms", "us", "MB", "GB", "kB", "Hz")
COUNTED = ("combinations", "graphs", "edges", "closures", "loop closures", "trials", "seeds",
           "poses", "steps", "draws", "iterations", "runs", "files", "nodes", "outliers")
PATTERNS = {
    "percentage": re.compile(rf"{_NUMBER}\s?%(?!\s*[;}}])"),  # not a CSS length
    "number with a unit": re.compile(rf"{_NUMBER}\s?(?:{'|'.join(UNITS)})\b(?![-'])"),
    "multiple": re.compile(rf"{_NUMBER}\s?(?:x\b|times\b)"),
    "count": re.compile(rf"{_NUMBER}\s(?:{'|'.join(COUNTED)})\b"),
}


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the Constant nodes that are docstrings (module, class, function, attribute)."""
    out: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if not isinstance(body, list):
            continue
        for k, stmt in enumerate(body):
            is_doc = (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant)
                      and isinstance(stmt.value.value, str))
            if is_doc and (k == 0 or isinstance(body[k - 1], (ast.Assign, ast.AnnAssign))):
                out.add(id(stmt.value))
    return out


def static_text(source: str) -> list[tuple[int, str]]:
    """(line, text) of every string literal that is not a docstring; an f-string's fields are
    replaced by "{}" and its literal parts joined, so formatted values never count."""
    tree = ast.parse(source)
    docs = _docstrings(tree)
    inside_fstring: set[int] = set()
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            parts = []
            for v in node.values:
                inside_fstring.add(id(v))
                if isinstance(v, ast.Constant) and isinstance(v.value, str):
                    parts.append(v.value)
                else:
                    parts.append("{}")
                    if isinstance(v, ast.FormattedValue) and v.format_spec is not None:
                        inside_fstring.update(id(x) for x in ast.walk(v.format_spec))
            out.append((node.lineno, "".join(parts)))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                and id(node) not in docs and id(node) not in inside_fstring):
            out.append((node.lineno, node.value))
    return out


def measured_figures(source: str) -> list[tuple[int, str, str, str]]:
    """(line, kind, figure, its context) for every measured-looking figure of the static
    text."""
    hits = []
    for line, text in static_text(source):
        for kind, pattern in PATTERNS.items():
            for m in pattern.finditer(text):
                context = text[max(0, m.start() - 40):m.end() + 40].replace("\n", " ")
                hits.append((line, kind, m.group(0), context))
    return hits


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_measured_figure_in_static_report_text(path):
    hits = measured_figures(path.read_text(encoding="utf-8"))
    assert not hits, f"{path.relative_to(ROOT)} states figures as text:\n" + "\n".join(
        f"  line {line}: {kind} {figure!r} in ...{context}..." for line, kind, figure, context
        in hits)


def test_the_scanner_finds_figures_and_spares_formatted_values():
    source = '''
"""Module docstring: 44 % of closures (a docstring, not report text)."""
NEAR = 0.1
A = "About 44 % of its loop closures"
B = "113 combinations on 36 graphs"
C = "0.075 rad RMSE at L = 30, 2.5x slower, 3 times"
D = f"{NEAR:g} m apart, {0.5:.0%} share, {12} edges"
E = "threshold eps_thres [m], L >= 100, f/f* - 1 [-] (floor 1e-12), seed 0"
'''
    hits = measured_figures(source)
    assert {figure for _, _, figure, _ in hits} == {"44 %", "113 combinations", "36 graphs",
                                                   "0.075 rad", "2.5x", "3 times"}
    assert all(line != 2 for line, *_ in hits)  # the docstring
