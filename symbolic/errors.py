"""The exception types of :mod:`symbolic`, in one module that imports nothing of ours, so any
module of the package can raise them without importing the records or the registry."""

from __future__ import annotations

__all__ = ["ParameterError", "UnknownControllerError"]


class ParameterError(ValueError):
    """A parameter is outside its allowed range or has the wrong dimension."""


class UnknownControllerError(ParameterError):
    """The controller name is not one of ``symbolic.CONTROLLER_NAMES``."""
