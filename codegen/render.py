"""The one renderer of the generator's C and Make templates (``codegen/templates/*.in``).

A placeholder is ``${name}`` (a Python identifier in braces after a dollar sign): C never
writes ``${`` and the Makefile's ``$(CC)``, ``$@`` and ``$<`` are not placeholders, so the
templates hold their C and Make text as it is generated, without escapes.  Filling is
strict: every placeholder of a template needs a value and every value a placeholder
(:class:`~codegen.errors.TemplateError` otherwise), so that a renamed placeholder cannot
leave ``${...}`` in a generated file or drop a value silently.  Values are inserted once,
as given (text placed in a template is not scanned for placeholders again).
"""

from __future__ import annotations

import re
from functools import lru_cache
from importlib.resources import files

from .errors import TemplateError

__all__ = ["PLACEHOLDER", "template_names", "template_text", "placeholders", "render", "fragment"]

#: A placeholder of a template.
PLACEHOLDER = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")


def template_names() -> tuple[str, ...]:
    """The names of every template the package carries, sorted."""
    return tuple(sorted(p.name for p in files(__package__).joinpath("templates").iterdir() if p.name.endswith(".in")))


@lru_cache(maxsize=None)
def template_text(name: str) -> str:
    """The text of the template ``name`` (read once per process: the templates are package data)."""
    path = files(__package__).joinpath("templates", name)
    if not name.endswith(".in") or not path.is_file():
        raise TemplateError(f"no template {name!r} in codegen/templates")
    text = path.read_text(encoding="utf-8")
    if text.count("${") != len(PLACEHOLDER.findall(text)):
        raise TemplateError(f"template {name}: holds a malformed placeholder ('${{' not followed by a name and '}}')")
    return text


def placeholders(name: str) -> frozenset[str]:
    """The placeholder names of the template ``name``."""
    return frozenset(PLACEHOLDER.findall(template_text(name)))


def render(name: str, **values: str | int) -> str:
    """The template ``name`` with each ``${key}`` replaced by ``values[key]``.

    Parameters
    ----------
    name : the template's file name in ``codegen/templates`` (e.g. ``module.c.in``).
    **values : the text of each placeholder; ints are written in decimal.  Any other type
        (a float, whose C spelling the caller must choose) is refused.

    Returns
    -------
    str : the filled text, ending as the template does (with its final newline).

    Raises
    ------
    TemplateError : a placeholder without a value, a value without a placeholder, or a value
        that is not text or an int.
    """
    wanted = placeholders(name)
    missing, unknown = sorted(wanted - values.keys()), sorted(values.keys() - wanted)
    if missing or unknown:
        raise TemplateError(f"template {name}: " + "; ".join(
            part for part in (f"no value for {', '.join(missing)}" if missing else "",
                              f"no placeholder for {', '.join(unknown)}" if unknown else "") if part))
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (str, int)):
            raise TemplateError(f"template {name}: {key} = {value!r}: text or an int expected")
    return PLACEHOLDER.sub(lambda m: str(values[m.group(1)]), template_text(name))


def fragment(name: str, **values: str | int) -> str:
    """:func:`render` without the template's final newline: the text of a piece that another
    template places on a line of its own (``${piece}``), whose line break that template holds."""
    return render(name, **values).removesuffix("\n")
