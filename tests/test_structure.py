"""The import graph of docs/layout.md "Layout", enforced.

Between packages, imports point down only, never up.  Inside each package (symbolic, codegen,
verification, fjrm_cg), docs/layout.md's table lists the files in import order, read top-down:
a module imports only modules of its package in rows ABOVE its own, so the first rows import
nothing of the package.  A row naming several files is one position (its files do not import
each other); a row naming a folder (``fjrm_cg/cli/``) is one position for its subpackage, whose
modules may import each other; ``__init__.py`` is exempt (it re-exports).  Every import counts:
relative ones (``from .x import y``, ``from . import x``), those under ``if TYPE_CHECKING`` and
those inside functions (the whole AST is walked), which are allowed only for a package from
outside ours, with a comment saying why (an optional dependency or a deliberately lazy heavy one).
"""

from __future__ import annotations

import ast
import functools
import re
import subprocess
import sys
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
        for path in sorted((REPO / layer).rglob("*.py")):
            if "__pycache__" not in path.parts:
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


# ---- inside each package: no circle, no import back up the file order of docs/layout.md ----------

PACKAGES = ("symbolic", "codegen", "verification", "fjrm_cg")
LAYOUT = REPO / "docs" / "layout.md"


def _package_modules(package: str) -> dict[str, Path]:
    """Dotted name -> path of every module of ``package`` (subpackages included)."""
    out = {}
    for path in sorted((REPO / package).rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        parts = path.relative_to(REPO).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _resolve(dotted: str, modules: dict[str, Path]) -> str | None:
    """The module ``dotted`` names, or for a name inside a module (a class, a function) that module."""
    while dotted and dotted not in modules:
        dotted = dotted.rpartition(".")[0]
    return dotted or None


def _inside_function(tree: ast.AST) -> set[int]:
    """ids of the import nodes nested in a function or lambda."""
    out: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            out |= {id(n) for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))}
    return out


def _targets(node: ast.Import | ast.ImportFrom, name: str, is_package: bool) -> list[str]:
    """The absolute dotted names an import statement of module ``name`` loads."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:
        base = name if is_package else name.rpartition(".")[0]
        for _ in range(node.level - 1):
            base = base.rpartition(".")[0]
        base = f"{base}.{node.module}" if node.module else base
    else:
        base = node.module or ""
    return [f"{base}.{a.name}" for a in node.names]      # a submodule, or a name in ``base``


def _edges(package: str) -> list[tuple[str, str, int, bool]]:
    """(importer, imported, line, inside a function) for every import between modules of ``package``.

    Importing ``a.b.c`` also runs the ``__init__`` of every package on the way that does not
    hold the importer (``a.b``), so that is an edge too.
    """
    modules = _package_modules(package)
    out = []
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        nested = _inside_function(tree)
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for dotted in _targets(node, name, path.name == "__init__.py"):
                target = _resolve(dotted, modules) if dotted.split(".")[0] == package else None
                if target is None:
                    continue
                parts = target.split(".")
                run = [".".join(parts[:k]) for k in range(2, len(parts))] + [target]
                for via in run:
                    if via != name and not name.startswith(via + "."):
                        out.append((name, via, node.lineno, id(node) in nested))
    return sorted(set(out))


def _layout_rows() -> list[list[str]]:
    """The paths each row of docs/layout.md's table names (``pkg/x.py``, or ``pkg/sub/`` for a folder),
    in the table's order; a row's later names are beside its first (``c_source.py``)."""
    rows = []
    for line in LAYOUT.read_text().splitlines():
        if not line.startswith("| `"):
            continue
        names = re.findall(r"`([^`]+)`", line.split("|")[1])
        folder = names[0].rpartition("/")[0] if not names[0].endswith("/") else names[0].rstrip("/").rpartition("/")[0]
        rows.append([names[0]] + [f"{folder}/{n}" for n in names[1:]])
    return rows


def _positions(package: str) -> dict[str, tuple[int, str | None]]:
    """Module -> (its row in docs/layout.md, the folder the row names or None), for the modules of
    ``package`` the table lists (the first row that names one wins)."""
    modules = _package_modules(package)
    out: dict[str, tuple[int, str | None]] = {}
    for k, row in enumerate(_layout_rows()):
        for entry in row:
            if entry.endswith("/"):
                prefix = entry.rstrip("/").replace("/", ".")
                hits = [m for m in modules if m == prefix or m.startswith(prefix + ".")]
                for m in hits:
                    out.setdefault(m, (k, prefix))
            elif entry.endswith(".py"):
                dotted = entry[:-3].replace("/", ".")
                if dotted in modules:
                    out.setdefault(dotted, (k, None))
    return out


def _short(package: str, module: str) -> str:
    return module[len(package) + 1:] if module != package else "__init__"


def _circles(package: str) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), and self-imports."""
    graph: dict[str, set[str]] = {}
    for a, b, _, _ in _edges(package):
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph[v]:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


