"""The ``Makefile`` of a generated module (static library and demo, the strict flags): the
Make text is ``templates/Makefile.in`` (and ``Makefile_demo.in``, the demo's rules)."""

from __future__ import annotations

from .render import render
from .spec import MODULE_FLAGS, ModuleSpec

__all__ = ["makefile_text"]


def makefile_text(spec: ModuleSpec) -> str:
    """The text of the module's ``Makefile`` (static library and demo, :data:`MODULE_FLAGS`)."""
    px = spec.prefix
    if spec.demo is None:
        demo = {"demo_var": "", "demo_target": "", "demo_rules": ""}
    else:
        demo = {"demo_var": f"DEMO = $(BUILD)/{px}_demo\n", "demo_target": " $(DEMO)",
                "demo_rules": render("Makefile_demo.in", px=px)}
    return render("Makefile.in", px=px, flags=" ".join(MODULE_FLAGS), **demo)
