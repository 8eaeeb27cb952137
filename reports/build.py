"""`build_report(results, out)`: a report folder from one results folder (or a folder of them).

Writes `report.md` (the claims table first when any section judged claims, then one section
per results folder, each with its tables and figures), `report.html` (the same, rendered),
`tables/*.md|csv|tex` and `figures/*.png|pdf`. Rows are rebuilt from the trial files
(`reports.data.load_results`); trials not run yet are counted, damaged ones listed
with why, and a `results.csv` older than the trials is said to be stale (it is never what the
report reads).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from experiments.results import stale_results
from linslam.errors import InputError
from linslam.io.atomic import atomic_write
from reports.claims import LEVELS, claims_json, interval_text
from reports.data import MAX_LISTED, Results, load_results, one_line, safe_name
from reports.html import markdown_to_html
from reports.sections import Context, Section, build_section, report_order
from reports.stats import CONFIDENCE
from reports.tables import Statistic, md_cell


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


def _environment(folder: Path) -> dict[str, Any]:
    """`env.json` as an object ({} when it is missing or damaged: it only annotates)."""
    try:
        env = json.loads((folder / "env.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return env if isinstance(env, dict) else {}


def _object(value: object) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def provenance(results: Results) -> str:
    """Where the numbers come from: config, variant, commit, environment, missing trials."""
    rows = results.rows
    lines = [f"Results folder `{results.folder}`: {len(rows)} trials"
             + (f" ({int((rows['status'] == 'failed').sum())} failed)" if "status" in rows
                else "") + "."]
    spec = results.spec
    if spec.get("source"):
        lines.append(f"Config `{one_line(spec['source'])}`, variant "
                     f"{one_line(spec.get('variant', 'full'))}.")
    env = _environment(results.folder)
    git = _object(env.get("git"))
    commit = git.get("commit")
    dirty = " (uncommitted changes)" if git.get("dirty") else ""
    packages = _object(env.get("packages"))
    bits = [f"commit {one_line(commit)[:12]}{dirty}" if commit else None,
            f"Python {one_line(env.get('python'))}" if env.get("python") else None,
            f"CPU {one_line(env.get('cpu'))}" if env.get("cpu") else None,
            f"{one_line(env.get('cpu_count'))} cores" if env.get("cpu_count") else None,
            ", ".join(f"{k} {one_line(packages[k])}" for k in ("numpy", "scipy", "gtsam")
                      if k in packages) or None,
            "CHOLMOD" if env.get("cholmod") else None]
    if any(bits):
        lines.append("Environment: " + ", ".join(b for b in bits if b) + " (env.json).")
    missing = rows.attrs.get("missing", [])
    if missing:
        lines.append(f"**{len(missing)} trials of the spec have no trial file** (not run "
                     "yet): run `linslam run` again to complete them.")
    if stale_results(results.folder):
        lines.append("Note: `results.csv` is missing or older than the trial files; this report "
                     "was built from the trial files themselves.")
    return " ".join(lines)


def _trials(count: int) -> str:
    return f"{count} trial" if count == 1 else f"{count} trials"


def damaged_block(results: Results) -> str | None:
    """The damaged trials, one line each with why (None when there are none)."""
    if not results.damaged:
        return None
    listed = list(results.damaged.items())[:MAX_LISTED]
    lines = [f"**{_trials(len(results.damaged))} damaged**, left out of the tables and figures "
             "unless the note says otherwise (run `linslam run` again to redo them):", ""]
    lines += [f"- `trials/{one_line(trial_id)}.json`: {one_line(reason)}"
              for trial_id, reason in listed]
    if len(results.damaged) > len(listed):
        lines.append(f"- ... and {len(results.damaged) - len(listed)} more")
    return "\n".join(lines)


SMOKE_TEST = ("Quick variant: a smoke test, not evidence (few seeds and small graphs; the "
              "verdicts only show that the pipeline runs).")


#: the parts a verdict rests on besides its headline statistic: (level key, sub-key, label)
VERDICT_PARTS = (("accuracy", "generated", "ATE ratio"), ("accuracy", "real", "f/f*"),
                 ("memory", None, "memory slope"))


def _statistic_text(part: dict[str, Any]) -> str:
    return interval_text(part["statistic"], part["ci_low"], part["ci_high"]) + (
        f" vs {part['threshold']:.3g}" if part.get("threshold") is not None else "")


def _level_cells(level: dict[str, Any]) -> list[str]:
    """verdict, n, statistic: with several parts (C1's time and accuracy, C2's time and
    memory) every part with its own verdict, so the cell shows which part decided."""
    n = str(level["n_pairs"]) if level["verdict"] != "no data" else "—"
    if level["verdict"] == "no data":
        return [f"**{md_cell(level['verdict'])}**", n,
                md_cell(interval_text(level["statistic"], level["ci_low"], level["ci_high"]))]
    parts = []
    for key, sub, label in VERDICT_PARTS:
        part = level.get(key)
        part = part.get(sub) if isinstance(part, dict) and sub is not None else part
        if isinstance(part, dict) and part.get("verdict") is not None:
            parts.append(f"{label} {_statistic_text(part)} ({part['verdict']})")
    headline = _statistic_text(level)
    if parts and level.get("time_verdict") is not None:
        headline = f"time {headline} ({level['time_verdict']})"
    return [f"**{md_cell(level['verdict'])}**", n, md_cell("; ".join([headline, *parts]))]


def _survives(level: dict[str, Any]) -> str:
    return {True: "yes", False: "no", None: "—"}[level["survives_leave_one_out"]]


def claims_table(data: dict[str, dict[str, Any]]) -> str:
    """The claims table, rendered from `claims.json`'s data (`reports.claims.claims_json`)."""
    names = list(LEVELS)
    head = ["claim", "hypothesis"]
    for name in names:
        head += [f"{name} ({LEVELS[name]})", "n", f"statistic [{CONFIDENCE:.0%} CI] vs threshold"]
    head += ["survives leave-one-seed-out (" + " / ".join(names) + ")", "figures"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, claim in data.items():
        cells = [md_cell(key), md_cell(claim["hypothesis"])]
        for name in names:
            cells += _level_cells(claim[name])
        cells.append(" / ".join(_survives(claim[name]) for name in names))
        cells.append(", ".join(f"[{Path(f).stem}]({f})" for f in claim["figures"]) or "—")
        lines.append("| " + " | ".join(cells) + " |")
    quick = any(c.get("variant") == "quick" for c in data.values())
    caption = ((f"**{SMOKE_TEST}** " if quick else "")
               + "Each level: its verdict, the pairs (or trials) n, and the rule's statistic with "
               f"its {CONFIDENCE:.0%} interval against the threshold; the same data are in "
               "`claims.json`.")
    rules = "\n".join(f"- **{key}**: {c['rule']}." for key, c in data.items())
    notes = "\n".join(
        f"- **{key}**: " + "; ".join([f"{name}: {c[name]['note']}" for name in names
                                      if c[name]["note"]] + ([c["evidence"]] if c["evidence"]
                                                             else []))
        for key, c in data.items() if c["evidence"] or any(c[n]["note"] for n in names))
    return (caption + "\n\n" + "\n".join(lines) + "\n\nRules (applied to the tables below):"
            "\n\n" + rules + ("\n\nNotes:\n\n" + notes if notes else ""))


def _no_warning(message: str) -> None:
    """The default of `build_report(warn=...)`: say nothing."""


def _load_all(results_dir: str | Path) -> tuple[list[Results], list[InputError]]:
    """Every results folder under `results_dir`, and why any of several had nothing usable (an
    error when nothing usable remains anywhere)."""
    folders = results_folders(results_dir)
    loaded, refused = [], []
    for folder in folders:
        try:
            loaded.append(load_results(folder))
        except InputError as err:
            if len(folders) == 1:
                raise
            refused.append(err)
    if not loaded:
        raise refused[0]
    return loaded, refused


def skipped_block(refused: list[InputError]) -> str:
    """The results folders left out of the report, one line each with why."""
    return "\n".join(["**Results folders skipped** (nothing usable in them):", ""]
                     + [f"- {one_line(err)}" for err in refused])


def build_report(results_dir: str | Path, report_dir: str | Path,
                 statistic: Statistic = "median",
                 warn: Callable[[str], None] = _no_warning) -> list[Path]:
    """Write the report; returns the paths written (report.md first). `warn` gets one line
    per results folder skipped or holding damaged trials."""
    out = Path(report_dir)
    sections: list[tuple[Results, Section]] = []
    loaded, refused = _load_all(results_dir)
    for err in refused:
        warn(f"{err} (folder skipped)")
    out.mkdir(parents=True, exist_ok=True)
    for results in loaded:
        prefix = safe_name(results.name or results.folder.name)
        sections.append((results, build_section(Context(results, out, prefix, statistic))))
    sections.sort(key=lambda rs: report_order(rs[0].section))
    claims = [c for _, s in sections for c in s.claims]
    title = sections[0][0].name if len(sections) == 1 else one_line(Path(results_dir).name)
    md = [f"# linslam report: {title}",
          f"Built {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `linslam report`. "
          "Tables give the median and inter-quartile range over trials unless a caption says "
          "otherwise; figures' error bars are inter-quartile ranges."]
    if refused:
        md.append(skipped_block(refused))
    verdicts = claims_json(claims) if claims else {}
    if verdicts:
        md += ["## Claims", claims_table(verdicts)]
    from reports.glossary import glossary, glossary_block  # every label, beside the claims

    labels = glossary([results.rows for results, _ in sections])
    if labels:
        md += ["## Method labels", glossary_block(labels)]
    for results, sec in sections:
        md.append(f"## {one_line(sec.title)}")
        if results.description:
            md.append(results.description)
        md.append(provenance(results))
        damaged = damaged_block(results)
        if damaged:
            md.append(damaged)
            first = next(iter(results.damaged.items()))
            warn(f"{results.folder}: {_trials(len(results.damaged))} damaged, listed in the "
                 f"report (first: trials/{first[0]}.json: {first[1]})")
        md += sec.blocks
    text = "\n\n".join(md) + "\n"
    report_md, report_html = out / "report.md", out / "report.html"
    with atomic_write(report_md) as fh:
        fh.write(text)
    with atomic_write(report_html) as fh:
        fh.write(markdown_to_html(text, f"linslam report: {title}"))
    written = [report_md, report_html]
    if verdicts:
        with atomic_write(out / "claims.json") as fh:
            fh.write(json.dumps(verdicts, indent=2, allow_nan=False) + "\n")
        written.append(out / "claims.json")
    for sub in ("tables", "figures"):
        if (out / sub).is_dir():
            written += sorted((out / sub).iterdir())
    return written
