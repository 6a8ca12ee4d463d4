"""The report as a list of blocks, written as Markdown and as one self-contained HTML page.

Both files come from the same blocks, so they hold the same text and numbers; the HTML embeds
every figure (base64 PNG) and needs nothing beside it. Written here rather than with a Markdown
library: the report uses six kinds of block and two inline marks (`code`, **bold**), so a
renderer of exactly those is a few dozen lines, has no dependency, and cannot drift from the
Markdown (there is no parsing step that could read a table differently from how it was written).

Blocks: ``Heading(level, text)``, ``Para(text)``, ``Table(header, rows, align)``,
``Figure(path, caption)`` (path relative to the report's folder), ``Bullets(items)``,
``Code(text)``.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import re
from pathlib import Path
from typing import Sequence

__all__ = ["Heading", "Para", "Table", "Figure", "Bullets", "Code", "to_markdown", "to_html"]


@dataclasses.dataclass(frozen=True)
class Heading:
    level: int
    text: str


@dataclasses.dataclass(frozen=True)
class Para:
    text: str


@dataclasses.dataclass(frozen=True)
class Table:
    header: Sequence[str]
    rows: Sequence[Sequence[str]]
    #: per column "l" or "r" (default: the first column left, the others right)
    align: Sequence[str] | None = None

    def alignment(self) -> list[str]:
        if self.align is not None:
            return list(self.align)
        return ["l"] + ["r"] * (len(self.header) - 1)


@dataclasses.dataclass(frozen=True)
class Figure:
    path: str
    caption: str


@dataclasses.dataclass(frozen=True)
class Bullets:
    items: Sequence[str]


@dataclasses.dataclass(frozen=True)
class Code:
    text: str


def _cell_md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks) -> str:
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, Para):
            out.append(b.text)
        elif isinstance(b, Table):
            marks = {"l": ":---", "r": "---:"}
            out.append("| " + " | ".join(_cell_md(h) for h in b.header) + " |")
            out.append("|" + "|".join(marks[a] for a in b.alignment()) + "|")
            for row in b.rows:
                out.append("| " + " | ".join(_cell_md(c) for c in row) + " |")
        elif isinstance(b, Figure):
            out.append(f"![{b.caption}]({b.path})\n\n*{b.caption}*")
        elif isinstance(b, Bullets):
            out.append("\n".join(f"- {item}" for item in b.items))
        elif isinstance(b, Code):
            out.append("```\n" + b.text.rstrip("\n") + "\n```")
        else:
            raise TypeError(f"unknown report block {b!r}")
        out.append("")
    return "\n".join(out)


_INLINE = re.compile(r"`([^`]+)`|\*\*([^*]+)\*\*")


def _inline(text: str) -> str:
    """`code` and **bold** to HTML; everything else escaped."""
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos:m.start()]))
        if m.group(1) is not None:
            out.append(f"<code>{html.escape(m.group(1))}</code>")
        else:
            out.append(f"<strong>{html.escape(m.group(2))}</strong>")
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; }
th { background: #eee; }
td.r, th.r { text-align: right; } td.l, th.l { text-align: left; }
code { background: #f3f3f3; padding: 0 0.2em; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-style: italic; font-size: 0.9em; }
"""


def to_html(blocks, base: str | Path, title: str) -> str:
    """One page; figures are read from ``base / path`` and embedded (a missing one is named)."""
    base = Path(base)
    out = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
           f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>"]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{_inline(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            out.append(f"<p>{_inline(b.text)}</p>")
        elif isinstance(b, Table):
            align = b.alignment()
            out.append("<table><thead><tr>" + "".join(
                f"<th class=\"{a}\">{_inline(str(h))}</th>" for h, a in zip(b.header, align))
                + "</tr></thead><tbody>")
            for row in b.rows:
                out.append("<tr>" + "".join(f"<td class=\"{a}\">{_inline(str(c))}</td>"
                                            for c, a in zip(row, align)) + "</tr>")
            out.append("</tbody></table>")
        elif isinstance(b, Figure):
            path = base / b.path
            if path.is_file():
                data = base64.b64encode(path.read_bytes()).decode("ascii")
                img = f"<img src=\"data:image/png;base64,{data}\" alt=\"{html.escape(b.caption)}\">"
            else:
                img = f"<p>(figure {html.escape(b.path)} is missing)</p>"
            out.append(f"<figure>{img}<figcaption>{_inline(b.caption)}</figcaption></figure>")
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Code):
            out.append(f"<pre>{html.escape(b.text)}</pre>")
        else:
            raise TypeError(f"unknown report block {b!r}")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
