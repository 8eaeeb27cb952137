"""The HTML rendering of the report's Markdown, and the fixed per-method styles."""

from __future__ import annotations

from reports.html import markdown_to_html
from reports.style import REGISTRY, method_style


def test_markdown_subset_renders_and_escapes():
    md = ("# Title <x>\n\nSome **bold** and *it* text with `code` and a [link](a.csv).\n\n"
          "| a | b |\n|---|---|\n| **1** | 2 \\| 3 |\n\n![fig](figures/f.png)\n\n- one\n- two\n")
    page = markdown_to_html(md, "t")
    assert '<h1 id="title-x">Title &lt;x&gt;</h1>' in page
    assert "<strong>bold</strong>" in page and "<em>it</em>" in page
    assert "<code>code</code>" in page and '<a href="a.csv">link</a>' in page
    assert "<td><strong>1</strong></td><td>2 | 3</td>" in page
    assert '<img src="figures/f.png" alt="fig">' in page
    assert "<ul><li>one</li><li>two</li></ul>" in page
    assert "<script" not in markdown_to_html("<script>alert(1)</script>")


def test_styles_are_fixed_and_distinct_for_the_main_methods():
    main = ["linear-paper", "linear-best", "gtsam-lm", "lago", "fastsync", "ekf", "gtsam-gnc",
            "gtsam-lm-cauchy", "gtsam-lm-dcs"]
    assert len({(REGISTRY[m].color, REGISTRY[m].marker) for m in main}) == len(main)
    assert method_style("some-new-variant") == method_style("some-new-variant")


def test_no_two_registered_methods_share_a_colour_and_marker():
    pairs = [(style.color, style.marker) for name, style in REGISTRY.items() if name != "truth"]
    assert len(set(pairs)) == len(pairs)


def test_every_label_of_every_shipped_config_has_its_own_colour_and_marker():
    """Quick and full variants of experiments/configs/*.toml: every label a figure styles (the
    label before any sweep suffix) has a registered style, and no two labels share one, so a
    label is drawn the same in every figure and never like another."""
    from pathlib import Path

    from experiments.spec import load_spec

    configs = sorted((Path(__file__).resolve().parents[2] / "experiments" / "configs")
                     .glob("*.toml"))
    assert configs
    labels = {m.base or m.label for config in configs for quick in (False, True)
              for part in load_spec(config, quick=quick, check=False).parts
              for m in part.methods}
    assert "linear-gps-absolute" in labels and "lm-from-lago" in labels
    assert sorted(labels - set(REGISTRY)) == []
    styles = {label: (method_style(label).color, method_style(label).marker) for label in labels}
    assert len(set(styles.values())) == len(styles)
