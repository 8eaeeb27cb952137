"""A self-contained HTML rendering of the report's Markdown (no network, no extra package).

Renders the subset the report writes: headings, paragraphs, pipe tables, images, links, bold,
italics, inline code, bullet lists and fenced code blocks. Every character of the text is
HTML-escaped (attribute values too), so a label or a description can never inject markup, and
a link or image keeps its target only when that is an http, https or relative URL. The page is
one file with its styles inline; images stay as relative links to the PNGs beside it.
"""

from __future__ import annotations

import html
import re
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


def markdown_to_html(markdown: str, title: str = "report") -> str:
    """The whole page."""
    out: list[str] = []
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
            out.append(f"<h{level}>{inline(m.group(2))}</h{level}>")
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
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(out) + "\n</body></html>\n")
