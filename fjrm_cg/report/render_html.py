"""HTML of a :class:`~fjrm_cg.report.document.Document`: one self-contained page (figures embedded as
data URIs, no network), the verdict cells coloured."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Sequence

from .document import Bullets, Document, Heading, Paragraph, Preformatted, Table

__all__ = ["STYLE", "cell_html", "table_html", "to_html", "figure_html"]

STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #eee; }
td.bad { background: #fde2e2; } td.good { background: #e2f5e2; }
figure { margin: 1.5em 0; } img { max-width: 100%; } code { background: #f4f4f4; }
"""

#: Cell texts coloured as a bad and a good verdict.
_BAD = ("not supported", "VIOLATED", "NO", "fails", "FAIL")
_GOOD = ("supported", "holds", "yes", "PASS")


def _inline(text: str) -> str:
    """Markdown inline markup (``code``, **bold**) of our reports as HTML."""
    out = html.escape(text)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", out)


def cell_html(text: str, *, tag: str = "td") -> str:
    """One table cell, a verdict coloured."""
    plain = text.replace("**", "")
    cls = ""
    if tag == "td" and any(plain.startswith(w) for w in _BAD):
        cls = ' class="bad"'
    elif tag == "td" and plain in _GOOD:
        cls = ' class="good"'
    return f"<{tag}{cls}>{html.escape(plain)}</{tag}>"


def table_html(rows: Sequence[Sequence[str]]) -> str:
    """A table: the header row first."""
    head = "<tr>" + "".join(cell_html(c, tag="th") for c in rows[0]) + "</tr>"
    body = "".join("<tr>" + "".join(cell_html(c) for c in r) + "</tr>" for r in rows[1:])
    return f"<table><thead>{head}</thead><tbody>{body}</tbody></table>"


def figure_html(path: Path) -> str:
    """A PNG embedded as a data URI, captioned with its file name."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(path.name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(path.name)}</figcaption></figure>")


def to_html(doc: Document, figures: Sequence[Path] = ()) -> str:
    """The document as one HTML page, then ``figures`` (PNG files) embedded."""
    parts = [f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{html.escape(doc.title)}</title>"
             f"<style>{STYLE}</style></head><body><h1>{html.escape(doc.title)}</h1>"]
    for b in doc.blocks:
        if isinstance(b, Heading):
            parts.append(f"<h{b.level}>{_inline(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            parts.append(f"<p>{_inline(b.text)}</p>")
        elif isinstance(b, Preformatted):
            parts.append("<pre>" + html.escape("\n".join(b.lines)) + "</pre>")
        elif isinstance(b, Bullets):
            parts.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Table):
            parts.append(table_html([b.header, *b.rows]))
        else:
            raise TypeError(f"to_html: unknown block {type(b).__name__}")
    parts += [figure_html(p) for p in figures if p.suffix == ".png"]
    parts.append("</body></html>\n")
    return "\n".join(parts)
