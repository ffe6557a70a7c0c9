"""Fault injection on the compile cache (docs/reliability.md "Faults tried", issue 24 item 1): the cache loads
only what this user built.  A planted library never runs its constructor, an unsafe folder is never loaded from,
a FIFO is never opened, another expression's library is never handed out, and a root-built shared cache is used
read-only (docs/study.md)."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import pytest

from codegen import compile_and_load, pipeline
from fjrm_cg.cli import EXIT_OK, main

SHORT = ["--T", "0.05", "--no-figures", "--quiet"]       # --quiet: the tests count stderr lines

EVIL_C = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen(MARKER, "w");
    if (f) { fputs("constructor ran\n", f); fclose(f); }
}
int fjrm_sim_chunk(void) { return 0; }
"""


def _evil_library(tmp_path: Path, marker: Path) -> bytes:
    src, lib = tmp_path / "evil.c", tmp_path / "evil.so"
    src.write_text(EVIL_C)
    subprocess.run(["gcc", "-shared", "-fPIC", f'-DMARKER="{marker}"', str(src), "-o", str(lib)], check=True)
    return lib.read_bytes()


def _entry(lib: Path) -> Path:
    return lib.parent / pipeline.INDEX_DIR / f"{lib.stem}.json"


def _plant(lib: Path, data: bytes) -> None:
    """The attacker's best move: the library, a matching ``.sha256`` beside it, and the index entry's digest
    when the index can be written by someone other than its owner."""
    import hashlib
    digest = hashlib.sha256(data).hexdigest()
    lib.write_bytes(data)
    lib.with_name(lib.name + ".sha256").write_text(digest + "\n")
    entry = _entry(lib)
    if os.stat(entry.parent).st_mode & 0o002 or os.stat(entry).st_mode & 0o002:
        record = json.loads(entry.read_text())
        record["sha256"] = digest
        entry.write_text(json.dumps(record))


@pytest.fixture(autouse=True)
def _fresh_private_cache(monkeypatch):
    """Each test starts without a private cache, so a fallback's warning is not hidden by an earlier test's build."""
    monkeypatch.setattr(pipeline, "_private_cache", None)


def _tiny(scale: float = 2.0) -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function("tiny_f", [x], [scale * x])


@pytest.mark.slow
@pytest.mark.parametrize("folder", ["protected", "world-writable"])
def test_a_planted_library_never_runs(folder, tmp_path, capsys):
    cache, out, marker = tmp_path / "cache", tmp_path / "A", tmp_path / "MARKER"
    assert main(["simulate", *SHORT, "--cache", str(cache), "--out", str(out)]) == EXIT_OK
    (lib,) = cache.glob("fjrm_sim_dnismco_*.so")
    if folder == "world-writable":           # the setup of the report: a shared, world-writable cache
        for d in (cache, cache / pipeline.INDEX_DIR):
            os.chmod(d, 0o777)
        os.chmod(_entry(lib), 0o666)
    _plant(lib, _evil_library(tmp_path, marker))
    capsys.readouterr()
    assert main(["simulate", *SHORT, "--cache", str(cache), "--out", str(out)]) == EXIT_OK
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    if folder == "protected":
        assert "is damaged" in err and "rebuilding" in err, err
    else:
        assert "not safe to load from" in err and "mode 777" in err and "private temporary cache" in err, err
    assert not marker.exists()


@pytest.mark.slow
def test_another_controllers_library_is_never_loaded(tmp_path, capsys):
    """Copied under this key with its own matching digest and its own index entry: it was reported as
    "run diverged at t = 0"."""
    cache = tmp_path / "cache"
    assert main(["simulate", *SHORT, "--cache", str(cache), "--out", str(tmp_path / "A")]) == EXIT_OK
    assert main(["simulate", *SHORT, "--controller", "dsc", "--cache", str(cache), "--out", str(tmp_path / "B")]) == EXIT_OK
    (ours,) = cache.glob("fjrm_sim_dnismco_*.so")
    (theirs,) = cache.glob("fjrm_sim_dsc_*.so")
    good = ours.read_bytes()
    shutil.copyfile(theirs, ours)
    shutil.copyfile(_entry(theirs), _entry(ours))
    capsys.readouterr()
    assert main(["simulate", *SHORT, "--cache", str(cache), "--out", str(tmp_path / "A")]) == EXIT_OK
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "built for another expression" in err and "rebuilding" in err, err
    assert ours.read_bytes() == good


@pytest.mark.parametrize("mode", [0o775, 0o757, 0o777])
def test_a_group_or_world_writable_cache_is_never_loaded_from(mode, tmp_path, caplog):
    cache = tmp_path / "cache"
    lib, _ = compile_and_load([_tiny()], cache, "tiny")
    os.chmod(cache, mode)
    with caplog.at_level(logging.WARNING, logger="fjrm_cg.cache"):
        again, loaded = compile_and_load([_tiny()], cache, "tiny")
    assert again.parent != cache and float(loaded["tiny_f"](3)) == 6.0
    (rec,) = caplog.records
    assert "not safe to load from" in rec.getMessage() and "private temporary cache" in rec.getMessage()


