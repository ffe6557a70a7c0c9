"""``fjrm-cg reproduce`` on a short horizon writes all its files."""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor

import pytest

from fjrm_cg.cli import EXIT_OK, main
from fjrm_cg.studies.reproduce import reproduce_specs, run_reproduce


@pytest.mark.slow
def test_reproduce_short_writes_everything(tmp_path, cache_dir, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--T", "0.5", "--cache", str(cache_dir)]) == EXIT_OK
    names = {p.name for p in out.iterdir()}
    assert {f"fig{k:02d}.png" for k in range(3, 13)} <= names
    assert {"comparison.json", "comparison.md", "claims.md", "crosscheck.json", "timing.json"} <= names
    comp = json.loads((out / "comparison.json").read_text())
    assert [r["key"] for r in comp["runs"]] == [s.key for s in reproduce_specs(0.5)]
    assert all(r["metrics"] is not None and r["metrics"]["constraint_held"] for r in comp["runs"])
    claims = (out / "claims.md").read_text()
    for comparison in ("I", "II", "III", "IV", "V", "VI"):
        assert f"\n| {comparison} | " in claims
    xc = json.loads((out / "crosscheck.json").read_text())
    assert xc["passed"] and xc["committed_differs"] == []
    assert (out / "codegen" / "dnismco" / "fjrm_dnismco.h").is_file()
    assert "cross-check passed" in capsys.readouterr().out
    _check_report_html(out)


def _check_report_html(out):
    """report.html parsed by a real HTML parser: every figure embedded, every table row there."""
    from html.parser import HTMLParser

    from fjrm_cg.report.report_html import markdown_tables

    class Page(HTMLParser):
        def __init__(self):
            super().__init__()
            self.images, self.rows, self.tables, self.links = [], 0, 0, []

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if tag == "img":
                self.images.append((a.get("alt"), a.get("src", "")))
            elif tag == "tr":
                self.rows += 1
            elif tag == "table":
                self.tables += 1
            elif tag in ("link", "script") and (a.get("href") or a.get("src")):
                self.links.append(a)

    page = Page()
    page.feed((out / "report.html").read_text())
    figures = sorted(p.name for p in out.glob("fig*.png"))
    assert sorted(alt for alt, _ in page.images) == figures
    assert all(src.startswith("data:image/png;base64,") and len(src) > 10_000 for _, src in page.images)
    assert page.links == []          # self-contained: nothing to fetch
    expected = sum(len(markdown_tables((out / f).read_text())[0]) for f in ("claims.md", "comparison.md"))
    xc = json.loads((out / "crosscheck.json").read_text())
    expected += 1 + len(xc["checks"]) + 4 + (1 if xc else 0)      # cross-check and timing tables, headers
    assert page.rows == expected and page.tables == 4


@pytest.mark.slow
def test_reproduce_accepts_an_executor(tmp_path, cache_dir):
    with ProcessPoolExecutor(max_workers=1) as pool:
        info = run_reproduce(tmp_path / "r", T=0.2, executor=pool, cache_dir=cache_dir, crosscheck=False)
    assert info.failed == () and len(info.figures) == 10
    assert info.timing.workers is None
