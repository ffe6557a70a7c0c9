"""Compiling a generated module: its API and kernels into a shared library, or its own
Makefile."""

from __future__ import annotations

import re
import shutil
import tempfile
from pathlib import Path
from typing import Sequence

from .errors import CodegenError, CompileError
from .pipeline import build, find_compiler, run_guarded
from .spec import MODULE_FLAGS

__all__ = ["build_module", "build_with_make"]

def build_module(src_dir: Path | str, out_file: Path | str, *, prefix: str,
                 flags: Sequence[str] = MODULE_FLAGS, extra_sources: Sequence[str] = (),
                 compiler: str = "gcc") -> Path:
    """Compile the module's API and kernels (and ``extra_sources``, which find its headers: a
    helper written beside the build, :mod:`codegen.replay`) into a shared library."""
    src = Path(src_dir)
    sources = [src / f"{prefix}.c", src / f"{prefix}_kernels.c", *[src / s for s in extra_sources]]
    return build(sources, out_file, flags=flags, compiler=compiler, includes=(src,))


def build_with_make(src_dir: Path | str, build_dir: Path | str, *, make: str = "make") -> Path:
    """Run the generated Makefile with its outputs in ``build_dir``; returns ``build_dir``.

    make expands ``$`` in a variable given on its command line (``BUILD=$(shell ...)`` runs it)
    and cannot quote a space in a target, so neither path reaches it: make runs in the sources'
    folder (``cwd``, never expanded) with ``BUILD`` a link in a private temporary folder whose
    name holds only letters, digits and ``/._-``."""
    exe = shutil.which(make)
    if exe is None:
        raise CodegenError(f"{make!r} not found on PATH")
    find_compiler()
    build = Path(build_dir).resolve()
    build.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fjrm-make-", dir=_plain_tmp()) as tmp:
        link = Path(tmp) / "build"
        link.symlink_to(build, target_is_directory=True)
        proc = run_guarded([exe, f"BUILD={link}"], cwd=Path(src_dir))
    if proc.returncode != 0:
        raise CompileError(f"make in {src_dir} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return build


#: A path make takes as it is: no space, ``$``, ``%``, ``:``, ``#``, ``(``, quote or glob character.
_PLAIN = re.compile(r"[A-Za-z0-9/._+-]+")


def _plain_tmp() -> str:
    """The system's temporary folder if its path is plain for make, else /tmp."""
    for candidate in (tempfile.gettempdir(), "/tmp"):
        if _PLAIN.fullmatch(candidate) and Path(candidate).is_dir():
            return candidate
    raise CodegenError(f"no temporary folder with a plain path for make ({tempfile.gettempdir()!r}); set TMPDIR")
