"""The README's Python example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)
    assert len(blocks) == 1
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102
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


def test_readme_parameter_table_is_the_declarations():
    """The README's table of scenario keys is `fjrm-cg scenario --parameters`, derived from
    the parameter declarations; a new or changed field must be copied in."""
    from fjrm_cg.scenario_file import scenario_parameter_table
    text = README.read_text()
    block = text.split("<!-- parameters:start -->\n", 1)[1].split("<!-- parameters:end -->", 1)[0]
    assert block.strip() == scenario_parameter_table().strip()