#: fjrm_cg's rooms, in order (docs/layout.md "Layout"): a module imports only its own room and
#: those before it; the top-level modules (errors.py, controllers.py) are the floor beneath them all.
FJRM_ROOMS = ("run", "io", "report", "studies", "cli")


def _room(module: str) -> int:
    """The position of ``module``'s room (-1: the floor, a top-level module of fjrm_cg)."""
    parts = module.split(".")
    return FJRM_ROOMS.index(parts[1]) if len(parts) >= 2 and parts[1] in FJRM_ROOMS else -1


def _room_violations(edges) -> list[str]:
    """The imports of ``edges`` (importer, imported, line, nested) that climb to a later room."""
    return [f"{a} ({FJRM_ROOMS[_room(a)] if _room(a) >= 0 else 'floor'}) -> {b} ({FJRM_ROOMS[_room(b)]}), line {line}"
            for a, b, line, _ in edges if _room(b) > _room(a) and b != "fjrm_cg"]


def test_every_package_is_installed():
    """Each folder with an ``__init__.py`` of our packages is in pyproject.toml's package list: a
    room left out passed every test run from the checkout, while the installed ``fjrm-cg`` could
    not import it (CI's `fjrm-cg codegen --check` caught it)."""
    import tomllib
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(REPO).parts) for layer in PACKAGES for p in (REPO / layer).rglob("__init__.py")
             if "__pycache__" not in p.parts}
    assert found == listed, (sorted(found - listed), sorted(listed - found))


def test_fjrm_cg_sub_packages_import_down_only():
    """issue 31 item 1: the application's rooms import down only, as the packages do."""
    assert set(FJRM_ROOMS) == {p.name for p in (REPO / "fjrm_cg").iterdir() if (p / "__init__.py").is_file()}
    assert not _room_violations(_edges("fjrm_cg")), _room_violations(_edges("fjrm_cg"))


@pytest.mark.parametrize("importer, source", [
    ("fjrm_cg.run.loop", "from ..studies.tune import tune\n"),             # a room below importing a later one
    ("fjrm_cg.io.outputs", "def f():\n    from ..report.figures import plot_paper_figures\n"),  # inside a function too
    ("fjrm_cg.errors", "from .run.metrics import Metrics\n"),              # the floor importing a room
])
def test_the_room_check_fails_on_a_planted_upward_import(importer, source):
    """The check above is not vacuous: an import planted against the rooms' order is caught."""
    modules = _package_modules("fjrm_cg")
    tree = ast.parse(source)
    nested = _inside_function(tree)
    edges = [(importer, _resolve(d, modules), node.lineno, id(node) in nested)
             for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
             for d in _targets(node, importer, False)]
    assert all(b is not None for _, b, _, _ in edges)
    assert len(_room_violations(edges)) == 1, edges


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_circle_inside_a_package(package):
    problems = []
    for component in _circles(package):
        inside = [f"{_short(package, a)} -> {_short(package, b)} (line {line})"
                  for a, b, line, _ in _edges(package) if a in component and b in component]
        problems.append(f"{len(component)} modules: " + "; ".join(inside))
    assert not problems, f"{package}: import circles: " + " | ".join(problems)


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_runs_back_up_the_file_order(package):
    """A module imports only modules in rows above its own (docs/layout.md's table)."""
    pos = _positions(package)
    modules = _package_modules(package)
    back = []
    for a, b, line, _ in _edges(package):
        if modules[a].name == "__init__.py" or a not in pos or b not in pos:
            continue
        (row_a, folder_a), (row_b, folder_b) = pos[a], pos[b]
        if folder_a is not None and folder_a == folder_b:
            continue                    # inside one subpackage row
        if row_b >= row_a:
            back.append(f"{_short(package, a)} (row {row_a + 1}) -> {_short(package, b)} (row {row_b + 1}), line {line}")
    assert not back, f"{package}: imports at or below the importer's row in docs/layout.md: " + "; ".join(back)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_module_has_its_row_in_layout(package):
    """Each module of the package (``__init__.py`` aside) is named in docs/layout.md's table, and
    each file the table names exists."""
    pos = _positions(package)
    modules = _package_modules(package)
    missing = [str(path.relative_to(REPO)) for name, path in modules.items()
               if path.name != "__init__.py" and name not in pos]
    assert not missing, f"docs/layout.md's table does not name: {missing}"
    stale = [entry for row in _layout_rows() for entry in row
             if entry.startswith(package + "/") and not (REPO / entry).exists()]
    assert not stale, f"docs/layout.md's table names files that do not exist: {stale}"


