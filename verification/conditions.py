"""The paper's sufficient gain conditions as symbolic expressions of the parameters.

Each condition is transcribed as printed (after (28), after (65), after (71), and
(80)-(82)); readings that the garbled extraction leaves uncertain are marked.  lambda_min
and lambda_max of M(q) are taken over all q (:func:`inertia_extremes`: exact for n <= 2 by the
affine argument, searched for n >= 3 and over the joint-limit box of a URDF arm; proven by
``verify --certify``, verification/certify.py).
"""

from __future__ import annotations

import functools
import itertools
import math
import sys
from dataclasses import asdict, dataclass
from fractions import Fraction
from typing import Callable

import casadi as ca
import numpy as np

from symbolic import ArmParams, DnismcoGains, ParameterError, PlantParams, build_plant, declarations

from .exact import NotAlgebraic, exact_residual
from .interval import FlintMissing

__all__ = ["InertiaExtremes", "inertia_extremes", "check_conditions_finite", "Condition", "ConditionResult", "CONDITIONS",
           "condition_inputs", "plant_symbols", "plant_quantities", "evaluate_conditions",
           "INERTIA_GRID_POINTS", "PLANT_SYMBOLS", "duplicate_of", "duplicates", "find_duplicates", "Duplicate",
           "SAME_EXPRESSION", "SAME_EXACT", "SAME_SAMPLED", "ALTERNATIVE_READINGS", "with_reading"]

#: Grid points over the relative angles q2..qn for n >= 3 (about; the per-angle count is
#: the (n-1)-th root): dense enough that the local refinement starts in the right basin.
INERTIA_GRID_POINTS = 200_000
#: The grid points the local refinement starts from (for each extreme).
INERTIA_REFINE_STARTS = 8
#: Below this many grid points per angle (n >= 8) seeded uniform points replace the grid.
INERTIA_MIN_PER_ANGLE = 6
#: Seed of those points.
INERTIA_SEED = 20261214


@dataclass(frozen=True)
class InertiaExtremes:
    """Global extremes of the eigenvalues of M(q) over q.

    M depends on q only through the relative angles q2..qn; ``q_at_min`` and ``q_at_max``
    are those angles [rad] where the extremes are attained.
    """

    lambda_min: float                 # [kg m^2]
    lambda_max: float                 # [kg m^2]
    q_at_min: tuple[float, ...]       # q2..qn [rad]
    q_at_max: tuple[float, ...]       # q2..qn [rad]
    method: str
    grid_check: float      # n = 2: max excess of a dense grid over the extremes (<= 0: none);
    #                        n >= 3: how much the refinement improved on the best grid point

    def as_dict(self) -> dict:
        return asdict(self)


def _eig_batch(plant: PlantParams, rel: np.ndarray) -> np.ndarray:
    """Eigenvalues (ascending) of M at the relative angles ``rel`` (N, n-1): (N, n)."""
    n = plant.n
    M = build_plant(plant).M
    N = rel.shape[0]
    Q = np.zeros((n, N))
    Q[1:, :] = rel.T
    vals = np.asarray(M.map(N)(Q))                    # (n, n*N), one M after another
    mats = vals.reshape(n, N, n).transpose(1, 0, 2)
    return np.linalg.eigvalsh(0.5 * (mats + mats.transpose(0, 2, 1)))


