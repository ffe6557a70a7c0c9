"""Duplicate conditions (verification/conditions.py ``find_duplicates``): the paper's repeated
inequalities proven equal, and pairs that are equal only at the sampled points not claimed so."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from symbolic import DnismcoGains
from verification.conditions import (CONDITIONS, SAME_EXACT, SAME_SAMPLED, SAME_EXPRESSION, Condition,
                                     condition_inputs, find_duplicates, plant_symbols)
from verification.interval import FlintMissing

BY_KEY = {c.key: c for c in CONDITIONS}


def _cond(key: str, build, strict: bool = True) -> Condition:
    return Condition(key, "(test)", key, "", True, build, strict=strict)


def _paper(*keys: str) -> tuple[Condition, ...]:
    return tuple(BY_KEY[k] for k in keys)


@pytest.mark.parametrize("n", [2, 3])
def test_the_paper_duplicates_are_proven_each_by_its_method(n):
    pytest.importorskip("flint", reason="82.1 = 28.1 is shown exactly in rationals (the certify extra)")
    dup = find_duplicates(_paper("28.1", "65.4", "80", "82.1", "82.2"), n=n)
    assert {k: (d.of, d.how) for k, d in dup.items()} == {
        "65.4": ("28.1", SAME_EXPRESSION), "82.2": ("80", SAME_EXPRESSION), "82.1": ("28.1", SAME_EXACT)}
    assert dup["82.1"].factor == pytest.approx(2.0) and "Schwartz-Zippel <=" in dup["82.1"].text()
    assert all(d.proven for d in dup.values())


def test_without_python_flint_the_exact_pair_is_equal_at_sampled_points_only(monkeypatch):
    def missing():
        raise FlintMissing("python-flint not installed (test)")
    monkeypatch.setattr("verification.exact.require_flint", missing)
    dup = find_duplicates(_paper("28.1", "82.1"))
    assert dup["82.1"].how == SAME_SAMPLED and not dup["82.1"].proven
    assert "python-flint not installed" in dup["82.1"].text()


#: A term below the doubles' resolution of the margin: the sampled margins are bit-identical.
_TINY = 1e-30


def _sampled_margins(conds, n=2):
    """The sampled margins exactly as find_duplicates draws them (its seed and points)."""
    from verification.conditions import _SAME_POINTS, _SAME_SEED
    sym, psym = condition_inputs(DnismcoGains, n), plant_symbols(n)
    ins = list(sym.values()) + list(psym.values())
    rng = np.random.default_rng(_SAME_SEED)
    pts = [[np.exp(rng.uniform(-5, 5, v.numel())) for v in ins] for _ in range(_SAME_POINTS)]
    out = []
    for c in conds:
        lhs, rhs = (ca.SX(v) for v in c.build(sym, psym))
        f = ca.Function("m", ins, [ca.mmin(lhs - rhs)])
        out.append([float(f(*p)) for p in pts])
    return out


def test_a_tiny_nonzero_difference_is_not_a_duplicate():
    pytest.importorskip("flint", reason="the difference is seen only exactly (the certify extra)")
    near = _cond("near", lambda g, pl: (g["k1"] + _TINY * g["k1"], g["k2"] / 2))
    conds = (BY_KEY["28.1"], near)
    a, b = _sampled_margins(conds)
    assert a == b                       # the samples cannot tell them apart ...
    assert find_duplicates(conds) == {}     # ... the exact residual does
    # (casadi.simplify cannot either: it merges the coefficients in doubles, hence is not used)
    g = condition_inputs(DnismcoGains, 2)
    assert ca.simplify((g["k1"] + _TINY * g["k1"] - g["k2"] / 2) - (g["k1"] - g["k2"] / 2)).is_zero()


def test_a_pair_equal_only_for_one_link_is_a_duplicate_only_there():
    """min_i (Ko_i - 2) against min_i (Ko_(n+1-i) - 2): the same value at every point, the
    entries proportional only for n = 1; for n = 2 it is not claimed (nor hidden)."""
    pytest.importorskip("flint", reason="the entrywise residual is evaluated exactly (the certify extra)")
    rev = _cond("rev", lambda g, pl: (g["Ko"][::-1], 2))
    conds = (BY_KEY["82.2"], rev)
    a, b = _sampled_margins(conds)
    assert a == b
    assert find_duplicates(conds, n=2) == {}
    assert find_duplicates(conds, n=1)["rev"].how == SAME_EXPRESSION


def test_a_pair_behind_a_branch_is_equal_at_sampled_points_only():
    pytest.importorskip("flint", reason="the exact replay refuses the branch (the certify extra)")
    # max(k1, k1/2) = k1 at the (positive) sampled points, not for k1 < 0
    branch = _cond("branch", lambda g, pl: (ca.fmax(g["k1"], g["k1"] / 2), g["k2"] / 2))
    dup = find_duplicates((BY_KEY["28.1"], branch))
    assert dup["branch"].how == SAME_SAMPLED and "not algebraic" in dup["branch"].detail
