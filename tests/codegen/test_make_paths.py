"""make never expands a path (issue 24 item 6): `--out` with spaces or `$(shell ...)` through
crosscheck (which runs the generated Makefile) and codegen + make."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from fjrm_cg.cli import EXIT_OK, main

MARKER = Path("/tmp/pwned-xyz")
NAMES = ["dir with space", "$(shell touch /tmp/pwned-xyz)"]


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_crosscheck_out_with_spaces_or_make_syntax(name, tmp_path, cache_dir, capsys):
    MARKER.unlink(missing_ok=True)
    out = tmp_path / name / "cc"
    assert main(["crosscheck", "--T", "0.01", "--count", "10", "--quiet", "--cache", str(cache_dir),
                 "--out", str(out)]) == EXIT_OK, capsys.readouterr().err
    assert (out / "crosscheck.json").is_file()
    assert not MARKER.exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_codegen_out_with_spaces_or_make_syntax_builds_with_make(name, tmp_path, capsys):
    from codegen.build_module import build_with_make
    MARKER.unlink(missing_ok=True)
    out = tmp_path / name / "module"
    assert main(["codegen", "--out", str(out)]) == EXIT_OK, capsys.readouterr().err
    subprocess.run(["make"], cwd=out, check=True, capture_output=True)     # the user's own make, BUILD=.
    build = build_with_make(out, tmp_path / name / "build")
    assert list(build.glob("lib*.a"))
    assert not MARKER.exists()
