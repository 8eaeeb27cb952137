"""`build_report(results, out)`: a report folder from one results folder (or a folder of them).

Writes `report.md` (the claims table first when any section judged claims, then one section
per results folder, each with its tables and figures), `report.html` (the same, rendered),
`tables/*.md|csv|tex` and `figures/*.png|pdf`. Rows are rebuilt from the trial files by the
runner's `collect_results`; trials whose files are missing or damaged are listed, and a
`results.csv` older than the trials is said to be stale (it is never what the report reads).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from linslam.errors import InputError
from linslam.io.atomic import atomic_write
from reports.claims import Claim
from reports.data import Results, load_results, safe_name
from reports.html import markdown_to_html
from reports.sections import Context, Section, build_section
from reports.tables import Statistic

SECTION_ORDER = ("reproduce", "knobs", "ablate-thresholds", "ablate-gps-triangles", "noise",
                 "outliers", "scaling", "initialization", "real")
"""Order of the sections in a report of several results folders."""


def results_folders(path: str | Path) -> list[Path]:
    """`path` itself when it holds trials, else its sub-folders that do (sorted)."""
    p = Path(path)
    if (p / "trials").is_dir():
        return [p]
    if p.is_dir():
        found = sorted(q for q in p.iterdir() if (q / "trials").is_dir())
        if found:
            return found
    raise InputError("not a results folder (no trials/ in it or its sub-folders; run "
                     "`linslam run` first)", source=str(path))


def provenance(results: Results) -> str:
    """Where the numbers come from: config, variant, commit, environment, missing trials."""
    from experiments.results import stale_results

    rows = results.rows
    lines = [f"Results folder `{results.folder}`: {len(rows)} trials"
             + (f" ({int((rows['status'] == 'failed').sum())} failed)" if "status" in rows
                else "") + "."]
    spec = results.spec
    if spec.get("source"):
        lines.append(f"Config `{spec['source']}`, variant {spec.get('variant', 'full')}.")
    env_path = results.folder / "env.json"
    if env_path.exists():
        try:
            env = json.loads(env_path.read_text(encoding="utf-8"))
        except ValueError:
            env = {}
        git = env.get("git") or {}
        commit = git.get("commit") if isinstance(git, dict) else None
        dirty = " (uncommitted changes)" if isinstance(git, dict) and git.get("dirty") else ""
        packages = env.get("packages") or {}
        bits = [f"commit {str(commit)[:12]}{dirty}" if commit else None,
                f"Python {env.get('python')}" if env.get("python") else None,
                f"CPU {env.get('cpu')}" if env.get("cpu") else None,
                f"{env.get('cpu_count')} cores" if env.get("cpu_count") else None,
                ", ".join(f"{k} {packages[k]}" for k in ("numpy", "scipy", "gtsam")
                          if k in packages) or None,
                "CHOLMOD" if env.get("cholmod") else None]
        if any(bits):
            lines.append("Environment: " + ", ".join(b for b in bits if b) + " (env.json).")
    missing = rows.attrs.get("missing", [])
    if missing:
        lines.append(f"**{len(missing)} trials of the spec have no valid trial file** (not run "
                     "yet, or damaged): run `linslam run` again to complete them.")
    if stale_results(results.folder):
        lines.append("Note: `results.csv` is missing or older than the trial files; this report "
                     "was built from the trial files themselves.")
    return " ".join(lines)


def claims_table(claims: list[Claim]) -> str:
    lines = ["| claim | hypothesis | verdict | evidence | figures |", "|---|---|---|---|---|"]
    for c in claims:
        figs = ", ".join(f"[{Path(f).stem}]({f})" for f in c.figures) or "—"
        lines.append(f"| {c.key} | {c.hypothesis} | **{c.verdict}** | {c.evidence} | {figs} |")
    rules = "\n".join(f"- **{c.key}**: {c.rule}" for c in claims)
    return "\n".join(lines) + "\n\nRules (applied to the tables below):\n\n" + rules


def build_report(results_dir: str | Path, report_dir: str | Path,
                 statistic: Statistic = "median") -> list[Path]:
    """Write the report; returns the paths written (report.md first)."""
    out = Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    sections: list[tuple[Results, Section]] = []
    for folder in results_folders(results_dir):
        results = load_results(folder)
        prefix = safe_name(results.name or folder.name)
        sections.append((results, build_section(Context(results, out, prefix, statistic))))
    order = {kind: k for k, kind in enumerate(SECTION_ORDER)}
    sections.sort(key=lambda rs: order.get(rs[0].section, len(order)))
    claims = [c for _, s in sections for c in s.claims]
    title = sections[0][0].name if len(sections) == 1 else Path(results_dir).name
    md = [f"# linslam report: {title}",
          f"Built {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `linslam report`. "
          "Tables give the median and inter-quartile range over trials unless a caption says "
          "otherwise; figures' error bars are inter-quartile ranges."]
    if claims:
        md += ["## Claims", claims_table(claims)]
    for results, sec in sections:
        md.append(f"## {sec.title}")
        if results.spec.get("description"):
            md.append(str(results.spec["description"]))
        md.append(provenance(results))
        md += sec.blocks
    text = "\n\n".join(md) + "\n"
    report_md, report_html = out / "report.md", out / "report.html"
    with atomic_write(report_md) as fh:
        fh.write(text)
    with atomic_write(report_html) as fh:
        fh.write(markdown_to_html(text, f"linslam report: {title}"))
    written = [report_md, report_html]
    for sub in ("tables", "figures"):
        if (out / sub).is_dir():
            written += sorted((out / sub).iterdir())
    return written