def _commented(lines: list[str], line: int) -> bool:
    """A comment on the import's line or on the line above it."""
    return "#" in lines[line - 1] or lines[line - 2].strip().startswith("#")


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_inside_functions_are_commented_lazy_imports(package):
    """An import inside a function hides an edge: allowed only for a package not of ours and not
    of the standard library (an optional dependency or a lazy heavy one), with a comment why."""
    bad = []
    for path in _package_modules(package).values():
        text = path.read_text()
        lines = text.splitlines()
        tree = ast.parse(text, str(path))
        nested = _inside_function(tree)
        for node in ast.walk(tree):
            if id(node) not in nested:
                continue
            top = "." if getattr(node, "level", 0) else (
                node.names[0].name if isinstance(node, ast.Import) else node.module).split(".")[0]
            where = f"{path.relative_to(REPO)}:{node.lineno}"
            if top == "." or top in OURS:
                bad.append(f"{where} imports {top if top != '.' else 'its own package'} inside a function")
            elif top in sys.stdlib_module_names:
                bad.append(f"{where} imports the standard library's {top} inside a function")
            elif not _commented(lines, node.lineno):
                bad.append(f"{where} imports {top} inside a function with no comment saying why")
    assert not bad, "; ".join(bad)


def test_the_command_line_imports_no_heavy_package():
    """``import fjrm_cg.cli`` (what ``fjrm-cg --help`` costs) pulls in neither python-control,
    scipy nor matplotlib: only the commands that use them import them."""
    code = ("import fjrm_cg.cli, sys; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in {'control','scipy','matplotlib'}))")
    run = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]", run.stdout.strip()[:400]


# --- The walk of a controller (docs/layout.md "The walk of a controller", issue 31 item 2) ---

#: The packages the walk's stages are made of: the generator, builders and loaders (codegen)
#: and the comparisons (verification).  symbolic's records and builders are the values handed
#: down (the scenario, the controller): reading them is no stage of the walk.
WALK_MACHINERY = ("codegen", "verification")
_BELOW_THE_APPLICATION = ("symbolic", "codegen", "verification")
#: The walk climbs back up at most this often (issue 31 item 2).
WALK_MAX_CLIMBS = 2


@functools.lru_cache(maxsize=None)
def _walk_floor(filename: str) -> str | None:
    """The floor of a code object's file: a package below the application, ``fjrm_cg`` (its
    floor modules) or ``fjrm_cg.<room>``; None outside our packages (casadi, the stdlib).
    Cached: the emulator's hooks are called once per instruction."""
    try:
        parts = Path(filename).resolve().relative_to(REPO).parts
    except ValueError:
        return None
    if parts[0] in _BELOW_THE_APPLICATION:
        return parts[0]
    if parts[0] != "fjrm_cg":
        return None
    return f"fjrm_cg.{parts[1]}" if len(parts) > 2 and parts[1] in FJRM_ROOMS else "fjrm_cg"


def _walk_rank(floor: str) -> int:
    return -1 if floor in _BELOW_THE_APPLICATION else 1 + _room(floor)