def _refine(plant: PlantParams, starts: np.ndarray, sign: float) -> tuple[float, np.ndarray]:
    """Local refinement by IPOPT of the Rayleigh quotient: min (sign = 1) or max (sign = -1)
    of v'M(q)v over the relative angles and |v| = 1, from each start."""
    n = plant.n
    q = ca.SX.sym("q", n)
    v = ca.SX.sym("v", n)
    M = build_plant(plant).M
    rel = ca.SX.sym("rel", n - 1)
    Mq = M(ca.vertcat(0, rel))
    f = sign * ca.mtimes([v.T, Mq, v])
    solver = ca.nlpsol("fjrm_inertia_extreme", "ipopt", {"x": ca.vertcat(rel, v), "f": f,
                                                           "g": ca.sumsqr(v) - 1},
                       {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": 200})
    del q
    best_val, best_q = np.inf, starts[0]
    for q0 in starts:
        Mn = np.asarray(M(np.concatenate([[0.0], q0])))
        w, V = np.linalg.eigh(0.5 * (Mn + Mn.T))
        v0 = V[:, 0] if sign > 0 else V[:, -1]
        sol = solver(x0=np.concatenate([q0, v0]), lbg=0, ubg=0)
        x = np.asarray(sol["x"]).ravel()
        qs = np.mod(x[:n - 1] + np.pi, 2 * np.pi) - np.pi
        lam = _eig_batch(plant, qs[None, :])[0]     # the exact eigenvalue at the refined angles
        val = sign * (lam[0] if sign > 0 else lam[-1])
        if val < best_val:
            best_val, best_q = val, qs
    return sign * best_val, best_q


#: Seeded points of the joint-limit box searched for an arm's lambda(M) extremes (each an
#: (n, n) eigenvalue problem; 20,000 take a few seconds for a 7-joint arm).
ARM_SEARCH_POINTS = 20_000
#: An unbounded (continuous) joint of an arm is searched over one turn [rad].
_TURN = (-np.pi, np.pi)


def _arm_box(plant: ArmParams) -> tuple[np.ndarray, np.ndarray]:
    """The joint-limit box of an arm (a continuous joint over one turn)."""
    lim = plant.links().limits
    lo = np.array([a if np.isfinite(a) else _TURN[0] for a in lim.lower])
    hi = np.array([b if np.isfinite(b) else _TURN[1] for b in lim.upper])
    return lo, hi


def _arm_extremes(plant: ArmParams) -> InertiaExtremes:
    """lambda(M) extremes of an arm over its joint-limit box: seeded uniform points, then IPOPT
    on the Rayleigh quotient within the box from the best of each extreme.  A search, not a
    proof (the report says so)."""
    n = plant.n
    M = build_plant(plant).M
    lo, hi = _arm_box(plant)
    Q = np.random.default_rng(INERTIA_SEED).uniform(lo, hi, (ARM_SEARCH_POINTS, n))
    mats = np.asarray(M.map(ARM_SEARCH_POINTS)(Q.T)).reshape(n, ARM_SEARCH_POINTS, n).transpose(1, 0, 2)
    vals = np.linalg.eigvalsh(0.5 * (mats + mats.transpose(0, 2, 1)))
    k = min(INERTIA_REFINE_STARTS, ARM_SEARCH_POINTS)
    q = ca.SX.sym("q", n)
    v = ca.SX.sym("v", n)
    out = []
    for sign, col in ((1.0, 0), (-1.0, -1)):
        solver = ca.nlpsol("fjrm_arm_inertia_extreme", "ipopt",
                           {"x": ca.vertcat(q, v), "f": sign * ca.mtimes([v.T, M(q), v]), "g": ca.sumsqr(v) - 1},
                           {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": 200})
        order = np.argsort(sign * vals[:, col])[:k]
        best, best_q = sign * vals[order[0], col], Q[order[0]]
        grid_best = best
        for i in order:
            w, V = np.linalg.eigh(0.5 * (mats[i] + mats[i].T))
            sol = solver(x0=np.concatenate([Q[i], V[:, col]]), lbx=np.concatenate([lo, -np.inf * np.ones(n)]),
                         ubx=np.concatenate([hi, np.inf * np.ones(n)]), lbg=0, ubg=0)
            qs = np.clip(np.asarray(sol["x"]).ravel()[:n], lo, hi)
            Mn = np.asarray(M(qs))
            lam = np.linalg.eigvalsh(0.5 * (Mn + Mn.T))[col]      # the exact eigenvalue at the refined q
            if sign * lam < best:
                best, best_q = sign * lam, qs
        out.append((sign * best, tuple(float(x) for x in best_q), grid_best - best))
    (lmin, qmin, dmin), (lmax, qmax, dmax) = out
    return InertiaExtremes(lambda_min=float(lmin), lambda_max=float(lmax), q_at_min=qmin, q_at_max=qmax,
                           method=f"{n}-joint arm ({plant.tree.name}): searched over the URDF's joint-limit box, "
                                  f"{ARM_SEARCH_POINTS} seeded uniform points (seed {INERTIA_SEED}), then IPOPT on the "
                                  f"Rayleigh quotient within the box from the {k} best points of each extreme "
                                  "(a search, not a proof: the extremes found bound lambda(M) from inside)",
                           grid_check=float(max(dmin, dmax)))


def inertia_extremes(plant: PlantParams | ArmParams, *, grid: int = 7201) -> InertiaExtremes:
    """lambda_min, lambda_max of M(q) over all q, for any number of links (a search for n >= 3:
    "searched" wherever it is reported; ``verify --certify`` proves intervals).

    - n = 1: M is constant.
    - n = 2: M depends on q only through c = cos q2 and is affine in c: M = A + c B.
      lambda_max of an affine symmetric family is convex in c (a maximum of linear
      functions) and lambda_min concave, so over c in [-1, 1] both extremes sit at c = +-1,
      i.e. q2 in {0, pi}.  A dense grid over q2 (``grid`` points) confirms it
      (``grid_check`` is the largest amount by which a grid value goes beyond them).
    - n >= 3: M depends on q through the relative angles q2..qn only (periodic in each);
      a dense grid over them (about :data:`INERTIA_GRID_POINTS` points), then IPOPT on the
      Rayleigh quotient v'M(q)v, |v| = 1, from the :data:`INERTIA_REFINE_STARTS` best grid
      points of each extreme.  A search, not a proof: the method and resolution are reported.
    - a URDF arm (:class:`~symbolic.params.ArmParams`): the same search over its joint-limit
      box (:data:`ARM_SEARCH_POINTS` seeded points, IPOPT within the box); ``q_at_min`` and
      ``q_at_max`` are then every joint's angle.
    """
    if isinstance(plant, ArmParams):
        return _arm_extremes(plant)
    n = plant.n
    if n == 1:
        lam = float(_eig_batch(plant, np.zeros((1, 0)))[0, 0])
        return InertiaExtremes(lambda_min=lam, lambda_max=lam, q_at_min=(), q_at_max=(),
                               method="one link: M is constant", grid_check=0.0)
    if n == 2:
        ends = {0.0: _eig_batch(plant, np.array([[0.0]]))[0], np.pi: _eig_batch(plant, np.array([[np.pi]]))[0]}
        q2_min = min(ends, key=lambda k: ends[k][0])
        q2_max = max(ends, key=lambda k: ends[k][-1])
        lo, hi = ends[q2_min][0], ends[q2_max][-1]
        vals = _eig_batch(plant, np.linspace(-np.pi, np.pi, grid)[:, None])
        check = max(lo - vals[:, 0].min(), vals[:, -1].max() - hi)
        return InertiaExtremes(lambda_min=float(lo), lambda_max=float(hi), q_at_min=(float(q2_min),),
                               q_at_max=(float(q2_max),),
                               method="M affine in cos q2: lambda_max convex, lambda_min concave, extremes at "
                                      f"q2 in {{0, pi}}; confirmed on a {grid}-point grid of q2",
                               grid_check=float(check))
    per = int(INERTIA_GRID_POINTS ** (1.0 / (n - 1)))
    if per >= INERTIA_MIN_PER_ANGLE:
        axis = np.linspace(-np.pi, np.pi, per, endpoint=False)
        rel = np.array(list(itertools.product(axis, repeat=n - 1)))
        coverage = f"grid of {per}^{n - 1} = {rel.shape[0]} points (step {360 / per:.3g} deg)"
    else:      # a grid this coarse says little: seeded uniform points, as many
        rel = np.random.default_rng(INERTIA_SEED).uniform(-np.pi, np.pi, (INERTIA_GRID_POINTS, n - 1))
        coverage = f"{INERTIA_GRID_POINTS} seeded uniform points (seed {INERTIA_SEED}; a grid would have " \
                   f"{per} per angle)"
    vals = _eig_batch(plant, rel)
    k = min(INERTIA_REFINE_STARTS, rel.shape[0])
    lo_idx = np.argsort(vals[:, 0])[:k]
    hi_idx = np.argsort(-vals[:, -1])[:k]
    lo, q_lo = _refine(plant, rel[lo_idx], 1.0)
    hi, q_hi = _refine(plant, rel[hi_idx], -1.0)
    grid_lo, grid_hi = float(vals[lo_idx[0], 0]), float(vals[hi_idx[0], -1])
    if grid_lo < lo:       # the refinement did not improve on the best point: report that point
        lo, q_lo = grid_lo, rel[lo_idx[0]]
    if grid_hi > hi:
        hi, q_hi = grid_hi, rel[hi_idx[0]]
    improve = max(grid_lo - lo, hi - grid_hi)
    return InertiaExtremes(lambda_min=float(lo), lambda_max=float(hi), q_at_min=tuple(float(v) for v in q_lo),
                           q_at_max=tuple(float(v) for v in q_hi),
                           method=f"{n} links, M depends on the relative angles q2..q{n}: {coverage}, then IPOPT "
                                  f"on the Rayleigh quotient from the {k} best points of each extreme",
                           grid_check=float(improve))


def plant_symbols(n: int) -> dict[str, ca.SX]:
    """The plant quantities the conditions use, as symbols: lambda_min(M), lambda_max(M) over
    all q (scalars), diag(Jm) and diag(K) (n each)."""
    return {"lmin": ca.SX.sym("lambda_min_M"), "lmax": ca.SX.sym("lambda_max_M"),
            "Jm": ca.SX.sym("Jm", n), "K": ca.SX.sym("K", n)}


#: What each plant symbol is, as the report names it.
PLANT_SYMBOLS = {"lmin": "lambda_min(M)", "lmax": "lambda_max(M)", "Jm": "Jm", "K": "K"}


def condition_inputs(gains_type: type, n: int) -> dict[str, ca.SX]:
    """One symbol per runtime field of ``gains_type`` (its declarations): per-joint fields
    as vectors (n,), scalars as scalars.  A condition on lambda_min of a diagonal matrix
    takes the minimum over its entries, so the hardest entry is found, not chosen."""
    return {name: ca.SX.sym(name, p.kind.size(n)) for name, p in declarations(gains_type) if p.runtime}


@dataclass(frozen=True)
class Condition:
    """One sufficient condition lhs >= rhs (``strict``: lhs > rhs), as printed."""

    key: str
    after: str            # where the paper states it
    printed: str          # the condition as printed (our transcription)
    uncertain: str        # "" or why the reading is uncertain
    evaluable: bool
    build: Callable[[dict, dict], tuple[ca.SX, ca.SX]] | None
    strict: bool = False


def _c71_lhs(g: dict, pl: dict) -> ca.SX:
    """min over q of lambda_min(Sym(M(q) D) - E), D = diag(c), E = diag(e), read with the
    hardest entries c_min = min_i c_i and e_max = max_i e_i (exact for the paper's uniform
    gains): with c = k1 - Lambda - k1 Lambda/2 - (Lambda^2 + k2)/2 the matrix is then
    c_min M - e_max I, whose smallest eigenvalue over q is min(c_min lmin, c_min lmax) - e_max."""
    c = ca.mmin(g["k1"] - g["Lambda"] - g["k1"] * g["Lambda"] / 2 - (g["Lambda"] ** 2 + g["k2"]) / 2)
    e = ca.mmax(4 + pl["K"] / 2 + g["K1"] / 2)
    return ca.fmin(c * pl["lmin"], c * pl["lmax"]) - e


CONDITIONS: tuple[Condition, ...] = (
    Condition("28.1", "(28)", "k1 > k2/2", "", True, lambda g, pl: (g["k1"], g["k2"] / 2), strict=True),
    Condition("28.2", "(28)", "lambda_max(M) <= lambda_min(K1/(k1 - k2/2))", "", True,
              lambda g, pl: (g["K1"] / (g["k1"] - g["k2"] / 2), pl["lmax"])),
    Condition("28.3", "(28)", "lambda_max(Jm) <= lambda_min(K2/(k1 - k2/2))", "", True,
              lambda g, pl: (g["K2"] / (g["k1"] - g["k2"] / 2), ca.mmax(pl["Jm"]))),
    Condition("31", "(31)", "Q_max/(2 p1) <= k1 - k2/2", "", False, None),
    Condition("65.1", "(65)", "lambda_min(K2 - Jm - k1 Jm - I) >= (2 k1 - k2) lambda_max(Jm)", "", True,
              lambda g, pl: (g["K2"] - pl["Jm"] - g["k1"] * pl["Jm"] - 1, (2 * g["k1"] - g["k2"]) * ca.mmax(pl["Jm"]))),
    Condition("65.2", "(65)", "lambda_min(K1 - 5/2 I) >= (k1 - k2/2) lambda_max(M)", "", True,
              lambda g, pl: (g["K1"] - 2.5, (g["k1"] - g["k2"] / 2) * pl["lmax"])),
    Condition("65.3", "(65)", "1/zeta1 - 1/(2 zeta1^2 zeta2) - 1/2 >= k1 - k2/2",
              "the display (65) and the condition disagree on which filter error this coefficient "
              "multiplies (hats lost in the extraction)", True,
              lambda g, pl: (1 / g["zeta1"] - 1 / (2 * g["zeta1"] ** 2 * g["zeta2"]) - 0.5, g["k1"] - g["k2"] / 2)),
    Condition("65.4", "(65)", "k1 > k2/2", "", True, lambda g, pl: (g["k1"], g["k2"] / 2), strict=True),
    Condition("65.5", "(65)", "lambda_min(I/(2 zeta1) - I/(2 zeta1^2 zeta2) - I/(2 zeta1 zeta2) - I/2 - Jm/2) "
              ">= k1 - k2/2",
              "the display (65) has 1/(2 zeta2) where the condition has 1/(2 zeta1); transcribed as the "
              "condition is printed", True,
              lambda g, pl: (1 / (2 * g["zeta1"]) - 1 / (2 * g["zeta1"] ** 2 * g["zeta2"])
                             - 1 / (2 * g["zeta1"] * g["zeta2"]) - 0.5 - pl["Jm"] / 2, g["k1"] - g["k2"] / 2)),
    Condition("65.6", "(65)", "lambda_min(I/zeta1 - I/2 - (Jm k1 + K2)/2) >= k1 - k2/2",
              "the filter error this coefficient multiplies lost its hats in the extraction", True,
              lambda g, pl: (1 / g["zeta1"] - 0.5 - (pl["Jm"] * g["k1"] + g["K2"]) / 2, g["k1"] - g["k2"] / 2)),
    Condition("71.1", "(71)", "lambda_min(M (k1 I - Lambda - k1 Lambda/2 - (Lambda^2 + k2 I)/2) - 4 I - K/2 "
              "- K1/2) >= lambda_max(M)",
              "M times a diagonal matrix is symmetric only for a scalar Lambda (Section 4): read with the "
              "hardest entries of Lambda, K and K1; lambda_min is taken over q as lambda(M) is (exact for n = 2, "
              "searched for n >= 3, certified by --certify)", True,
              lambda g, pl: (_c71_lhs(g, pl), pl["lmax"])),
    Condition("71.2", "(71)", "eta_C/2 >= lambda_max(Gamma_C^-1)", "", True,
              lambda g, pl: (g["eta_C"] / 2, 1 / g["gamma_C"])),
    Condition("71.3", "(71)", "eta_G/2 >= lambda_max(Gamma_G^-1)", "", True,
              lambda g, pl: (g["eta_G"] / 2, 1 / g["gamma_G"])),
    Condition("80", "(79)-(80)", "lambda_min(Ko - 2 I) > 0 (K_o/2 - I positive definite)", "", True,
              lambda g, pl: (g["Ko"] - 2, 0), strict=True),
    Condition("82.1", "(82)", "2 k1 > k2", "", True, lambda g, pl: (2 * g["k1"], g["k2"]), strict=True),
    Condition("82.2", "(82)", "lambda_min(Ko) > 2", "", True, lambda g, pl: (g["Ko"], 2), strict=True),
    Condition("82.3", "(82)", "N/p2 <= vartheta = min(2 k1 - k2, 1, lambda_min(Ko - 2 I))",
              "N bounds the residual terms B_2, B_N, B_D, which the paper does not quantify", False, None),
)


#: The other readings of the uncertain conditions: the display's where it differs from the
#: condition as printed, and the plain reading of 71.1 (docs/verification.md "Verification").
ALTERNATIVE_READINGS: dict[str, Condition] = {
    "65.5": Condition("65.5", "(65)", "lambda_min(I/(2 zeta2) - I/(2 zeta1^2 zeta2) - I/(2 zeta1 zeta2) - I/2 - Jm/2) "
                      ">= k1 - k2/2", "the display's reading: 1/(2 zeta2) where the condition has 1/(2 zeta1)", True,
                      lambda g, pl: (1 / (2 * g["zeta2"]) - 1 / (2 * g["zeta1"] ** 2 * g["zeta2"])
                                     - 1 / (2 * g["zeta1"] * g["zeta2"]) - 0.5 - pl["Jm"] / 2, g["k1"] - g["k2"] / 2)),
    "71.1": Condition("71.1", "(71)", "c lambda_min(M) - 4 - K/2 - K1/2 >= lambda_max(M), c = k1 - Lambda - "
                      "k1 Lambda/2 - (Lambda^2 + k2)/2", "the plain reading: lambda_min(M c) as c lambda_min(M), "
                      "whatever the sign of c", True,
                      lambda g, pl: (ca.mmin(g["k1"] - g["Lambda"] - g["k1"] * g["Lambda"] / 2
                                             - (g["Lambda"] ** 2 + g["k2"]) / 2) * pl["lmin"]
                                     - ca.mmax(4 + pl["K"] / 2 + g["K1"] / 2), pl["lmax"])),
}


def with_reading(key: str) -> tuple[Condition, ...]:
    """:data:`CONDITIONS` with condition ``key`` read as in :data:`ALTERNATIVE_READINGS`."""
    alt = ALTERNATIVE_READINGS[key]
    return tuple(alt if c.key == key else c for c in CONDITIONS)


@dataclass(frozen=True)
class ConditionResult:
    """A condition evaluated for one gain set: lhs, rhs, margin = lhs - rhs, passed.

    For a per-joint condition, lhs, rhs and margin are those of the hardest entry
    (``entry``, 1-based joint); ``extremes`` names the lambda(M) extremes it used."""

    key: str
    after: str
    printed: str
    uncertain: str
    gain_set: str
    lhs: float | None
    rhs: float | None
    margin: float | None
    passed: bool | None     # None: not evaluable
    entry: int | None = None
    extremes: tuple[str, ...] = ()
    duplicate_of: str | None = None     # the first condition that is the same inequality
    duplicate_how: str | None = None    # how that was shown (:meth:`Duplicate.text`)

    def as_dict(self) -> dict:
        return asdict(self)


def plant_quantities(plant: PlantParams, extremes: "InertiaExtremes | None" = None) -> dict[str, object]:
    """Numeric values of :func:`plant_symbols` for ``plant`` (true plant of the analysis)."""
    ext = extremes if extremes is not None else inertia_extremes(plant)
    return {"lmin": ext.lambda_min, "lmax": ext.lambda_max, "Jm": np.array(plant.motor_inertias),
            "K": np.array(plant.stiffness)}


#: Seeded points (gains and plant quantities, log-uniform) at which conditions are compared.
_SAME_POINTS, _SAME_SEED = 200, 20261214
#: Sampled margin ratios this close (relative) are taken as one constant factor (doubles' rounding).
_SAME_RTOL = 1e-9
#: The factor c of proportional margins is read as the fraction of denominator at most this
#: (2 for 2 k1 - k2 = 2 (k1 - k2/2)); a factor no such fraction matches is "sampled" only.
_SAME_DENOMINATOR = 1000
#: Graph depth up to which two margins are compared node by node (``casadi.is_equal``).
_SAME_DEPTH = 64
#: How the equality of a duplicate pair was shown (:class:`Duplicate`, the report's words).
SAME_EXPRESSION = "the same expression"
SAME_EXACT = "equal exactly in rationals"
SAME_SAMPLED = "equal at sampled points"


@dataclass(frozen=True)
class Duplicate:
    """A condition that is the same inequality as an earlier one: margin = factor * margin of ``of``.

    Attributes
    ----------
    key, of : str
        The condition and the earlier one it repeats.
    factor : float
        The positive constant c of margin_key = c margin_of (entrywise).
    how : str
        :data:`SAME_EXPRESSION` (q margin_key and p margin_of, c = p/q, are the same
        expression graph, node by node: ``casadi.is_equal``), :data:`SAME_EXACT` (0 exactly in rationals at random points,
        verification/exact.py) or :data:`SAME_SAMPLED` (neither applies: equal only at the
        :data:`_SAME_POINTS` seeded points).
    detail : str
        What was shown: the Schwartz-Zippel bound, or why only the samples stand.
    """

    key: str
    of: str
    factor: float
    how: str
    detail: str

    @property
    def proven(self) -> bool:
        """The equality is proven (the same expression or exact), not only sampled."""
        return self.how != SAME_SAMPLED

    def text(self) -> str:
        """``how`` with its detail, as the report and the console print it."""
        return f"{self.how}: {self.detail}" if self.detail else self.how

    def as_dict(self) -> dict:
        return {**asdict(self), "proven": self.proven}


def _entrywise_margin(c: Condition, sym: dict, psym: dict) -> ca.SX:
    """lhs - rhs of ``c`` entry by entry (a scalar side broadcast), before the min over joints."""
    lhs, rhs = (ca.SX(v) for v in c.build(sym, psym))
    if lhs.numel() != rhs.numel():
        lhs, rhs = (ca.repmat(v, max(lhs.numel(), rhs.numel()), 1) if v.numel() == 1 else v for v in (lhs, rhs))
    return ca.vec(lhs - rhs)


def _prove_same(ma: ca.SX, mb: ca.SX, ratio: float, ins: list) -> tuple[str, str] | None:
    """Show mb = c ma with c = ``ratio`` read as a short fraction p/q: (how, detail), or None when
    the residual q mb - p ma is exactly nonzero (not the same inequality after all)."""
    if ma.numel() != mb.numel():
        if ma.numel() != 1 and mb.numel() != 1:
            return SAME_SAMPLED, f"margins of {ma.numel()} and {mb.numel()} entries"
        size = max(ma.numel(), mb.numel())
        ma, mb = (ca.repmat(v, size, 1) if v.numel() == 1 else v for v in (ma, mb))
    fr = Fraction(ratio).limit_denominator(_SAME_DENOMINATOR)
    if fr <= 0 or abs(float(fr) - ratio) > _SAME_RTOL * abs(ratio):
        return SAME_SAMPLED, f"the factor {ratio:.6g} is not a fraction of denominator <= {_SAME_DENOMINATOR}"
    p, q = fr.numerator, fr.denominator
    sb, sa = (mb, ma) if p == q else (q * mb, p * ma)
    # node by node, no arithmetic: casadi.simplify would merge coefficients in doubles
    # ((k1 + 1e-30 k1 - k2/2) - (k1 - k2/2) simplifies to 0), which is no proof
    if all(ca.is_equal(sb[i], sa[i], _SAME_DEPTH) for i in range(sa.numel())):
        return SAME_EXPRESSION, f"casadi.is_equal, depth {_SAME_DEPTH}"
    res = sb - sa                                         # integer factors: exact in the graph
    f = ca.Function("fjrm_same_residual", ins, [res])
    try:
        o = exact_residual(f)
    except FlintMissing:
        return SAME_SAMPLED, "python-flint not installed: not evaluated exactly"
    except NotAlgebraic as exc:
        return SAME_SAMPLED, f"not evaluated exactly: {exc}"
    if not o.zero:
        d = exact_residual(f, constants="decimal")
        if not d.zero:
            return None
        return SAME_EXACT, (f"with the constants read as the decimals they round; Schwartz-Zippel <= {d.bound:.1e}, "
                            f"{d.points} points, numerator degree <= {d.degree}")
    return SAME_EXACT, f"Schwartz-Zippel <= {o.bound:.1e}, {o.points} points, numerator degree <= {o.degree}"


def find_duplicates(conditions: tuple[Condition, ...] = CONDITIONS, gains_type: type = DnismcoGains,
                    n: int = 2) -> dict[str, Duplicate]:
    """Conditions that are the same inequality as an earlier one, by key.

    Candidates are found at seeded points (the same strictness, margins positively proportional
    at :data:`_SAME_POINTS` log-uniform points, seed :data:`_SAME_SEED`); each is then proven
    entrywise (:func:`_prove_same`): q margin_b and p margin_a (c = p/q) are the same expression
    graph (``casadi.is_equal``), or margin_b - c margin_a is exactly 0 in rationals at random
    points with the Schwartz-Zippel bound on a false pass (verification/exact.py; the margins
    are rational functions of the gains and plant symbols).  A candidate whose residual is
    exactly nonzero is not a duplicate; one that can be neither matched as an expression nor
    evaluated exactly (a branch such as min, no python-flint) is kept as :data:`SAME_SAMPLED`.
    """
    sym, psym = condition_inputs(gains_type, n), plant_symbols(n)
    ins = list(sym.values()) + list(psym.values())
    rng = np.random.default_rng(_SAME_SEED)
    points = [[np.exp(rng.uniform(-5, 5, v.numel())) for v in ins] for _ in range(_SAME_POINTS)]
    margins, entrywise = {}, {}
    for c in conditions:
        if not c.evaluable or c.build is None:
            continue
        lhs, rhs = (ca.SX(v) for v in c.build(sym, psym))
        f = ca.Function("fjrm_same", ins, [ca.mmin(lhs - rhs)])
        margins[c.key] = (c.strict, np.array([float(f(*pt)) for pt in points]))
        entrywise[c.key] = _entrywise_margin(c, sym, psym)
    out: dict[str, Duplicate] = {}
    keys = list(margins)
    for i, a in enumerate(keys):
        if a in out:
            continue
        sa, ma = margins[a]
        for b in keys[i + 1:]:
            sb, mb = margins[b]
            if b in out or sa != sb or not np.all(np.sign(ma) == np.sign(mb)):
                continue
            ratio = mb / np.where(ma == 0, np.nan, ma)
            if np.all(np.isfinite(ratio)) and np.allclose(ratio, ratio[0], rtol=_SAME_RTOL) and ratio[0] > 0:
                shown = _prove_same(entrywise[a], entrywise[b], float(ratio[0]), ins)
                if shown is not None:
                    out[b] = Duplicate(key=b, of=a, factor=float(ratio[0]), how=shown[0], detail=shown[1])
    return out


@functools.lru_cache(maxsize=None)
def duplicates(gains_type: type = DnismcoGains, n: int = 2) -> dict[str, Duplicate]:
    """:func:`find_duplicates` of :data:`CONDITIONS` (cached: the same for every gain set)."""
    return find_duplicates(CONDITIONS, gains_type, n)


def duplicate_of(gains_type: type = DnismcoGains, n: int = 2) -> dict[str, str]:
    """Conditions that are the same inequality as an earlier one, by key (28.1, 65.4 and 82.1 are
    all k1 > k2/2; 80 and 82.2 are both Ko > 2): :func:`duplicates`, the earlier key only."""
    return {k: d.of for k, d in duplicates(gains_type, n).items()}


def _not_finite(c: "Condition", gains, sym: dict[str, ca.SX], expr: ca.SX, gain_set: str) -> ParameterError:
    """The one-line refusal of gains under which condition ``c`` is not a finite double (a
    filter constant of 1e-160 squares past the double range): it names the gains the condition
    uses, the most extreme first, and the allowed range."""
    used = [k for k, v in sym.items() if ca.depends_on(expr, v)]
    scale = {k: max(abs(math.log10(abs(x))) if x != 0 else 0.0 for x in np.atleast_1d(getattr(gains, k))) for k in used}
    names = sorted(used, key=lambda k: -scale[k])
    shown = ", ".join(f"{k} = {getattr(gains, k)}" for k in names[:3])
    return ParameterError(f"gain set {gain_set!r}: condition {c.key} is not a finite number with {shown}; allowed: "
                          f"gains for which every term of the conditions is a finite double (|x| < {sys.float_info.max:.3g})")


def check_conditions_finite(gains: DnismcoGains, plant: PlantParams, gain_set: str) -> None:
    """Refuse (:class:`~symbolic.ParameterError`) gains that make a condition's terms overflow,
    before any stage runs: the conditions evaluated with lambda(M) of M(0) in place of its
    extremes (finite and positive; the overflow comes from the gains)."""
    M0 = np.linalg.eigvalsh(np.asarray(build_plant(plant).M(ca.DM.zeros(plant.n)), dtype=float))
    ext = InertiaExtremes(lambda_min=float(M0[0]), lambda_max=float(M0[-1]), q_at_min=(), q_at_max=(),
                          method="M(0), for the finiteness check", grid_check=0.0)
    evaluate_conditions(gains, plant, gain_set, extremes=ext)


def evaluate_conditions(gains: DnismcoGains, plant: PlantParams, gain_set: str, *,
                        extremes: "InertiaExtremes | None" = None,
                        conditions: tuple[Condition, ...] | None = None) -> list[ConditionResult]:
    """Every condition of :data:`CONDITIONS` for ``gains`` (any record with the DNISMCO
    fields, subclasses included) on the true ``plant``."""
    n = plant.n
    sym = condition_inputs(type(gains), n)
    psym = plant_symbols(n)
    pl = plant_quantities(plant, extremes)
    same = duplicates(type(gains), n)
    ins = list(sym.values()) + list(psym.values())
    num = [np.array(getattr(gains, k), dtype=float) for k in sym] + [np.asarray(pl[k], dtype=float) for k in psym]
    out = []
    for c in (conditions if conditions is not None else CONDITIONS):
        if not c.evaluable or c.build is None:
            out.append(ConditionResult(key=c.key, after=c.after, printed=c.printed, uncertain=c.uncertain,
                                       gain_set=gain_set, lhs=None, rhs=None, margin=None, passed=None))
            continue
        lhs, rhs = (ca.SX(v) for v in c.build(sym, psym))
        f = ca.Function("fjrm_condition", ins, [lhs, rhs])
        lv, rv = (np.asarray(v, dtype=float).ravel() for v in f(*num))
        lv, rv = np.broadcast_arrays(lv, rv)
        if not (np.all(np.isfinite(lv)) and np.all(np.isfinite(rv)) and np.all(np.isfinite(lv - rv))):
            raise _not_finite(c, gains, sym, ca.vertcat(lhs, rhs), gain_set)
        margins = lv - rv
        i = int(np.argmin(margins))
        passed = margins[i] > 0 if c.strict else margins[i] >= 0
        used = tuple(PLANT_SYMBOLS[k] for k in ("lmin", "lmax") if ca.depends_on(ca.vertcat(lhs, rhs), psym[k]))
        out.append(ConditionResult(key=c.key, after=c.after, printed=c.printed, uncertain=c.uncertain,
                                   gain_set=gain_set, lhs=float(lv[i]), rhs=float(rv[i]), margin=float(margins[i]),
                                   passed=bool(passed), entry=i + 1 if margins.size > 1 else None, extremes=used,
                                   duplicate_of=same[c.key].of if c.key in same else None,
                                   duplicate_how=same[c.key].text() if c.key in same else None))
    return out
