"""A self-contained HTML rendering of the report's Markdown (no network, no extra package).

Renders the subset the report writes: headings, paragraphs, pipe tables, images, links, bold,
italics, inline code, bullet lists and fenced code blocks. Text is HTML-escaped first, so a
label can never inject markup. The page is one file with its styles inline; images stay as
relative links to the PNGs beside it.
"""

from __future__ import annotations

import html
import re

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


def inline(text: str) -> str:
    """Inline Markdown of already-escaped text -> HTML."""
    text = re.sub(r"`([^`]+)`", r"<code>\1</code>", text)
    text = re.sub(r"!\[([^\]]*)\]\(([^)\s]+)\)", r'<img src="\2" alt="\1">', text)
    text = re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r'<a href="\2">\1</a>', text)
    text = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", text)
    text = re.sub(r"(?<![*\w])\*([^*\s][^*]*)\*(?![*\w])", r"<em>\1</em>", text)
    return text


def _cells(line: str) -> list[str]:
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
        raw = lines[k]
        line = html.escape(raw, quote=False)
        stripped = line.strip()
        if stripped.startswith("```"):
            flush()
            k += 1
            code = []
            while k < len(lines) and not lines[k].strip().startswith("```"):
                code.append(html.escape(lines[k], quote=False))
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
                body.append(_cells(html.escape(lines[k], quote=False)))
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
                items.append(inline(re.sub(r"^\s*[-*]\s+", "",
                                           html.escape(lines[k], quote=False))))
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