class _WalkTrace:
    """A ``sys.setprofile`` hook that keeps, in time order, the application floor of each call
    into :data:`WALK_MACHINERY` (one entry per run of calls from one floor) and every call from
    below the application into it (a callback).  Module bodies (imports) are not the walk."""

    def __init__(self):
        self.events: list[tuple[str, str, str]] = []        # (kind, floor, where)

    def start(self, label: str) -> None:
        self.events.append(("start", "", label))

    def __call__(self, frame, event, arg) -> None:
        if event != "call" or frame.f_code.co_name == "<module>":
            return
        callee = _walk_floor(frame.f_code.co_filename)
        if callee is None:
            return
        back = frame.f_back
        while back is not None and _walk_floor(back.f_code.co_filename) is None:
            back = back.f_back                  # through casadi, numpy, the stdlib to our caller
        if back is None:
            return
        caller = _walk_floor(back.f_code.co_filename)
        where = (f"{Path(back.f_code.co_filename).name}:{back.f_code.co_name} -> "
                 f"{Path(frame.f_code.co_filename).name}:{frame.f_code.co_name}")
        if caller in _BELOW_THE_APPLICATION:
            if callee not in _BELOW_THE_APPLICATION:
                self.events.append(("callback", caller, where))
        elif callee in WALK_MACHINERY and (not self.events or self.events[-1][:2] != ("call", caller)):
            self.events.append(("call", caller, where))

    def climbs(self) -> list[str]:
        """Each callback, and each time the floor calling the machinery is higher than the one
        before it within one command (a command starts at the top)."""
        out, previous = [], None
        for kind, floor, where in self.events:
            if kind == "start":
                previous = None
            elif kind == "callback":
                out.append(f"callback from {floor}: {where}")
            else:
                if previous is not None and _walk_rank(floor) > _walk_rank(previous):
                    out.append(f"back up from {previous} to {floor}: {where}")
                previous = floor
        return out


def _traced_walk(commands) -> _WalkTrace:
    """Run ``fjrm-cg`` ``commands`` (argv lists) in this process under a :class:`_WalkTrace`."""
    from fjrm_cg.cli import main
    trace = _WalkTrace()
    previous = sys.getprofile()
    for argv in commands:
        trace.start(argv[0])
        sys.setprofile(trace)
        try:
            status = main(argv)
        finally:
            sys.setprofile(previous)
        assert status == 0, (argv, status)
    return trace


def test_the_walk_climbs_back_up_on_a_planted_callback_and_a_command_that_orchestrates():
    """The trace is not vacuous: code planted on the floors (files named as ours) that calls
    back from codegen, and a command that calls codegen itself after its study did, are two
    climbs."""
    def planted(floor: str, source: str, names: dict) -> dict:
        scope = dict(names)
        exec(compile(source, str(REPO / floor / "planted_walk.py"), "exec"), scope)
        return scope
    lower = planted("codegen", "def generate(then):\n    return then()\n\ndef read():\n    return 1\n", {})
    study = planted("fjrm_cg/studies", "def measure():\n    return 2\n\ndef write():\n    return generate(measure)\n",
                    {"generate": lower["generate"]})
    command = planted("fjrm_cg/cli", "def run():\n    return write() + read()\n",
                      {"write": study["write"], "read": lower["read"]})
    trace = _WalkTrace()
    trace.start("planted")
    previous = sys.getprofile()
    sys.setprofile(trace)
    try:
        assert command["run"]() == 3
    finally:
        sys.setprofile(previous)
    climbs = trace.climbs()
    assert len(climbs) == 2, climbs
    assert climbs[0].startswith("callback from codegen") and climbs[1].startswith("back up from fjrm_cg.studies "
                                                                                   "to fjrm_cg.cli"), climbs


def test_generating_and_checking_a_module_never_climbs_back_up(tmp_path):
    """The fast representative of the walk below: ``codegen`` then ``codegen --check``, with
    the study (fjrm_cg/studies/codegen_study.py) the one floor that calls the generator."""
    out = str(tmp_path / "module")
    trace = _traced_walk([["codegen", "--out", out], ["codegen", "--check", "--out", out]])
    assert trace.climbs() == []


@pytest.mark.slow
def test_the_walk_of_a_controller_climbs_back_up_at_most_twice(tmp_path):
    """issue 31 item 2: generate (cross-compiled for the aarch64 target, its cost per step
    emulated), build and check (``crosscheck --module``, a fresh compile cache: every build
    runs), then the byte check, climb back up at most :data:`WALK_MAX_CLIMBS` times
    (docs/layout.md "The walk of a controller" names the one that is left)."""
    out = str(tmp_path / "module")
    trace = _traced_walk([
        ["codegen", "--out", out, "--targets", "aarch64-linux-musl"],
        ["crosscheck", "--module", out, "--out", str(tmp_path / "cc"), "--T", "0.05", "--count", "20",
         "--cache", str(tmp_path / "cache"), "--quiet"],
        ["codegen", "--check", "--out", out]])
    climbs = trace.climbs()
    assert len(climbs) <= WALK_MAX_CLIMBS, climbs
