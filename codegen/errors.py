"""The exception types of the code generator (one place for all of them)."""

from __future__ import annotations

__all__ = ["CodegenError", "CompilerNotFoundError", "CompileError", "TemplateError", "StepError"]


class CodegenError(RuntimeError):
    """Code generation, compilation or loading failed."""


class CompilerNotFoundError(CodegenError):
    """No C compiler was found."""


class CompileError(CodegenError):
    """The compiler rejected the generated code."""


class TemplateError(CodegenError):
    """A C or Make template and the values given to fill it do not match (a placeholder
    without a value, a value without a placeholder, a malformed placeholder)."""


class StepError(RuntimeError):
    """A C call of a loaded module returned a non-zero status; ``status`` and ``message`` say which."""

    def __init__(self, function: str, status: int, message: str) -> None:
        super().__init__(f"{function} returned {status}: {message}")
        self.status = status
        self.message = message
