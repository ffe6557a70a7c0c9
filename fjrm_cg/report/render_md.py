"""Markdown of a :class:`~fjrm_cg.report.document.Document` (every report's ``.md`` file)."""

from __future__ import annotations

from .document import Bullets, Document, Heading, Paragraph, Preformatted, Table

__all__ = ["to_markdown"]


def _cell(text: str) -> str:
    # a pipe inside a cell would end it
    return text.replace("|", "\\|")


def to_markdown(doc: Document) -> str:
    """The document as Markdown: a ``#`` title, then each block followed by a blank line."""
    lines = [f"# {doc.title}", ""]
    for b in doc.blocks:
        if isinstance(b, Heading):
            lines += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, Paragraph):
            lines += [b.text, ""]
        elif isinstance(b, Preformatted):
            lines += ["    " + line if line else "" for line in b.lines] + [""]
        elif isinstance(b, Bullets):
            lines += [f"- {item}" for item in b.items] + [""]
        elif isinstance(b, Table):
            lines += ["| " + " | ".join(_cell(h) for h in b.header) + " |",
                      "|" + " --- |" * len(b.header)]
            lines += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in b.rows]
            lines.append("")
        else:
            raise TypeError(f"to_markdown: unknown block {type(b).__name__}")
    return "\n".join(lines)
