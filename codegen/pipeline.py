"""CasADi Function -> C source and header -> compiled shared library -> loaded callable.

Three separate phases, each taking and returning paths (as acados does):

1. :func:`generate` writes ``<name>.c`` and ``<name>.h`` for a list of Functions;
2. :func:`build` compiles a C file into a shared library with gcc;
3. :func:`load` opens a compiled Function through ``casadi.external``.

Nothing here knows about robots; nothing here prints, changes directory, or uses a shell.
"""

from __future__ import annotations

import atexit
import hashlib
import logging
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca

from .errors import CodegenError, CompileError, CompilerNotFoundError
from .precision import convert_kernels, real_type

__all__ = [
    "STRICT_FLAGS",
    "OPT_FLAGS",
    "CodegenError",
    "CompilerNotFoundError",
    "CompileError",
    "GeneratedSources",
    "generate",
    "mark_parameters_used",
    "build",
    "load",
    "find_compiler",
    "compile_cached",
    "compile_and_load",
]

#: Warnings are errors; the generated C must be clean ISO C99.  Never -ffast-math.
STRICT_FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror")
#: Optimisation used for simulation libraries and benchmarks.
OPT_FLAGS = ("-O3",)


@dataclass(frozen=True)
class GeneratedSources:
    """Paths of one generated C module."""

    c_file: Path
    h_file: Path
    function_names: tuple[str, ...]
    libm: tuple[str, ...] = ()      # libm functions declared in the file (freestanding generation)


def generate(functions: Sequence[ca.Function], out_dir: Path | str, name: str, *,
             with_header: bool = True, real: str = "double", freestanding: bool = False) -> GeneratedSources:
    """Generate ``out_dir/name.c`` (and ``name.h``) for ``functions``.

    The output is a pure function of the Functions and the CasADi version: the same inputs
    give byte-identical files.  Files are written to a temporary name and renamed, so a
    failure leaves nothing half-written.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Their names become the C symbols.
    out_dir : path
        Created if missing.
    name : str
        Base name of the generated files (a C identifier).
    real : str
        The floating-point type, a key of ``codegen.precision.REALS``; ``float`` converts
        literals and libm calls too (``codegen.precision.convert_kernels``).
    freestanding : bool
        Generate with ``include_math=False`` and declare the libm functions the code calls, so
        that no C library header is needed (implied by ``real="float"``).
    """
    rt = real_type(real)
    freestanding = freestanding or rt.name != "double"
    if not name.isidentifier():
        raise CodegenError(f"generate: name {name!r} must be a C identifier")
    if not functions:
        raise CodegenError("generate: no functions given")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": with_header, "casadi_real": rt.c_type,
                                             "casadi_int": "long long int", "verbose": False,
                                             "include_math": not freestanding})
        for f in functions:
            gen.add(f)
        gen.generate(str(Path(tmp)) + os.sep)
        c_tmp = Path(tmp) / f"{name}.c"
        text = mark_parameters_used(c_tmp.read_text())
        libm: tuple[str, ...] = ()
        if freestanding:
            text, libm = convert_kernels(text, rt)
        c_tmp.write_text(text)
        os.replace(Path(tmp) / f"{name}.c", out / f"{name}.c")
        if with_header:
            os.replace(Path(tmp) / f"{name}.h", out / f"{name}.h")
    return GeneratedSources(c_file=out / f"{name}.c", h_file=out / f"{name}.h",
                            function_names=tuple(f.name() for f in functions), libm=libm)


