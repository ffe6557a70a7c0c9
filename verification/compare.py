"""Numeric comparison of two implementations: absolute, relative and ULP distances."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Comparison", "compare_arrays", "ulp_distance"]


def ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise distance in units in the last place between float64 arrays (0 if equal).

    Doubles are mapped to integers that are monotone in value (negative numbers reflected),
    so the difference counts the representable doubles between a and b.
    """
    ia = np.asarray(a, dtype=np.float64).view(np.int64).astype(object)
    ib = np.asarray(b, dtype=np.float64).view(np.int64).astype(object)
    lo = -(2 ** 63)
    fa = np.where(ia < 0, lo - ia, ia)
    fb = np.where(ib < 0, lo - ib, ib)
    return np.abs(fa - fb).astype(float)


@dataclass(frozen=True)
class Comparison:
    """A cross-check record: the worst differences of ``actual`` against ``reference``.

    ``max_rel`` is max |actual - reference| / max |reference| over the compared set (a
    normwise relative error, insensitive to entries that pass through zero).
    """

    name: str
    method: str
    max_abs: float
    max_rel: float
    max_ulp: float
    tolerance: float
    passed: bool

    def as_dict(self) -> dict:
        return asdict(self)


def compare_arrays(name: str, method: str, actual: np.ndarray, reference: np.ndarray, *,
                   rtol: float) -> Comparison:
    """Compare two arrays of the same shape; passed when max_rel <= rtol and all are finite."""
    a = np.asarray(actual, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if a.shape != r.shape:
        raise ValueError(f"{name}: shapes differ, {a.shape} vs {r.shape}")
    finite = bool(np.all(np.isfinite(a)) and np.all(np.isfinite(r)))
    diff = np.abs(a - r)
    max_abs = float(diff.max()) if diff.size else 0.0
    scale = float(np.abs(r).max()) if r.size else 0.0
    max_rel = max_abs / scale if scale > 0 else (0.0 if max_abs == 0 else np.inf)
    max_ulp = float(ulp_distance(a, r).max()) if a.size else 0.0
    return Comparison(name=name, method=method, max_abs=max_abs, max_rel=max_rel, max_ulp=max_ulp,
                      tolerance=rtol, passed=finite and max_rel <= rtol)
