"""Matplotlib, imported when a figure is drawn (not at import time) with the file backend."""

from __future__ import annotations

__all__ = ["pyplot"]


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (figures go to files only)."""
    import matplotlib      # lazy: heavy, and only the commands that draw figures need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt     # after use("Agg"), so no interactive backend is loaded

    return plt
