"""The paper's sufficient gain conditions as symbolic expressions of the parameters.

Each condition is transcribed as printed (after (28), after (65), after (71), and
(80)-(82)); readings that the garbled extraction leaves uncertain are marked.  lambda_min
and lambda_max of M(q) are over all q (:func:`inertia_extremes`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Callable

import casadi as ca
import numpy as np

from symbolic import DnismcoGains, PlantParams, build_plant

__all__ = ["InertiaExtremes", "inertia_extremes", "Condition", "ConditionResult", "CONDITIONS",
           "GAIN_SYMBOLS", "gain_symbols", "evaluate_conditions", "paper_gain_sets"]


@dataclass(frozen=True)
class InertiaExtremes:
    """Global extremes of the eigenvalues of M(q) over q (2-link plant)."""

    lambda_min: float      # [kg m^2]
    lambda_max: float      # [kg m^2]
    q2_at_min: float       # [rad]
    q2_at_max: float       # [rad]
    method: str
    grid_check: float      # max violation found on a dense grid (<= 0: none)

    def as_dict(self) -> dict:
        return asdict(self)


def inertia_extremes(plant: PlantParams, *, grid: int = 7201) -> InertiaExtremes:
    """lambda_min, lambda_max of M(q) over all q for the 2-link planar arm.

    M depends on q only through c = cos q2 and is affine in c: M = A + c B.  lambda_max of
    an affine symmetric family is convex in c (a maximum of linear functions) and lambda_min
    concave, so over c in [-1, 1] both extremes sit at c = +-1, i.e. q2 in {0, pi}.  A dense
    grid over q2 in [-pi, pi] confirms it (``grid_check`` is the largest amount by which a
    grid value goes beyond the endpoint extremes).
    """
    if plant.n != 2:
        raise ValueError(f"inertia_extremes: the global argument is for 2 links, got {plant.n}")
    M = build_plant(plant).M

    def eig(q2: float) -> np.ndarray:
        return np.linalg.eigvalsh(np.asarray(M(np.array([0.0, q2]))))

    ends = {0.0: eig(0.0), np.pi: eig(np.pi)}
    q2_min = min(ends, key=lambda k: ends[k][0])
    q2_max = max(ends, key=lambda k: ends[k][-1])
    lo, hi = ends[q2_min][0], ends[q2_max][-1]
    vals = np.array([eig(q2) for q2 in np.linspace(-np.pi, np.pi, grid)])
    check = max(lo - vals[:, 0].min(), vals[:, -1].max() - hi)
    return InertiaExtremes(lambda_min=float(lo), lambda_max=float(hi), q2_at_min=float(q2_min),
                           q2_at_max=float(q2_max),
                           method="M affine in cos q2: lambda_max convex, lambda_min concave, extremes at "
                                  f"q2 in {{0, pi}}; confirmed on a {grid}-point grid of q2",
                           grid_check=float(check))


#: Scalar symbols of the gains (diagonal gains as their smallest or largest entry, as each
#: condition needs) and of the plant quantities the conditions use.
GAIN_SYMBOLS = ("K1", "K2", "k1", "k2", "Ko", "Lambda", "zeta1", "zeta2", "gamma_C", "gamma_G",
                "eta_C", "eta_G", "K1_max")


def gain_symbols() -> dict[str, ca.SX]:
    return {name: ca.SX.sym(name) for name in GAIN_SYMBOLS}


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
    """min over q of lambda_min(Sym(M(q) D) - E), D, E diagonal (scalars here), exact for
    M affine in cos q2: with c = k1 - Lambda - k1 Lambda/2 - (Lambda^2 + k2)/2 the matrix is
    c M - e I, whose smallest eigenvalue over q is min(c lmin, c lmax) - e."""
    c = g["k1"] - g["Lambda"] - g["k1"] * g["Lambda"] / 2 - (g["Lambda"] ** 2 + g["k2"]) / 2
    e = 4 + pl["Kmax"] / 2 + g["K1_max"] / 2
    return ca.fmin(c * pl["lmin"], c * pl["lmax"]) - e


CONDITIONS: tuple[Condition, ...] = (
    Condition("28.1", "(28)", "k1 > k2/2", "", True, lambda g, pl: (g["k1"], g["k2"] / 2), strict=True),
    Condition("28.2", "(28)", "lambda_max(M) <= lambda_min(K1/(k1 - k2/2))", "", True,
              lambda g, pl: (g["K1"] / (g["k1"] - g["k2"] / 2), pl["lmax"])),
    Condition("28.3", "(28)", "lambda_max(Jm) <= lambda_min(K2/(k1 - k2/2))", "", True,
              lambda g, pl: (g["K2"] / (g["k1"] - g["k2"] / 2), pl["jmax"])),
    Condition("31", "(31)", "Q_max/(2 p1) <= k1 - k2/2", "", False, None),
    Condition("65.1", "(65)", "lambda_min(K2 - Jm - k1 Jm - I) >= (2 k1 - k2) lambda_max(Jm)", "", True,
              lambda g, pl: (g["K2"] - pl["jmax"] - g["k1"] * pl["jmax"] - 1, (2 * g["k1"] - g["k2"]) * pl["jmax"])),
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
                             - 1 / (2 * g["zeta1"] * g["zeta2"]) - 0.5 - pl["jmax"] / 2, g["k1"] - g["k2"] / 2)),
    Condition("65.6", "(65)", "lambda_min(I/zeta1 - I/2 - (Jm k1 + K2)/2) >= k1 - k2/2",
              "the filter error this coefficient multiplies lost its hats in the extraction", True,
              lambda g, pl: (1 / g["zeta1"] - 0.5 - (pl["jmax"] * g["k1"] + g["K2"]) / 2, g["k1"] - g["k2"] / 2)),
    Condition("71.1", "(71)", "lambda_min(M (k1 I - Lambda - k1 Lambda/2 - (Lambda^2 + k2 I)/2) - 4 I - K/2 "
              "- K1/2) >= lambda_max(M)",
              "M times a diagonal matrix is symmetric only for a scalar Lambda (Section 4); lambda_min is "
              "taken over all q", True,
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


@dataclass(frozen=True)
class ConditionResult:
    """A condition evaluated for one gain set: lhs, rhs, margin = lhs - rhs, passed."""

    key: str
    after: str
    printed: str
    uncertain: str
    gain_set: str
    lhs: float | None
    rhs: float | None
    margin: float | None
    passed: bool | None     # None: not evaluable

    def as_dict(self) -> dict:
        return asdict(self)


def _worst(gains: DnismcoGains) -> dict[str, float]:
    """The scalars the conditions use: for each diagonal gain its adverse entry.

    lambda_min of a diagonal matrix is its smallest entry, so K1, K2, Ko enter as their
    minima; in 71.1 K1 and Lambda lower lambda_min, so their maxima are used there (exact
    for the uniform gains of the paper, a conservative reading otherwise)."""
    return {"K1": min(gains.K1), "K2": min(gains.K2), "k1": gains.k1, "k2": gains.k2, "Ko": min(gains.Ko),
            "Lambda": max(gains.Lambda), "zeta1": gains.zeta1, "zeta2": gains.zeta2, "gamma_C": gains.gamma_C,
            "gamma_G": gains.gamma_G, "eta_C": gains.eta_C, "eta_G": gains.eta_G, "K1_max": max(gains.K1)}


def plant_quantities(plant: PlantParams) -> dict[str, float]:
    ext = inertia_extremes(plant)
    return {"lmin": ext.lambda_min, "lmax": ext.lambda_max, "jmax": max(plant.motor_inertias),
            "Kmax": max(plant.stiffness)}


def evaluate_conditions(gains: DnismcoGains, plant: PlantParams, gain_set: str) -> list[ConditionResult]:
    """Every condition of :data:`CONDITIONS` for ``gains`` on the true ``plant``."""
    sym = gain_symbols()
    pl = plant_quantities(plant)
    values = _worst(gains)
    vec = ca.vertcat(*[sym[k] for k in GAIN_SYMBOLS])
    num = [values[k] for k in GAIN_SYMBOLS]
    out = []
    for c in CONDITIONS:
        if not c.evaluable or c.build is None:
            out.append(ConditionResult(key=c.key, after=c.after, printed=c.printed, uncertain=c.uncertain,
                                       gain_set=gain_set, lhs=None, rhs=None, margin=None, passed=None))
            continue
        lhs, rhs = c.build(sym, pl)
        f = ca.Function("fjrm_condition", [vec], [lhs, rhs])
        lv, rv = (float(v) for v in f(num))
        margin = lv - rv
        passed = margin > 0 if c.strict else margin >= 0
        out.append(ConditionResult(key=c.key, after=c.after, printed=c.printed, uncertain=c.uncertain,
                                   gain_set=gain_set, lhs=lv, rhs=rv, margin=margin, passed=bool(passed)))
    return out


def paper_gain_sets(n: int = 2) -> dict[str, DnismcoGains]:
    """Section 4 (original setting) and the two resettings of Tables 1 and 2."""
    g0 = DnismcoGains.section4(n)
    v = lambda x: (float(x),) * n  # noqa: E731
    return {
        "original (Section 4)": g0,
        "Table 1, first resetting": replace(g0, K1=v(450), K2=v(450), k1=30.0, k2=15.0, Ko=v(450)),
        "Table 1, second resetting": replace(g0, K1=v(400), K2=v(400), k1=25.0, k2=10.0, Ko=v(400)),
        "Table 2, first resetting": replace(g0, b=5.0, gamma_C=75.0, gamma_G=75.0, eta_C=5e-4, eta_G=5e-4,
                                            Lambda=v(40)),
        "Table 2, second resetting": replace(g0, b=1.0, gamma_C=50.0, gamma_G=50.0, eta_C=1e-3, eta_G=1e-3,
                                             Lambda=v(30)),
    }



