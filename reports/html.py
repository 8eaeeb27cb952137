"""A self-contained HTML rendering of the report's Markdown (no network, no extra package).

Renders the subset the report writes: headings, paragraphs, pipe tables, images, links, bold,
italics, inline code, bullet lists and fenced code blocks, with a table of contents of every
heading (each heading gets an anchor). Every character of the text is HTML-escaped (attribute
values too), so a label or a description can never inject markup, and a link keeps its target
only when that is an http, https or relative URL.

It renders without a network: the styles are inline, there is no script, and no resource
loads from anywhere but the report folder. Images stay as relative links to the PNGs beside
the page (so report.html stays small and the report folder is what one moves or ships); an
image whose source is not a relative path inside the folder (an http(s) URL, an absolute path,
a `..` that climbs out) becomes a plain link to it, never an `<img>` that would load it.
"""

from __future__ import annotations

import html
import posixpath
import re
from dataclasses import dataclass
from urllib.parse import unquote

_STYLE = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.88em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f2f2f2; } td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; border: 1px solid #eee; }
code, pre { background: #f6f8fa; font-size: 0.9em; } pre { padding: 0.8em; overflow-x: auto; }
h1, h2, h3 { border-bottom: 1px solid #eee; padding-bottom: 0.2em; }
nav.toc { background: #fafafa; border: 1px solid #eee; padding: 0.4em 1em; font-size: 0.92em; }
nav.toc ul { margin: 0.2em 0; padding-left: 1.3em; }
"""


_TOKEN = re.compile(r"`(?P<code>[^`]+)`"
                    r"|!\[(?P<alt>[^\]]*)\]\((?P<src>[^)\s]+)\)"
                    r"|\[(?P<text>[^\]]+)\]\((?P<href>[^)\s]+)\)")
"""Code spans, images and links, matched left to right (a code span's text is never a link)."""

_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
"""Control characters: never in the page (NUL also marks the placeholders of `inline`)."""

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*):")
_SAFE_SCHEMES = frozenset({"http", "https"})


def safe_url(url: str) -> bool:
    """True for an http, https or relative URL. Judged as a browser reads it (tabs and newlines
    removed, leading and trailing controls and spaces stripped) and also after decoding HTML
    entities and %-escapes, so `JaVaScRiPt:`, ` javascript:`, `java&#x09;script:` and
    `javascript&#58;` are all refused, as are data:, vbscript: and every other scheme."""
    for view in (url, html.unescape(url), unquote(url), unquote(html.unescape(url))):
        cleaned = re.sub(r"[\t\n\r]", "", view).strip("".join(map(chr, range(33))))
        scheme = _SCHEME.match(cleaned)
        if scheme is not None:
            if scheme.group(1).lower() not in _SAFE_SCHEMES:
                return False
        elif ":" in re.split(r"[/?#\\]", cleaned, maxsplit=1)[0]:
            return False  # a colon before any path: not a plain relative URL
    return True


def local_image(url: str) -> bool:
    """True for an image source the page may load: a relative path that stays inside the
    report folder (no scheme, not absolute or protocol-relative, no `..` above the folder)."""
    if not safe_url(url) or _SCHEME.match(url.strip()):
        return False
    path = unquote(html.unescape(url)).split("?", 1)[0].split("#", 1)[0].replace("\\", "/")
    if not path or path.startswith("/"):
        return False
    normal = posixpath.normpath(path)
    return normal != ".." and not normal.startswith("../")


def _emphasis(escaped: str) -> str:
    escaped = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", escaped)
    return re.sub(r"(?<![*\w])\*([^*\s][^*]*)\*(?![*\w])", r"<em>\1</em>", escaped)


def inline(text: str) -> str:
    """Inline Markdown -> HTML. Every character of `text` is HTML-escaped (quotes too, so no
    value can leave an attribute); links and images keep their target only when it is an http,
    https or relative URL (`safe_url`), else they stay as their escaped Markdown text."""
    pieces: list[str] = []

    def keep(piece: str) -> str:
        pieces.append(piece)
        return f"\x00{len(pieces) - 1}\x00"

    def token(m: re.Match[str]) -> str:
        if m["code"] is not None:
            return keep(f"<code>{html.escape(m['code'])}</code>")
        url = m["src"] if m["src"] is not None else m["href"]
        if not safe_url(url):
            return keep(html.escape(m.group(0)))
        if m["src"] is not None:
            if not local_image(url):  # a link, so that rendering loads nothing from outside
                return keep(f'<a href="{html.escape(url)}">{html.escape(m["alt"] or url)}</a>')
            return keep(f'<img src="{html.escape(url)}" alt="{html.escape(m["alt"])}">')
        return keep(f'<a href="{html.escape(url)}">{inline(m["text"])}</a>')

    marked = _TOKEN.sub(token, _CONTROL.sub("", text))
    rendered = _emphasis(html.escape(marked))
    return re.sub("\x00([0-9]+)\x00", lambda m: pieces[int(m.group(1))], rendered)


def _cells(line: str) -> list[str]:
    r"""The cells of a Markdown table row; `\|` is a `|` inside a cell."""
    body = line.strip()
    if body.startswith("|"):
        body = body[1:]
    if body.endswith("|") and not body.endswith(r"\|"):
        body = body[:-1]
    return [c.strip().replace(r"\|", "|") for c in re.split(r"(?<!\\)\|", body)]


@dataclass(frozen=True)
class Heading:
    """A heading of the page, as the table of contents lists it."""

    level: int
    """1 to 6."""
    anchor: str
    """Its `id` (unique in the page)."""
    html: str
    """Its rendered text."""


def _anchor(text: str, taken: set[str]) -> str:
    """A unique id from a heading's text: lower-case letters, digits and dashes."""
    base = re.sub(r"[^a-z0-9]+", "-", html.unescape(re.sub(r"<[^>]*>", "", text)).lower())
    base = base.strip("-") or "section"
    anchor, k = base, 2
    while anchor in taken:
        anchor, k = f"{base}-{k}", k + 1
    taken.add(anchor)
    return anchor


def _plain(rendered: str) -> str:
    """Rendered inline HTML as escaped text (a heading's link must not nest in the TOC's)."""
    return html.escape(html.unescape(re.sub(r"<[^>]*>", "", rendered)))


def table_of_contents(headings: list[Heading]) -> str:
    """Nested lists of links to every heading, by level."""
    if not headings:
        return ""
    out = ['<nav class="toc"><p><strong>Contents</strong></p>']
    depth = 0
    top = min(h.level for h in headings)
    for h in headings:
        level = h.level - top + 1
        if level > depth:
            out.append("<ul><li>" * (level - depth))
        else:
            out.append("</li></ul>" * (depth - level) + "</li><li>")
        depth = level
        out.append(f'<a href="#{h.anchor}">{_plain(h.html)}</a>')
    out.append("</li></ul>" * depth + "</nav>")
    return "".join(out)


def markdown_to_html(markdown: str, title: str = "report") -> str:
    """The whole page: the table of contents after the first heading when that is the page's
    title (level 1), else at the top."""
    out: list[str] = []
    headings: list[Heading] = []
    taken: set[str] = set()
    lines = markdown.splitlines()
    k = 0
    para: list[str] = []

    def flush() -> None:
        if para:
            out.append("<p>" + inline(" ".join(para)) + "</p>")
            para.clear()

    while k < len(lines):
        line = lines[k]
        stripped = line.strip()
        if stripped.startswith("```"):
            flush()
            k += 1
            code = []
            while k < len(lines) and not lines[k].strip().startswith("```"):
                code.append(html.escape(_CONTROL.sub("", lines[k])))
                k += 1
            out.append("<pre><code>" + "\n".join(code) + "</code></pre>")
        elif not stripped:
            flush()
        elif m := re.match(r"^(#{1,6})\s+(.*)$", stripped):
            flush()
            level = len(m.group(1))
            text = inline(m.group(2))
            headings.append(Heading(level, _anchor(text, taken), text))
            out.append(f'<h{level} id="{headings[-1].anchor}">{text}</h{level}>')
        elif stripped.startswith("|") and k + 1 < len(lines) and re.match(
                r"^\|?\s*:?-{3,}", lines[k + 1].strip()):
            flush()
            header = _cells(line)
            k += 2
            body = []
            while k < len(lines) and lines[k].strip().startswith("|"):
                body.append(_cells(lines[k]))
                k += 1
            out.append("<table><thead><tr>" + "".join(f"<th>{inline(c)}</th>" for c in header)
                       + "</tr></thead><tbody>")
            for r in body:
                out.append("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>")
            out.append("</tbody></table>")
            continue
        elif re.match(r"^[-*]\s+", stripped):
            flush()
            items = []
            while k < len(lines) and re.match(r"^\s*[-*]\s+", lines[k]):
                items.append(inline(re.sub(r"^\s*[-*]\s+", "", lines[k])))
                k += 1
            out.append("<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>")
            continue
        else:
            para.append(stripped)
        k += 1
    flush()
    toc = table_of_contents(headings)
    at = 1 if out and headings and headings[0].level == 1 and out[0].startswith("<h1 ") else 0
    out.insert(at, toc)
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(out) + "\n</body></html>\n")
