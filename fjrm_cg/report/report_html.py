"""``report.html`` of ``fjrm-cg reproduce``: one self-contained page (figures embedded, no
network) with the findings, the comparison and claims tables with their verdicts, the C
cross-check, the timings and how the run was produced."""

from __future__ import annotations

import html
import json
from importlib import metadata
from pathlib import Path
from typing import Sequence

from ..io.outputs import write_text_atomic
from .render_html import STYLE, figure_html, table_html

__all__ = ["write_report_html", "markdown_tables"]

def markdown_tables(text: str) -> list[list[list[str]]]:
    """The pipe tables of a Markdown text (ours: one row a line), each a list of rows of cells,
    the header first and the separator dropped."""
    tables, current = [], []
    for line in text.splitlines():
        if line.startswith("|") and line.rstrip().endswith("|"):
            cells = [c.strip() for c in line.strip()[1:-1].split(" | ")]
            if all(set(c) <= {"-", " "} for c in cells):
                continue
            current.append(cells)
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    return tables


def write_report_html(out: Path, *, figures: Sequence[str], arguments: Sequence[str] | None = None) -> Path:
    """Write ``out/report.html`` from the files of a reproduce run in ``out``."""
    out = Path(out)
    try:
        version = metadata.version("fjrm-cg")
    except metadata.PackageNotFoundError:
        version = "unknown"
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             "<title>fjrm-cg reproduce: DNISMCO and five baselines, Section 4</title>",
             f"<style>{STYLE}</style></head><body>",
             "<h1>fjrm-cg reproduce: DNISMCO against five baselines (Section 4)</h1>"]
    claims = markdown_tables((out / "claims.md").read_text()) if (out / "claims.md").is_file() else []
    if claims:
        verdicts = [r[-1] for r in claims[0][1:]]
        supported = sum(v == "supported" for v in verdicts)
        refuted = sum("not supported" in v for v in verdicts)
        parts += ["<h2>Findings</h2>",
                  f"<p>Of the paper's {len(verdicts)} claims checked, {supported} are supported by these runs, "
                  f"{refuted} are <strong>not supported</strong> and {len(verdicts) - supported - refuted} are not "
                  "measurable (the claims table below gives the metric and the measured values of each).</p>",
                  "<h2>Claims</h2>", table_html(claims[0])]
    comparison = markdown_tables((out / "comparison.md").read_text()) if (out / "comparison.md").is_file() else []
    if comparison:
        parts += ["<h2>Comparison</h2>", table_html(comparison[0])]
    xc_path = out / "crosscheck.json"
    if xc_path.is_file():
        xc = json.loads(xc_path.read_text())
        rows = [["check", "max abs", "max rel", "max ulp", "tolerance", "passed"]]
        rows += [[c["name"], f"{c['max_abs']:.3e}", f"{c['max_rel']:.3e}",
                  "-" if c["max_ulp"] is None else f"{c['max_ulp']:g}", f"{c['tolerance']:g}",
                  "yes" if c["passed"] else "NO"] for c in xc["checks"]]
        differs = xc.get("committed_differs")
        committed = ("was not compared (no committed module where the run was made)" if differs is None
                     else "matches the fresh generation" if not differs
                     else "DIFFERS in " + ", ".join(differs))
        parts += ["<h2>Generated C against CasADi</h2>",
                  f"<p>Cross-check {'passed' if xc['passed'] else '<strong>FAILED</strong>'}; the committed module "
                  f"{html.escape(committed)}.</p>", table_html(rows)]
    else:
        parts += ["<h2>Generated C against CasADi</h2>", "<p>Not run (<code>--no-crosscheck</code>).</p>"]
    parts.append("<h2>Figures</h2>")
    parts += [figure_html(out / name) for name in figures]
    timing_path = out / "timing.json"
    if timing_path.is_file():
        t = json.loads(timing_path.read_text())
        rows = [["stage", "wall [s]"], ["total", f"{t['total_s']:.1f}"], ["simulations", f"{t['simulations_s']:.1f}"],
                ["figures", f"{t['figures_s']:.1f}"]]
        if t.get("crosscheck_s") is not None:
            rows.append(["C cross-check (in parallel)", f"{t['crosscheck_s']:.1f}"])
        parts += ["<h2>Timings</h2>", table_html(rows)]
    command = "fjrm-cg " + " ".join(arguments) if arguments else "fjrm-cg reproduce"
    parts += ["<h2>How this was produced</h2>",
              f"<p><code>{html.escape(command)}</code>; fjrm-cg {html.escape(version)}; the paper's Section 4 "
              "scenario (<code>fjrm-cg scenario --show section4</code>); every file of the run is listed with "
              "its SHA-256 in <code>run.json</code>.</p>", "</body></html>"]
    return write_text_atomic(out / "report.html", "\n".join(parts) + "\n")
