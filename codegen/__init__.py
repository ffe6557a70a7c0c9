"""Code generation: CasADi Function -> C -> compiled library -> loaded callable.

Knows nothing about robots.
"""

from .errors import CodegenError, CompileError, CompilerNotFoundError
from .pipeline import (OPT_FLAGS, STRICT_FLAGS, GeneratedSources, build, compile_and_load, compile_cached, find_compiler,
                       generate, load)

__all__ = ["OPT_FLAGS", "STRICT_FLAGS", "CodegenError", "CompileError", "CompilerNotFoundError",
           "GeneratedSources", "build", "compile_and_load", "compile_cached", "find_compiler", "generate", "load"]
