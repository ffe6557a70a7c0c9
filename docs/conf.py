"""Sphinx configuration of the fjrm-cg manual (``python -m sphinx -W docs docs/_build``)."""

from __future__ import annotations

import inspect
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

project = "fjrm-cg"
author = "the fjrm-cg team"
extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_generated"]
root_doc = "index"
html_theme = "alabaster"
myst_heading_anchors = 3
numpydoc_show_class_members = False      # the API page lists members itself
numpydoc_class_members_toctree = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"               # the numpydoc sections give the types


#: An equation number: "(49)", not the argument of "p(0)".
_EQ = re.compile(r"(?<![\w])\((\d{1,2})\)")


def _equation_table() -> str:
    """Every public function of ``symbolic`` whose docstring names paper equations, with them."""
    import symbolic
    import symbolic.blocks as blocks
    rows = []
    for mod in (blocks, symbolic):
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name, None)
            if not (inspect.isfunction(obj) and obj.__doc__):
                continue
            first = obj.__doc__.strip().split("\n\n", 1)[0].replace("\n", " ")
            eqs = sorted({int(m) for m in _EQ.findall(first)} - {0})
            if eqs and obj.__module__.startswith("symbolic"):
                # the name the API page documents it under: the package's, else the module's
                target = f"symbolic.{name}" if name in symbolic.__all__ else f"{obj.__module__}.{obj.__qualname__}"
                rows.append((eqs, target, first.replace("|", "\\|")))
    rows.sort()
    seen, lines = set(), ["| equations | function | what it computes |", "| --- | --- | --- |"]
    for eqs, target, doc in rows:
        if target in seen:
            continue
        seen.add(target)
        lines.append(f"| {', '.join(f'({e})' for e in eqs)} | {{py:func}}`{target}` | {doc} |")
    return "\n".join(lines) + "\n"


def _generate(app) -> None:
    out = Path(app.srcdir) / "_generated"
    out.mkdir(exist_ok=True)
    text = _equation_table()
    path = out / "equations.md"
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)


def setup(app):
    app.connect("builder-inited", _generate)
