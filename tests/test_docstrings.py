"""Every public function and class (a module's ``__all__``) has a docstring of its own."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

PACKAGES = ("symbolic", "codegen", "verification", "fjrm_cg")


def _public():
    for pkg in PACKAGES:
        for info in pkgutil.iter_modules(importlib.import_module(pkg).__path__):
            module = importlib.import_module(f"{pkg}.{info.name}")
            for name in getattr(module, "__all__", ()):
                obj = getattr(module, name, None)
                if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == module.__name__:
                    yield f"{module.__name__}.{name}", obj


def test_every_public_name_has_a_docstring():
    lacking = []
    for qualname, obj in _public():
        doc = obj.__doc__ or ""
        generated = inspect.isclass(obj) and doc.startswith(obj.__name__ + "(")    # a dataclass's default
        if not doc.strip() or generated:
            lacking.append(qualname)
    assert not lacking, f"public names without a docstring: {lacking}"


def test_the_check_sees_the_packages():
    assert sum(1 for _ in _public()) > 150
