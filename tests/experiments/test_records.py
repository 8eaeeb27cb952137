"""experiments.records: deterministic Markdown from small result files, written between markers."""

from __future__ import annotations

import json

from experiments import records


def small_inputs(tmp_path):
    choose = [{"L": L, "var": "paper", "ref": ref,
               "manhattan-s0-spread1": {"f_ratio": f, "ate_opt": 0.1},
               "intel": {"f_ratio": f + 0.5, "ate_opt": 0.2}}
              for L, ref, f in ((30, "linear", 1.5), (300, "gn2", 1.0001234567))]
    bench = {"meta": {"date_utc": "x"}, "metrics": {
        "intel.poses": {"value": 1728, "unit": "count", "better": "none"},
        "intel.linear_best.total_s": {"value": 0.0123456, "unit": "s", "better": "lower"},
        "intel.linear_best.f_ratio": {"value": 1.00001234, "unit": "ratio", "better": "lower"},
        "intel.reference.total_s": {"value": 0.01, "unit": "s", "better": "lower"},
        "intel.ratio.gtsam_lm_over_linear_best": {"value": 5.25, "unit": "ratio",
                                                  "better": "higher"}}}
    scale = {"rows": [{"n": 1000, "method": "linear-best", "edges": 1468, "total_s": 0.02,
                       "peak_rss_mb": 163.4, "status": "ok"},
                      {"n": 4000, "method": "ekf", "status": "failed", "error": "exit 1: refused"}],
             "slopes": {"linear-best": None}}
    paths = {}
    for name, data in (("choose_json", choose), ("bench", bench), ("scale", scale)):
        paths[name] = tmp_path / f"{name}.json"
        paths[name].write_text(json.dumps(data))
    return paths


def test_render_is_deterministic_and_ranks_the_grid(tmp_path):
    paths = small_inputs(tmp_path)
    text = records.render(**paths)
    assert text == records.render(**paths)
    grid = text.split("### The benchmark")[0]
    assert grid.index("| 300 | paper | gn2 | 1.00012 |") < grid.index("| 30 | paper | linear |")
    assert "| intel | linear_best | - | 0.01235 | - | 1.00001 |" in text  # no first_s
    assert "| intel | gtsam_lm_over_linear_best | 5.25 |" in text
    assert "| ekf | 4000 | - | - | - | failed | exit 1: refused |" in text
    assert "| linear-best | - |" in text


def test_the_block_is_replaced_between_markers(tmp_path):
    paths = small_inputs(tmp_path)
    readme = tmp_path / "README.md"
    readme.write_text("# Results\n\nintro\n")
    first = records.update_readme(readme, **paths)
    assert first.startswith("# Results\n\nintro\n\n" + records.BEGIN)
    assert first.rstrip().endswith(records.END)
    readme.write_text(first + "after\n")
    second = records.update_readme(readme, **paths)
    assert second == first + "after\n"
    assert second.count(records.BEGIN) == 1


def test_the_committed_readme_is_up_to_date():
    text = records.README.read_text(encoding="utf-8")
    assert records.replace_block(text, records.render()) == text


def test_the_reference_ratios_are_listed_with_the_first_calls_and_with_the_repeats(tmp_path):
    paths = small_inputs(tmp_path)
    bench = json.loads(paths["bench"].read_text())
    bench["metrics"].update({
        "intel.ratio.linear_paper_over_reference": {"value": 1.375, "unit": "ratio",
                                                    "better": "lower"},
        "intel.ratio_repeat.linear_paper_over_reference": {"value": 1.125, "unit": "ratio",
                                                           "better": "lower"},
        "intel.reference.first_s": {"value": 0.02, "unit": "s", "better": "lower"}})
    paths["bench"].write_text(json.dumps(bench))
    text = records.render(**paths)
    first, repeat = text.split("### Scaling")[0].split("Paired ratios of the repeats")
    assert "| intel | linear_paper_over_reference | 1.375 |" in first.split("first calls")[1]
    assert "| intel | linear_paper_over_reference | 1.125 |" in repeat
    assert "1.125" not in first and "1.375" not in repeat
    assert "| intel | reference |" not in text  # the reference is no contender row


def test_the_cli_figure_has_its_own_table_not_the_paired_ratios(tmp_path):
    paths = small_inputs(tmp_path)
    without = records.render(**paths)
    assert "linslam solve" not in without  # a result without the figure: no table
    bench = json.loads(paths["bench"].read_text())
    bench["metrics"].update({
        "intel.linear_best.cli_total_s": {"value": 0.016, "unit": "s", "better": "lower"},
        "intel.ratio.linear_best_cli_over_repeat": {"value": 1.296, "unit": "ratio",
                                                    "better": "lower"}})
    paths["bench"].write_text(json.dumps(bench))
    text = records.render(**paths)
    head, cli = text.split("### Scaling")[0].split("linear-best as a user runs it")
    assert "| graph | linslam solve s | repeat setup + solve s | ratio |" in cli
    # the denominator the ratio used (the repeats' setup + solve): 0.016 / 1.296
    assert "| intel | 0.016 | 0.01235 | 1.296 |" in cli
    assert "linear_best_cli_over_repeat" not in head and "1.296" not in head
    assert "| intel | gtsam_lm_over_linear_best | 5.25 |" in head
    assert "| intel | linear_best | - | 0.01235 | - | 1.00001 |" in head  # no new column