def test_a_cache_below_a_folder_others_can_write_is_never_loaded_from(tmp_path, caplog):
    parent = tmp_path / "open"
    parent.mkdir()
    os.chmod(parent, 0o777)                  # not sticky: another user could swap the cache folder
    with caplog.at_level(logging.WARNING, logger="fjrm_cg.cache"):
        lib, _ = compile_and_load([_tiny()], parent / "cache", "tiny")
    assert lib.parent != parent / "cache"
    (rec,) = caplog.records
    assert f"its parent {parent}" in rec.getMessage()


FIFO_SCRIPT = """
import logging, sys
logging.basicConfig(format="%(message)s")
import casadi as ca
from codegen import compile_and_load
x = ca.SX.sym("x")
lib, f = compile_and_load([ca.Function("tiny_f", [x], [2 * x])], sys.argv[1], "tiny")
assert float(f["tiny_f"](3)) == 6.0
print(lib)
"""


@pytest.mark.parametrize("where", ["library", "index entry", "sha256"])
def test_a_fifo_in_the_cache_is_never_opened(where, tmp_path):
    """A FIFO in place of a library, its index entry or an old ``.sha256`` hung the run forever: it is refused
    (lstat) without being opened.  In a subprocess, so that a regression fails at the timeout instead of hanging
    the suite (a hang is forever: the timeout does not measure speed)."""
    cache = tmp_path / "cache"
    lib, _ = compile_and_load([_tiny()], cache, "tiny")
    target = {"library": lib, "index entry": _entry(lib), "sha256": lib.with_name(lib.name + ".sha256")}[where]
    target.unlink(missing_ok=True)
    os.mkfifo(target)
    proc = subprocess.run([sys.executable, "-c", FIFO_SCRIPT, str(cache)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(lib)
    if where == "sha256":            # the cache no longer reads files beside the library
        assert proc.stderr == ""
    else:
        assert proc.stderr.count("\n") == 1 and "not a regular file" in proc.stderr and "rebuilding" in proc.stderr
        assert target.is_file()      # replaced by the rebuild


def test_a_symlinked_library_is_never_loaded(tmp_path, caplog):
    cache = tmp_path / "cache"
    lib, _ = compile_and_load([_tiny()], cache, "tiny")
    elsewhere = tmp_path / "elsewhere.so"
    shutil.copyfile(lib, elsewhere)
    lib.unlink()
    lib.symlink_to(elsewhere)
    with caplog.at_level(logging.WARNING, logger="fjrm_cg.cache"):
        again, _ = compile_and_load([_tiny()], cache, "tiny")
    assert again == lib and not lib.is_symlink()
    (rec,) = caplog.records
    assert "not a regular file" in rec.getMessage()


def test_a_library_without_an_index_entry_is_rebuilt(tmp_path, caplog):
    cache = tmp_path / "cache"
    lib, _ = compile_and_load([_tiny()], cache, "tiny")
    _entry(lib).unlink()
    with caplog.at_level(logging.WARNING, logger="fjrm_cg.cache"):
        compile_and_load([_tiny()], cache, "tiny")
    (rec,) = caplog.records
    assert "has no index entry" in rec.getMessage() and "rebuilding" in rec.getMessage()
    assert json.loads(_entry(lib).read_text())["sha256"] == pipeline._sha256(lib, os.geteuid())


@pytest.fixture
def shared(tmp_path, monkeypatch):
    """A cache built by root (this process, or a folder chowned to root), then used by uid 4242."""
    if os.geteuid() != 0:
        pytest.skip("building a root-owned shared cache needs root")
    cache = tmp_path / "shared"
    lib, _ = compile_and_load([_tiny()], cache, "tiny")
    monkeypatch.setattr(pipeline, "_euid", lambda: 4242)
    return cache, lib


def test_a_root_built_shared_cache_is_used_read_only(shared, caplog):
    cache, lib = shared
    with caplog.at_level(logging.WARNING, logger="fjrm_cg.cache"):
        hit, loaded = compile_and_load([_tiny()], cache, "tiny")
        assert hit == lib and float(loaded["tiny_f"](3)) == 6.0 and not caplog.records
        before = sorted(p.name for p in cache.rglob("*"))
        miss, loaded = compile_and_load([_tiny(3.0)], cache, "tiny")      # not in it: built privately
    assert miss.parent != cache and float(loaded["tiny_f"](1)) == 3.0
    assert sorted(p.name for p in cache.rglob("*")) == before             # never written
    (rec,) = caplog.records
    assert "read-only" in rec.getMessage() and "is not in it" in rec.getMessage()


@pytest.mark.parametrize("fault", ["owned by another user", "library writable by group",
                                   "index entry owned by another user"])
def test_a_shared_cache_is_trusted_only_if_only_root_can_change_it(fault, shared, caplog):
    cache, lib = shared
    if fault == "owned by another user":
        os.chown(cache, 4343, -1)
    elif fault == "library writable by group":
        os.chmod(lib, 0o775)
    else:
        os.chown(_entry(lib), 4343, -1)
    with caplog.at_level(logging.WARNING, logger="fjrm_cg.cache"):
        got, loaded = compile_and_load([_tiny()], cache, "tiny")
    assert got.parent != cache and float(loaded["tiny_f"](3)) == 6.0
    (rec,) = caplog.records
    assert ("neither you nor root" if fault == "owned by another user" else "private temporary cache") in rec.getMessage()
