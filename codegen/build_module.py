"""Compiling a generated module: its API and kernels into a shared library, or its own
Makefile."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Sequence

from .errors import CodegenError, CompileError
from .pipeline import build, find_compiler
from .spec import MODULE_FLAGS

__all__ = ["build_module", "build_with_make"]

def build_module(src_dir: Path | str, out_file: Path | str, *, prefix: str,
                 flags: Sequence[str] = MODULE_FLAGS, extra_sources: Sequence[str] = (),
                 compiler: str = "gcc") -> Path:
    """Compile the module's API and kernels (and ``extra_sources``) into a shared library."""
    src = Path(src_dir)
    sources = [src / f"{prefix}.c", src / f"{prefix}_kernels.c", *[src / s for s in extra_sources]]
    return build(sources, out_file, flags=flags, compiler=compiler)


def build_with_make(src_dir: Path | str, build_dir: Path | str, *, make: str = "make") -> Path:
    """Run the generated Makefile with ``BUILD=build_dir``; returns ``build_dir``."""
    exe = shutil.which(make)
    if exe is None:
        raise CodegenError(f"{make!r} not found on PATH")
    find_compiler()
    build = Path(build_dir).resolve()
    build.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([exe, "-C", str(Path(src_dir)), f"BUILD={build}"], capture_output=True,
                          text=True, check=False)
    if proc.returncode != 0:
        raise CompileError(f"make in {src_dir} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return build
