"""The typed content of a report (headings, paragraphs, tables, lists, preformatted text), which
:mod:`fjrm_cg.report.render_md` and :mod:`fjrm_cg.report.render_html` render; a study's record becomes a
:class:`Document` in its report module (``verify_report``, ``design_report``, ``claims``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Union

__all__ = ["Heading", "Paragraph", "Preformatted", "Bullets", "Table", "Block", "Document", "table"]


@dataclass(frozen=True, kw_only=True)
class Heading:
    """A section heading; ``level`` 1 is the title."""

    text: str
    level: int = 2


@dataclass(frozen=True, kw_only=True)
class Paragraph:
    """One paragraph of text (Markdown inline markup: ``code``, **bold**)."""

    text: str


@dataclass(frozen=True, kw_only=True)
class Preformatted:
    """Lines shown as they are (formulas)."""

    lines: tuple[str, ...]


@dataclass(frozen=True, kw_only=True)
class Bullets:
    """A list of items."""

    items: tuple[str, ...]


@dataclass(frozen=True, kw_only=True)
class Table:
    """A table: a header and rows of cells, every row as wide as the header."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]

    def __post_init__(self) -> None:
        bad = [i for i, r in enumerate(self.rows) if len(r) != len(self.header)]
        if bad:
            raise ValueError(f"Table: rows {bad} do not have the header's {len(self.header)} cells")


Block = Union[Heading, Paragraph, Preformatted, Bullets, Table]


@dataclass(frozen=True, kw_only=True)
class Document:
    """A report: its title and blocks in order."""

    title: str
    blocks: tuple[Block, ...]


def table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> Table:
    """A :class:`Table` from any sequences (cells converted with ``str``)."""
    return Table(header=tuple(header), rows=tuple(tuple(str(c) for c in r) for r in rows))
