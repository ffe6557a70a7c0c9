"""Numeric comparison of two implementations: absolute, relative and ULP distances."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Comparison", "RunningComparison", "compare_arrays", "ulp_distance"]


def ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise distance in units in the last place between float64 arrays (0 if equal).

    Doubles are mapped to integers that are monotone in value (negative numbers reflected),
    so the difference counts the representable doubles between a and b: exactly in int64 when
    both have one sign (no overflow), and as a double, rounded above 2^53, when the signs differ
    (the distance then passes through zero; once object integers, 50x slower and the largest
    cost of a long loop's check).
    """
    ia = np.asarray(a, dtype=np.float64).view(np.int64)
    ib = np.asarray(b, dtype=np.float64).view(np.int64)
    lo = np.int64(-(2 ** 63))
    with np.errstate(over="ignore"):
        fa = np.where(ia < 0, lo - ia, ia)
        fb = np.where(ib < 0, lo - ib, ib)
        same = (fa >= 0) == (fb >= 0)
        exact = np.abs(np.where(same, fa - fb, 0)).astype(float)
    return np.where(same, exact, np.abs(fa.astype(float) - fb.astype(float)))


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


class RunningComparison:
    """:func:`compare_arrays` over blocks of rows, keeping four numbers instead of the arrays
    (a loop of any horizon is checked in bounded memory): ``update`` with each block of
    ``actual`` and ``reference`` (the same shape), ``result`` the record of all of them."""

    def __init__(self, name: str, method: str, *, rtol: float) -> None:
        self.name, self.method, self.rtol = name, method, rtol
        self.finite, self.max_abs, self.scale, self.max_ulp, self.count = True, 0.0, 0.0, 0.0, 0

    def update(self, actual: np.ndarray, reference: np.ndarray) -> None:
        a = np.asarray(actual, dtype=np.float64)
        r = np.asarray(reference, dtype=np.float64)
        if a.shape != r.shape:
            raise ValueError(f"{self.name}: shapes differ, {a.shape} vs {r.shape}")
        if not a.size:
            return
        self.finite = self.finite and bool(np.all(np.isfinite(a)) and np.all(np.isfinite(r)))
        # np.maximum keeps a NaN (Python's max drops it when it comes second), as compare_arrays does
        self.max_abs = float(np.maximum(self.max_abs, np.abs(a - r).max()))
        self.scale = float(np.maximum(self.scale, np.abs(r).max()))
        self.max_ulp = float(np.maximum(self.max_ulp, ulp_distance(a, r).max()))
        self.count += a.shape[0] if a.ndim else 1

    def result(self, method: str | None = None) -> Comparison:
        """The record, as :func:`compare_arrays` gives it for the blocks stacked."""
        s = self.scale
        max_rel = self.max_abs / s if s > 0 else (0.0 if self.max_abs == 0 else np.inf)
        return Comparison(name=self.name, method=self.method if method is None else method, max_abs=self.max_abs,
                          max_rel=max_rel, max_ulp=self.max_ulp, tolerance=self.rtol,
                          passed=self.finite and max_rel <= self.rtol)
