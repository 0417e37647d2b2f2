"""report.html from report.md's lines: one page that opens from the file system, its CSS
inline and its figures inlined as data: URIs, so it needs no network and no folder.

It renders the Markdown the report's sections write, and only that: `#` headings,
paragraphs, tables, `- ` bullets (a line indented by two spaces continues the bullet
above), `![alt](file)` figures, `**bold**` and `` `code` ``. The markdown stays the one
text; this page is its rendering."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto;
       padding: 0 1rem; line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.5rem 0 1rem; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; text-align: left; }
th { background: #f2f2f2; }
code { font-size: 0.85rem; background: #f5f5f5; padding: 0 0.2rem; word-break: break-all; }
img { max-width: 100%; }
"""
INLINE = re.compile(r"\*\*(.+?)\*\*|`([^`]+)`")
FIGURE = re.compile(r"^!\[([^\]]*)\]\(([^)]+)\)$")


def page(lines: list[str], folder: Path) -> str:
    """The HTML page of report.md's `lines`, its figures read from `folder`."""
    title = lines[0].lstrip("# ") if lines and lines[0].startswith("# ") else "knotlog report"
    body: list[str] = []
    for block in _blocks(lines):
        item = _block(block, folder)
        if item.startswith("<li>"):  # a bullet: into the list the bullets before opened
            if body and body[-1] == "</ul>":
                body.pop()
            else:
                body.append("<ul>")
            body += [item, "</ul>"]
        else:
            body.append(item)
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def _blocks(lines: list[str]) -> list[list[str]]:
    """`lines` cut at blank lines, and before a bullet or a heading."""
    blocks: list[list[str]] = []
    current: list[str] = []
    for line in lines:
        if not line.strip() or line.startswith(("#", "- ")):
            if current:
                blocks.append(current)
            current = []
        if line.strip():
            current.append(line)
    if current:
        blocks.append(current)
    return blocks


def _block(block: list[str], folder: Path) -> str:
    first = block[0]
    if first.startswith("#"):
        level = len(first) - len(first.lstrip("#"))
        return f"<h{level}>{_inline(first[level:].strip())}</h{level}>"
    if first.startswith("|"):
        return _table(block)
    figure = FIGURE.match(first)
    if figure and len(block) == 1:
        return _figure(figure.group(1), folder / figure.group(2))
    if first.startswith("- "):
        text = " ".join([first[2:], *(line.strip() for line in block[1:])])
        return f"<li>{_inline(text)}</li>"
    return f"<p>{_inline(' '.join(block))}</p>"


def _cells(row: str) -> list[str]:
    # A cell's "|" is written "\|" (the command line's); split at the others only.
    parts = re.split(r"(?<!\\)\|", row.strip().strip("|"))
    return [part.strip().replace("\\|", "|") for part in parts]


def _table(block: list[str]) -> str:
    head, rows = _cells(block[0]), [_cells(row) for row in block[2:]]
    out = ["<table>", "<tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>" for row in rows]
    return "\n".join([*out, "</table>"])


def _figure(alt: str, path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"></p>'


def _inline(text: str) -> str:
    """`text` escaped, with its **bold** and `code` marked up."""
    out: list[str] = []
    last = 0
    for match in INLINE.finditer(text):
        out.append(html.escape(text[last : match.start()]))
        if match.group(1) is not None:
            out.append(f"<strong>{_inline(match.group(1))}</strong>")
        else:
            out.append(f"<code>{html.escape(match.group(2))}</code>")
        last = match.end()
    out.append(html.escape(text[last:]))
    return "".join(out)
