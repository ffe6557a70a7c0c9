"""The README opens with the two commands and stays an overview; the manual's Python example
runs as written and its parameter table is the declarations."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
DOCS = README.parent / "docs"
#: The README keeps the commands, the findings, the layout and links (issue 15).
README_MAX_CHARS = 12_000


@pytest.mark.slow
def test_manual_python_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", (DOCS / "getting-started.md").read_text(), flags=re.DOTALL)
    assert len(blocks) == 1
    namespace: dict = {}
    exec(compile(blocks[0], "docs/getting-started.md", "exec"), namespace)  # noqa: S102
    out = capsys.readouterr().out
    assert "tail max |e| [rad]:" in out and "C torque:" in out
    assert namespace["tau"].shape == (2,)
    assert (namespace["tau"] == namespace["tau_ref"]).all()
    assert namespace["result"].metrics.constraint_held


def test_readme_opens_with_the_two_commands():
    text = README.read_text().split("\n")
    blocks = [i for i, line in enumerate(text[:12]) if line == "```bash"]
    assert [text[i + 1] for i in blocks] == ["pip install . && fjrm-cg reproduce --out out/reproduce",
                                            "pip install '.[test]' && python -m pytest"]
    ci = (README.parent / ".ci" / "run").read_text()
    assert "pip install '.[test]' && python -m pytest" in ci


def test_manual_parameter_table_is_the_declarations():
    """The manual's table of scenario keys is `fjrm-cg scenario --parameters`, derived from
    the parameter declarations; a new or changed field must be copied in."""
    from fjrm_cg.io.scenario_file import scenario_parameter_table
    text = (DOCS / "robot.md").read_text()
    block = text.split("<!-- parameters:start -->\n", 1)[1].split("<!-- parameters:end -->", 1)[0]
    assert block.strip() == scenario_parameter_table().strip()


def test_readme_is_an_overview_that_links_every_page():
    text = README.read_text()
    assert len(text) < README_MAX_CHARS, len(text)
    pages = sorted(p.name for p in DOCS.glob("*.md") if p.name != "index.md")
    for page in pages:
        assert f"docs/{page}" in text, f"README does not link docs/{page}"
    index = (DOCS / "index.md").read_text()
    for page in pages:
        assert f"\n{page[:-3]}\n" in index, f"docs/index.md does not list {page}"
