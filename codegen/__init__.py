"""Code generation: CasADi Function -> C -> compiled library -> loaded callable.

Knows nothing about robots.
"""

from .pipeline import (OPT_FLAGS, STRICT_FLAGS, CodegenError, CompileError, CompilerNotFoundError,
                       GeneratedSources, build, compile_and_load, compile_cached, find_compiler, generate, load)

__all__ = ["OPT_FLAGS", "STRICT_FLAGS", "CodegenError", "CompileError", "CompilerNotFoundError",
           "GeneratedSources", "build", "compile_and_load", "compile_cached", "find_compiler", "generate", "load"]
