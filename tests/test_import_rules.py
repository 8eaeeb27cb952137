"""The package-level import rules, read from the source (every import, including those inside
functions, since a deferred import is still a dependency):

- no circle of files inside `linslam/` (a module that needs another that needs it back);
- `linslam.outliers` imports nothing from `linslam.linear` (removal is a phase in front of any
  back-end, not a part of one);
- the core `linslam` never imports the packages above it (`baselines`, `datasets`,
  `experiments`, `reports`) outside `linslam/cli`, the one place allowed to import upward;
- the flow runs one way: `datasets`, `baselines` and `experiments` never import `reports`, and
  `reports` reads results through `experiments.results` alone.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("linslam", "baselines", "datasets", "experiments", "reports")


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the project's packages."""
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = module_files()


def _owner(name: str) -> str | None:
    """The project module that `name` (a module or a name inside one) lives in, if any."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imported(module: str, path: Path) -> Iterator[str]:
    """Every dotted name `module` imports (absolute, with relative imports resolved)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([node.module] if node.module else [])])
            yield base
            yield from (f"{base}.{alias.name}" for alias in node.names)


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (itself excluded)."""
    graph = {}
    for module, path in MODULES.items():
        targets = {_owner(name) for name in _imported(module, path)}
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


GRAPH = import_graph()


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_the_reader_sees_every_package_and_its_imports():
    assert {m.split(".")[0] for m in MODULES} == set(PACKAGES)
    assert "linslam.graph" in GRAPH["linslam.io.g2o"]
    # a deferred import inside a function counts as well (`demo` imports the runner in `run`)
    assert "experiments.runner" in GRAPH["linslam.cli.demo"]


def test_circles_are_found_when_they_exist():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_no_circle_of_files_inside_linslam():
    inside = {m: {t for t in deps if _in(t, "linslam")}
              for m, deps in GRAPH.items() if _in(m, "linslam")}
    assert circles(inside) == []


def test_outlier_removal_does_not_import_the_linear_back_end():
    offending = {m: sorted(t for t in deps if _in(t, "linslam.linear"))
                 for m, deps in GRAPH.items() if _in(m, "linslam.outliers")}
    assert {m: t for m, t in offending.items() if t} == {}


@pytest.mark.parametrize("upper", ["baselines", "datasets", "experiments", "reports"])
def test_the_core_imports_upward_only_from_its_cli(upper):
    offending = {m: sorted(t for t in deps if _in(t, upper))
                 for m, deps in GRAPH.items()
                 if _in(m, "linslam") and not _in(m, "linslam.cli")}
    assert {m: t for m, t in offending.items() if t} == {}


def test_only_the_report_reads_reports_and_it_reads_results_through_one_module():
    for package in ("datasets", "baselines", "experiments"):
        for module, deps in GRAPH.items():
            if _in(module, package):
                assert not any(_in(t, "reports") for t in deps), module
    for module, deps in GRAPH.items():
        if _in(module, "reports"):
            into_experiments = {t for t in deps if _in(t, "experiments")}
            assert into_experiments <= {"experiments", "experiments.results"}, module
