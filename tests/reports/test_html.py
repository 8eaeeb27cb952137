"""The HTML page: a table of contents of every heading, and nothing loaded from a network.

Figures stay relative links to the PNGs inside the report folder (the folder is what one moves
or ships); an image source outside it becomes a plain link, so rendering loads nothing else.
"""

from __future__ import annotations

import re
from html.parser import HTMLParser

from linslam.cli import main
from reports.html import local_image, markdown_to_html


class Page(HTMLParser):
    """Tags with their attributes, headings with their text, and the TOC's links."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.headings: list[tuple[str, str]] = []  # (id, text)
        self.toc: list[tuple[str, str]] = []  # (href, text)
        self.style = ""
        self._heading: list[str] | None = None
        self._heading_id = ""
        self._link: list[str] | None = None
        self._href = ""
        self._in_toc = self._in_style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if re.fullmatch(r"h[1-6]", tag):
            self._heading, self._heading_id = [], a.get("id") or ""
        elif tag == "nav":
            self._in_toc = True
        elif tag == "a" and self._in_toc:
            self._link, self._href = [], a.get("href") or ""
        elif tag == "style":
            self._in_style = True

    def handle_endtag(self, tag: str) -> None:
        if re.fullmatch(r"h[1-6]", tag) and self._heading is not None:
            self.headings.append((self._heading_id, "".join(self._heading)))
            self._heading = None
        elif tag == "nav":
            self._in_toc = False
        elif tag == "a" and self._link is not None:
            self.toc.append((self._href, "".join(self._link)))
            self._link = None
        elif tag == "style":
            self._in_style = False

    def handle_data(self, data: str) -> None:
        for buf in (self._heading, self._link):
            if buf is not None:
                buf.append(data)
        if self._in_style:
            self.style += data


def parse(page: str) -> Page:
    p = Page()
    p.feed(page)
    return p


MARKDOWN = """# Report <x>

Intro with a [link](https://example.org/x) and ![fig](figures/a.png).

## Claims

### Part a

### Part a

## Real & more

#### deep

![remote](https://example.org/a.png) ![up](../secret.png) ![abs](/etc/x.png)
![proto](//example.org/y.png) ![ok](figures/./b.png)
"""


def test_every_heading_has_one_toc_entry_with_a_unique_anchor():
    page = parse(markdown_to_html(MARKDOWN, "t"))
    ids = [i for i, _ in page.headings]
    assert len(ids) == 6 and all(ids) and len(set(ids)) == len(ids)
    assert page.toc == [(f"#{i}", text) for i, text in page.headings]
    assert page.headings[0] == ("report-x", "Report <x>")
    # the TOC follows the title, before the first paragraph
    html = markdown_to_html(MARKDOWN, "t")
    assert html.index("</h1>") < html.index('<nav class="toc">') < html.index("<p>")


def test_the_toc_nests_by_level_and_is_absent_without_headings():
    html = markdown_to_html("## A\n\n### B\n\n## C\n", "t")
    toc = html[html.index("<nav"):html.index("</nav>")]
    assert re.sub(r"<a [^>]*>|</a>|<p>.*?</p>", "", toc) == (
        '<nav class="toc"><ul><li>A<ul><li>B</li></ul></li><li>C</li></ul>')
    assert "<nav" not in markdown_to_html("just text\n", "t")


def test_nothing_loads_from_outside_the_report_folder():
    page = parse(markdown_to_html(MARKDOWN, "t"))
    assert not [t for t, _ in page.tags if t in ("script", "link", "iframe", "object", "embed")]
    assert "@import" not in page.style and "url(" not in page.style
    sources = [a["src"] for t, a in page.tags if t == "img"]
    assert sources == ["figures/a.png", "figures/./b.png"]
    links = {a.get("href") for t, a in page.tags if t == "a"}
    assert {"https://example.org/a.png", "../secret.png", "/etc/x.png",
            "//example.org/y.png"} <= links  # shown as links, never loaded


def test_local_image_accepts_only_paths_inside_the_folder():
    assert local_image("figures/a.png") and local_image("a%20b.png")
    for url in ("http://x/a.png", "https://x/a.png", "//x/a.png", "/a.png", "../a.png",
                "figures/../../a.png", "%2e%2e/a.png", "data:image/png;base64,AAAA",
                "javascript:alert(1)", "\\\\server\\a.png"):
        assert not local_image(url), url


def test_a_built_report_renders_offline_with_every_heading_in_its_toc(tmp_path, capsys):
    config = tmp_path / "tiny.toml"
    config.write_text('name = "tiny"\nsection = "noise"\nseeds = [0]\n[[graphs]]\nlabel = "m"\n'
                      'kind = "manhattan"\nn = 30\n[[methods]]\nname = "linear-best"\n'
                      '[[methods]]\nname = "gtsam-lm"\n', encoding="utf-8")
    assert main(["run", str(config), "-o", str(tmp_path / "results"), "--no-progress"]) == 0
    out = tmp_path / "report"
    assert main(["report", str(tmp_path / "results"), "-o", str(out)]) == 0
    capsys.readouterr()
    text = (out / "report.html").read_text(encoding="utf-8")
    page = parse(text)
    assert len(page.headings) >= 2
    assert page.toc == [(f"#{i}", t) for i, t in page.headings]
    assert not re.search(r"<(script|link)\b", text)
    assert not re.search(r"""(src|href)=["']?https?://""", text.split("<body>")[0])
    sources = [a["src"] or "" for t, a in page.tags if t == "img"]
    assert sources
    root = out.resolve()
    for src in sources:
        path = (out / src).resolve()
        assert path.is_file() and root in path.parents, src
    for href in (a.get("href") or "" for t, a in page.tags if t == "a"):
        if not href.startswith(("#", "http://", "https://")):
            assert (out / href).resolve().is_file(), href  # CSV, LaTeX, PDF beside the page