_DEFINITION = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )*[A-Za-z_][\w \*]*?\b\w+\((?P<params>[^()]*)\) \{$")


def mark_parameters_used(text: str) -> str:
    """Insert ``(void)param;`` at the top of every generated C function definition.

    CasADi's generated functions share one signature (arg, res, iw, w, mem) whether or not
    they use every argument, which ``-Wextra -Werror`` rejects as unused parameters
    (casadi/casadi#1875).  The casts change no behaviour; the transformation is
    deterministic, so regeneration stays byte-identical.
    """
    out = []
    for line in text.splitlines(keepends=True):
        out.append(line)
        m = _DEFINITION.match(line.rstrip("\n"))
        if m is None:
            continue
        names = []
        for param in m.group("params").split(","):
            param = param.strip()
            if not param or param == "void":
                continue
            names.append(re.findall(r"\w+", param)[-1])
        if names:
            out.append("  " + " ".join(f"(void){name};" for name in names) + "\n")
    return "".join(out)


def find_compiler(compiler: str = "gcc") -> str:
    """Absolute path of ``compiler`` on PATH, or :class:`CompilerNotFoundError`."""
    path = shutil.which(compiler)
    if path is None:
        raise CompilerNotFoundError(
            f"C compiler {compiler!r} not found on PATH; install gcc (e.g. 'apt-get install gcc')")
    return path


def build(c_file: Path | str | Sequence[Path | str], out_file: Path | str, *,
          flags: Sequence[str] = STRICT_FLAGS + OPT_FLAGS, compiler: str = "gcc") -> Path:
    """Compile ``c_file`` (one C file or several) into the shared library ``out_file``.

    Raises :class:`CompilerNotFoundError` without a compiler and :class:`CompileError`
    (with the compiler's messages) when compilation fails.  The library is written under a
    temporary name and renamed on success.
    """
    cc = find_compiler(compiler)
    sources = [c_file] if isinstance(c_file, (str, Path)) else list(c_file)
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_file.with_name(f".{out_file.name}.{os.getpid()}.tmp")
    cmd = [cc, *flags, "-fPIC", "-shared", *map(str, sources), "-o", str(tmp), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise CompileError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    os.replace(tmp, out_file)
    return out_file


def load(library: Path | str, function_name: str) -> ca.Function:
    """Load ``function_name`` from a compiled library as a ``casadi.Function`` (``external``)."""
    library = Path(library)
    if not library.is_file():
        raise CodegenError(f"load: library {library} does not exist")
    try:
        return ca.external(function_name, str(library.resolve()))
    except RuntimeError as exc:
        raise CodegenError(f"load: cannot load {function_name!r} from {library}: {exc}") from exc


#: Temporary files of interrupted builds older than this are removed from a cache [s].
STALE_TMP_AGE = 86_400.0

#: Where the cache reports a rebuild or a fallback (one line each; the CLI prints them).
log = logging.getLogger("fjrm_cg.cache")

_private_cache: Path | None = None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _private() -> Path:
    """A per-process temporary cache (removed at exit), when the configured one is unusable."""
    global _private_cache
    if _private_cache is None:
        _private_cache = Path(tempfile.mkdtemp(prefix="fjrm-cg-cache-"))
        atexit.register(shutil.rmtree, _private_cache, True)
    return _private_cache


def _usable(cache: Path) -> Path:
    """``cache``, created if needed, or (with one warning) a private temporary cache."""
    try:
        cache.mkdir(parents=True, exist_ok=True)
        probe = cache / f".probe.{os.getpid()}.tmp"
        probe.write_bytes(b"")
        probe.unlink()
        return cache
    except OSError as exc:
        private = _private()
        log.warning("compile cache %s is unusable (%s); using a private temporary cache %s", cache,
                    exc.strerror or exc, private)
        return private


def _remove_stale_tmp(cache: Path) -> None:
    now = time.time()
    for entry in cache.glob(".*.tmp"):
        try:
            if now - entry.stat().st_mtime > STALE_TMP_AGE:
                entry.unlink()
        except OSError:
            pass      # another process's file, gone or not ours: leave it


def _verified(lib: Path) -> bool:
    """Whether ``lib`` is the library that was built: its SHA-256 against the one recorded."""
    digest = lib.with_name(lib.name + ".sha256")
    try:
        return lib.is_file() and digest.read_text().strip() == _sha256(lib)
    except OSError:
        return False


def compile_cached(functions: Sequence[ca.Function], cache_dir: Path | str, name: str, *,
                   flags: Sequence[str] = STRICT_FLAGS + OPT_FLAGS, rebuild: bool = False) -> Path:
    """Generate and build ``functions`` once per content: returns the library path.

    The library is keyed by a SHA-256 of the generated C and the flags, so an unchanged
    model is not recompiled.  The library's own SHA-256 is recorded beside it when it is
    built and checked before it is handed out: a damaged library (truncated, emptied,
    overwritten) is rebuilt, with one warning on the module's ``log``.  An unusable cache folder
    (read-only, a file in its place) falls back to a private temporary cache, with one
    warning.  ``rebuild`` forces a new build (after a failed load).
    """
    cache = _usable(Path(cache_dir))
    with tempfile.TemporaryDirectory() as tmp:
        src = generate(functions, tmp, name, with_header=False)
        text = src.c_file.read_bytes()
        key = hashlib.sha256(text + "\0".join(flags).encode()).hexdigest()[:16]
        lib = cache / f"{name}_{key}.so"
        if not rebuild and _verified(lib):
            return lib
        if lib.exists() and not rebuild:
            recorded = lib.with_name(lib.name + ".sha256").is_file()
            log.warning("cached library %s %s; rebuilding", lib,
                        "is damaged (its SHA-256 differs from the one recorded at build)" if recorded
                        else "has no recorded SHA-256 (from an older version, or the record was lost)")
        _remove_stale_tmp(cache)
        c_copy = cache / f"{name}_{key}.c"
        tmp_c = c_copy.with_name(f".{c_copy.name}.{os.getpid()}.tmp")
        tmp_c.write_bytes(text)
        os.replace(tmp_c, c_copy)
    build(c_copy, lib, flags=flags)
    digest = lib.with_name(lib.name + ".sha256")
    tmp_d = digest.with_name(f".{digest.name}.{os.getpid()}.tmp")
    tmp_d.write_text(_sha256(lib) + "\n")
    os.replace(tmp_d, digest)
    return lib


def compile_and_load(functions: Sequence[ca.Function], cache_dir: Path | str, name: str, *,
                     flags: Sequence[str] = STRICT_FLAGS + OPT_FLAGS) -> tuple[Path, dict[str, ca.Function]]:
    """:func:`compile_cached`, then every function loaded by name; a load that fails is
    followed by one rebuild (with a warning) and a second load."""
    lib = compile_cached(functions, cache_dir, name, flags=flags)
    try:
        return lib, {f.name(): load(lib, f.name()) for f in functions}
    except CodegenError as exc:
        log.warning("cannot load %s (%s); rebuilding", lib, str(exc).splitlines()[0])
        lib = compile_cached(functions, cache_dir, name, flags=flags, rebuild=True)
        return lib, {f.name(): load(lib, f.name()) for f in functions}
