"""Is there a gain set that satisfies every evaluable condition at once?  (CasADi nlpsol/IPOPT)"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import casadi as ca
import numpy as np

from symbolic import DnismcoGains, PlantParams

from .conditions import CONDITIONS, GAIN_SYMBOLS, plant_quantities

__all__ = ["STARTS", "FEASIBILITY_TOL", "FeasibilityResult", "nearest_feasible", "find_conflicts", "gains_from_solution"]

#: A constraint counts as met when lhs - rhs >= -1e-7 relative to 1 + |lhs| + |rhs| (IPOPT's
#: default tolerance is 1e-8 on the scaled problem); strict conditions need margin > 1e-9.
FEASIBILITY_TOL = 1e-7
_STRICT_EPS = 1e-9
_FREE = tuple(k for k in GAIN_SYMBOLS if k != "K1_max")     # K1_max is tied to K1 (uniform gains)


@dataclass(frozen=True)
class FeasibilityResult:
    """Outcome of the search over uniform diagonal gains, nearest to g0 in log distance."""

    feasible: bool
    conditions: tuple[str, ...]          # the condition keys imposed
    solver_status: str
    gains: dict[str, float] | None       # the solution (when feasible)
    log_distance: float | None           # sqrt(sum (ln g - ln g0)^2)
    worst_violation: float               # max relative violation at the solver's last point

    def as_dict(self) -> dict:
        return asdict(self)


def _start(g0: DnismcoGains) -> dict[str, float]:
    return {"K1": min(g0.K1), "K2": min(g0.K2), "k1": g0.k1, "k2": g0.k2, "Ko": min(g0.Ko),
            "Lambda": max(g0.Lambda), "zeta1": g0.zeta1, "zeta2": g0.zeta2, "gamma_C": g0.gamma_C,
            "gamma_G": g0.gamma_G, "eta_C": g0.eta_C, "eta_G": g0.eta_G}


#: Starting points of the multi-start search, as overrides of g0 (the problem is not convex:
#: from g0 alone IPOPT stops at a point of local infeasibility).
STARTS = tuple({"zeta1": z1, "zeta2": z2, "eta_C": eta, "eta_G": eta, "Lambda": lam}
               for z1 in (None, 1e-3) for z2 in (None, 1e4) for eta in (None, 0.05) for lam in (None, 0.1))


def nearest_feasible(plant: PlantParams, g0: DnismcoGains, *, exclude: tuple[str, ...] = ()) -> FeasibilityResult:
    """Minimise sum (ln g - ln g0)^2 subject to every evaluable condition not in ``exclude``.

    The problem is not convex (from g0 alone IPOPT can stop at a point of local
    infeasibility), so it runs in two stages from each of :data:`STARTS`: first a pure
    feasibility problem, then, from a feasible point, the distance to g0.  The feasible
    solution nearest to g0 is kept; a run that never finds a feasible point reports the
    smallest violation it reached.
    """
    prob = _Problem(plant, g0, exclude)
    best: FeasibilityResult | None = None
    for start in STARTS:
        x0 = prob.start_point({k: v for k, v in start.items() if v is not None})
        r1, z1 = prob.solve(x0, distance=False)
        if not r1.feasible:
            if best is None or (not best.feasible and r1.worst_violation < best.worst_violation):
                best = r1
            continue
        r2, _ = prob.solve(z1, distance=True)
        r = r2 if r2.feasible else r1
        if best is None or not best.feasible or r.log_distance < best.log_distance:
            best = r
    assert best is not None
    return best


class _Problem:
    """The condition constraints over z = ln(gains)."""

    def __init__(self, plant: PlantParams, g0: DnismcoGains, exclude: tuple[str, ...]) -> None:
        pl = plant_quantities(plant)
        self.z = ca.SX.sym("z", len(_FREE))
        sym = {k: ca.exp(self.z[i]) for i, k in enumerate(_FREE)}
        sym["K1_max"] = sym["K1"]
        self.start0 = _start(g0)
        self.z0 = np.log([self.start0[k] for k in _FREE])
        keys, g_list, margins, lbg, rel = [], [], [], [], []
        for c in CONDITIONS:
            if not c.evaluable or c.build is None or c.key in exclude:
                continue
            lhs, rhs = c.build(sym, pl)
            keys.append(c.key)
            # asinh keeps the sign of lhs - rhs and compresses its range (65.3 spans 1e11
            # near zeta = 1e-4); the check uses the margin itself.
            g_list.append(ca.asinh(lhs - rhs))
            margins.append(lhs - rhs)
            lbg.append(float(np.arcsinh(_STRICT_EPS)) if c.strict else 0.0)
            rel.append(1 + ca.fabs(lhs) + ca.fabs(rhs))
        self.keys = tuple(keys)
        self.lbg = lbg
        self.need = np.array([_STRICT_EPS if lb > 0 else 0.0 for lb in lbg])
        self.g = ca.vertcat(*g_list)
        self.check = ca.Function("fjrm_feas_check", [self.z], [ca.vertcat(*margins), ca.vertcat(*rel)])
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": 500}
        self.feas = ca.nlpsol("fjrm_feasibility", "ipopt", {"x": self.z, "f": 0, "g": self.g}, opts)
        self.dist = ca.nlpsol("fjrm_nearest", "ipopt",
                              {"x": self.z, "f": ca.sumsqr(self.z - self.z0), "g": self.g}, opts)

    def start_point(self, overrides: dict[str, float]) -> np.ndarray:
        return np.log([overrides.get(k, self.start0[k]) for k in _FREE])

    def solve(self, x0: np.ndarray, *, distance: bool) -> tuple[FeasibilityResult, np.ndarray]:
        solver = self.dist if distance else self.feas
        sol = solver(x0=x0, lbg=self.lbg, ubg=np.inf, lbx=-30, ubx=30)
        status = solver.stats()["return_status"]
        zs = np.asarray(sol["x"]).ravel()
        gv, sc = (np.asarray(v).ravel() for v in self.check(zs))
        viol = float(np.max(np.maximum(self.need - gv, 0.0) / sc))
        feasible = viol <= FEASIBILITY_TOL
        gains = {k: float(np.exp(zs[i])) for i, k in enumerate(_FREE)} if feasible else None
        return (FeasibilityResult(feasible=feasible, conditions=self.keys, solver_status=str(status),
                                  gains=gains,
                                  log_distance=float(np.linalg.norm(zs - self.z0)) if feasible else None,
                                  worst_violation=viol), zs)


def find_conflicts(plant: PlantParams, g0: DnismcoGains) -> dict[str, FeasibilityResult]:
    """For each evaluable condition, the search without it: the conditions whose removal makes
    the rest feasible are the ones in conflict."""
    out = {}
    for c in CONDITIONS:
        if c.evaluable:
            out[c.key] = nearest_feasible(plant, g0, exclude=(c.key,))
    return out


def gains_from_solution(g0: DnismcoGains, solution: dict[str, float]) -> DnismcoGains:
    """A DnismcoGains with the uniform diagonal gains of ``solution`` (other fields from g0)."""
    n = g0.n
    v = lambda x: (float(x),) * n  # noqa: E731
    return replace(g0, K1=v(solution["K1"]), K2=v(solution["K2"]), k1=solution["k1"], k2=solution["k2"],
                   Ko=v(solution["Ko"]), Lambda=v(solution["Lambda"]), zeta1=solution["zeta1"],
                   zeta2=solution["zeta2"], gamma_C=solution["gamma_C"], gamma_G=solution["gamma_G"],
                   eta_C=solution["eta_C"], eta_G=solution["eta_G"])
