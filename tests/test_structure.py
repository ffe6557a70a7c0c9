"""The import graph of docs/layout.md "Layout", enforced: imports point down only, never up."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OURS = ("symbolic", "codegen", "verification", "fjrm_cg", "benchmarks")

#: What each layer may import of ours (itself always).  docs/layout.md "Layout" shows the same graph.
ALLOWED = {
    "symbolic": set(),
    "codegen": set(),
    "verification": {"symbolic"},
    "fjrm_cg": {"symbolic", "codegen", "verification"},
    "benchmarks": {"symbolic", "codegen", "verification", "fjrm_cg"},
}


def _imports(path: Path) -> set[str]:
    """Top-level names of our packages that ``path`` imports (absolute imports only: a
    relative import stays inside its own package)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out & set(OURS)


def _modules():
    for layer in ALLOWED:
        for path in sorted((REPO / layer).glob("*.py")):
            yield layer, path


@pytest.mark.parametrize("layer, path", list(_modules()), ids=lambda v: str(v.relative_to(REPO)) if isinstance(v, Path) else v)
def test_imports_point_down_only(layer, path):
    upward = _imports(path) - ALLOWED[layer] - {layer}
    assert not upward, f"{path.relative_to(REPO)} imports {sorted(upward)}, above or beside its layer {layer}"


def test_the_graph_is_what_the_code_does():
    """Every allowed edge but the benchmarks' is used: the README graph is not wider than the code."""
    used = {layer: set() for layer in ALLOWED}
    for layer, path in _modules():
        used[layer] |= _imports(path) - {layer}
    for layer in ("verification", "fjrm_cg"):
        assert used[layer] == ALLOWED[layer], (layer, used[layer])


def test_readme_layout_table_names_every_module():
    """Every module of the packages appears in docs/layout.md "Layout" (by path or in a shared row)."""
    text = (REPO / "README.md").read_text()
    layout = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    missing = []
    for layer in ("symbolic", "codegen", "verification", "fjrm_cg"):
        for path in sorted((REPO / layer).glob("*.py")):
            if path.name == "__init__.py":
                continue
            if f"`{layer}/{path.name}`" not in layout and f"`{path.name}`" not in layout:
                missing.append(f"{layer}/{path.name}")
    assert not missing, f"README Layout does not name: {missing}"
