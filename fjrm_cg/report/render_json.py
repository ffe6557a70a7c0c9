"""JSON of a study's records (every report's ``.json`` file): dataclasses by their ``as_dict``
(or fields), tuples as lists, complex numbers as [re, im]; non-finite floats become null in
:func:`~fjrm_cg.io.outputs.write_json_atomic`."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

__all__ = ["jsonable"]


def jsonable(obj):
    """``obj`` as JSON types (dict, list, str, int, float, bool, None)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(obj.as_dict() if hasattr(obj, "as_dict") else
                        {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    if isinstance(obj, dict):
        return {(k if isinstance(k, str) else str(k)): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (complex, np.complexfloating)):
        return [float(obj.real), float(obj.imag)]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj
