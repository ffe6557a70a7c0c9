"""Is there a gain set that satisfies every evaluable condition at once?  (CasADi nlpsol/IPOPT)"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import casadi as ca
import numpy as np

from symbolic import DnismcoGains, PlantParams, declared

from .conditions import (CONDITIONS, InertiaExtremes, condition_inputs, inertia_extremes, plant_quantities,
                         plant_symbols)

__all__ = ["STARTS", "FEASIBILITY_TOL", "FeasibilityResult", "free_gains", "nearest_feasible", "find_conflicts",
           "gains_from_solution"]

#: A constraint counts as met when lhs - rhs >= -1e-7 relative to 1 + |lhs| + |rhs| (IPOPT's
#: default tolerance is 1e-8 on the scaled problem); strict conditions need margin > 1e-9.
FEASIBILITY_TOL = 1e-7
_STRICT_EPS = 1e-9


def free_gains(gains_type: type, n: int) -> tuple[str, ...]:
    """The gains the search varies: every runtime field of ``gains_type`` that some evaluable
    condition depends on (found from the expressions, in declaration order)."""
    sym = condition_inputs(gains_type, n)
    psym = plant_symbols(n)
    exprs = [ca.vertcat(*(ca.SX(v) for v in c.build(sym, psym))) for c in CONDITIONS
             if c.evaluable and c.build is not None]
    return tuple(k for k, v in sym.items() if any(ca.depends_on(e, v) for e in exprs))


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


def _distinct_entries(z: ca.SX, margin: ca.SX) -> list[int]:
    """The entries of a per-joint constraint that are different functions of z: with uniform
    gains, joints whose plant values coincide give the same constraint twice, and duplicated
    constraints break IPOPT's constraint qualification.  Compared at seeded random points."""
    f = ca.Function("fjrm_entries", [z], [margin])
    rng = np.random.default_rng(0)
    vals = np.hstack([np.asarray(f(rng.uniform(-3, 3, z.numel()))) for _ in range(3)])
    keep: list[int] = []
    for j in range(margin.numel()):
        if not any(np.array_equal(vals[j], vals[k]) for k in keep):
            keep.append(j)
    return keep


def _start(g0: DnismcoGains, names: tuple[str, ...]) -> dict[str, float]:
    """The uniform starting value of each free gain: its geometric mean over the joints."""
    return {k: float(np.exp(np.mean(np.log(np.atleast_1d(getattr(g0, k)))))) for k in names}


#: Starting points of the multi-start search, as overrides of g0 (the problem is not convex:
#: from g0 alone IPOPT stops at a point of local infeasibility).
STARTS = tuple({"zeta1": z1, "zeta2": z2, "eta_C": eta, "eta_G": eta, "Lambda": lam}
               for z1 in (None, 1e-3) for z2 in (None, 1e4) for eta in (None, 0.05) for lam in (None, 0.1))


def nearest_feasible(plant: PlantParams, g0: DnismcoGains, *, exclude: tuple[str, ...] = (),
                     extremes: InertiaExtremes | None = None) -> FeasibilityResult:
    """Minimise sum (ln g - ln g0)^2 subject to every evaluable condition not in ``exclude``.

    The problem is not convex (from g0 alone IPOPT can stop at a point of local
    infeasibility), so it runs in two stages from each of :data:`STARTS`: first a pure
    feasibility problem, then, from a feasible point, the distance to g0.  The feasible
    solution nearest to g0 is kept; a run that never finds a feasible point reports the
    smallest violation it reached.
    """
    prob = _Problem(plant, g0, exclude, extremes)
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

    def __init__(self, plant: PlantParams, g0: DnismcoGains, exclude: tuple[str, ...],
                 extremes: InertiaExtremes | None) -> None:
        n = plant.n
        pl = plant_quantities(plant, extremes)
        self.free = free_gains(type(g0), n)
        self.z = ca.SX.sym("z", len(self.free))
        # Uniform diagonal gains: one scalar per gain, the same on every joint.
        sym = {k: ca.repmat(ca.exp(self.z[i]), declared(type(g0), k).kind.size(n), 1)
               for i, k in enumerate(self.free)}
        self.start0 = _start(g0, self.free)
        self.z0 = np.log([self.start0[k] for k in self.free])
        keys, g_list, margins, lbg, rel = [], [], [], [], []
        for c in CONDITIONS:
            if not c.evaluable or c.build is None or c.key in exclude:
                continue
            lhs, rhs = (ca.SX(v) for v in c.build(sym, {k: ca.DM(np.atleast_1d(v)) for k, v in pl.items()}))
            m = max(lhs.numel(), rhs.numel())     # per-joint conditions: one constraint per entry
            lhs = lhs if lhs.numel() == m else ca.repmat(lhs, m, 1)
            rhs = rhs if rhs.numel() == m else ca.repmat(rhs, m, 1)
            keys.append(c.key)
            for j in _distinct_entries(self.z, lhs - rhs):
                # asinh keeps the sign of lhs - rhs and compresses its range (65.3 spans 1e11
                # near zeta = 1e-4); the check uses the margin itself.
                g_list.append(ca.asinh(lhs[j] - rhs[j]))
                margins.append(lhs[j] - rhs[j])
                lbg.append(float(np.arcsinh(_STRICT_EPS)) if c.strict else 0.0)
                rel.append(1 + ca.fabs(lhs[j]) + ca.fabs(rhs[j]))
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
        return np.log([overrides.get(k, self.start0[k]) for k in self.free])

    def solve(self, x0: np.ndarray, *, distance: bool) -> tuple[FeasibilityResult, np.ndarray]:
        solver = self.dist if distance else self.feas
        sol = solver(x0=x0, lbg=self.lbg, ubg=np.inf, lbx=-30, ubx=30)
        status = solver.stats()["return_status"]
        zs = np.asarray(sol["x"]).ravel()
        gv, sc = (np.asarray(v).ravel() for v in self.check(zs))
        viol = float(np.max(np.maximum(self.need - gv, 0.0) / sc))
        feasible = viol <= FEASIBILITY_TOL
        gains = {k: float(np.exp(zs[i])) for i, k in enumerate(self.free)} if feasible else None
        return (FeasibilityResult(feasible=feasible, conditions=self.keys, solver_status=str(status),
                                  gains=gains,
                                  log_distance=float(np.linalg.norm(zs - self.z0)) if feasible else None,
                                  worst_violation=viol), zs)


def find_conflicts(plant: PlantParams, g0: DnismcoGains, *,
                   extremes: InertiaExtremes | None = None) -> dict[str, FeasibilityResult]:
    """For each evaluable condition, the search without it: the conditions whose removal makes
    the rest feasible are the ones in conflict."""
    ext = extremes if extremes is not None else inertia_extremes(plant)
    return {c.key: nearest_feasible(plant, g0, exclude=(c.key,), extremes=ext) for c in CONDITIONS if c.evaluable}


def gains_from_solution(g0: DnismcoGains, solution: dict[str, float]) -> DnismcoGains:
    """``g0`` with the uniform gains of ``solution`` (per-joint fields get the value on every
    joint; other fields from g0)."""
    n = g0.n
    change = {k: (float(v),) * n if declared(type(g0), k).kind.per_joint else float(v) for k, v in solution.items()}
    return replace(g0, **change)
