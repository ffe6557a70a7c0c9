"""Is there a gain set that satisfies every evaluable condition at once?  (CasADi nlpsol/IPOPT)"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Sequence

import casadi as ca
import numpy as np

from symbolic import DnismcoGains, PlantParams, declared

from .conditions import (CONDITIONS, Condition, InertiaExtremes, condition_inputs, inertia_extremes,
                         plant_quantities, plant_symbols)

__all__ = ["STARTS", "FEASIBILITY_TOL", "FeasibilityResult", "free_gains", "nearest_feasible", "find_conflicts",
           "gains_from_solution", "DESIGN_SPAN", "DesignResult", "design_gains"]

#: A constraint counts as met when lhs - rhs >= -1e-7 relative to 1 + |lhs| + |rhs| (IPOPT's
#: default tolerance is 1e-8 on the scaled problem); strict conditions need margin > 1e-9.
FEASIBILITY_TOL = 1e-7
_STRICT_EPS = 1e-9


def free_gains(gains_type: type, n: int, conditions: Sequence[Condition] = CONDITIONS) -> tuple[str, ...]:
    """The gains the search varies: every runtime field of ``gains_type`` that some evaluable
    condition depends on (found from the expressions, in declaration order)."""
    sym = condition_inputs(gains_type, n)
    psym = plant_symbols(n)
    exprs = [ca.vertcat(*(ca.SX(v) for v in c.build(sym, psym))) for c in conditions
             if c.evaluable and c.build is not None]
    return tuple(k for k, v in sym.items() if any(ca.depends_on(e, v) for e in exprs))


@dataclass(frozen=True)
class FeasibilityResult:
    """Outcome of the search over one factor per gain (the joint ratios of g0 kept), nearest to g0
    in log distance; ``gains`` holds each gain's geometric mean over the joints."""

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


def _ratios(g0: DnismcoGains, name: str, n: int) -> np.ndarray:
    """Each joint's value of gain ``name`` in ``g0`` over their geometric mean (all 1 for a
    uniform or scalar gain), (size,)."""
    v = np.atleast_1d(np.asarray(getattr(g0, name), dtype=float))
    v = v if v.size == declared(type(g0), name).kind.size(n) else np.full(declared(type(g0), name).kind.size(n), v[0])
    return v / np.exp(np.mean(np.log(v)))


def _start(g0: DnismcoGains, names: tuple[str, ...]) -> dict[str, float]:
    """The starting value of each free gain: its geometric mean over the joints."""
    return {k: float(np.exp(np.mean(np.log(np.atleast_1d(getattr(g0, k)))))) for k in names}


#: Starting points of the multi-start search, as overrides of g0 (the problem is not convex:
#: from g0 alone IPOPT stops at a point of local infeasibility).
STARTS = tuple({"zeta1": z1, "zeta2": z2, "eta_C": eta, "eta_G": eta, "Lambda": lam}
               for z1 in (None, 1e-3) for z2 in (None, 1e4) for eta in (None, 0.05) for lam in (None, 0.1))


def nearest_feasible(plant: PlantParams, g0: DnismcoGains, *, exclude: tuple[str, ...] = (),
                     extremes: InertiaExtremes | None = None,
                     conditions: Sequence[Condition] = CONDITIONS) -> FeasibilityResult:
    """Minimise sum (ln g - ln g0)^2 subject to every evaluable condition not in ``exclude``.

    The problem is not convex (from g0 alone IPOPT can stop at a point of local
    infeasibility), so it runs in two stages from each of :data:`STARTS`: first a pure
    feasibility problem, then, from a feasible point, the distance to g0.  The feasible
    solution nearest to g0 is kept; a run that never finds a feasible point reports the
    smallest violation it reached.
    """
    prob = _Problem(plant, g0, exclude, extremes, conditions)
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
                 extremes: InertiaExtremes | None, conditions: Sequence[Condition] = CONDITIONS) -> None:
        n = plant.n
        pl = plant_quantities(plant, extremes)
        self.free = free_gains(type(g0), n, conditions)
        self.z = ca.SX.sym("z", len(self.free))
        # One factor per gain: z_i the log of its geometric mean over the joints, each joint's
        # value that times its ratio in g0 (the start's joint ratios kept: a per-joint K1 scaled
        # to each link's inertia stays so; uniform gains stay uniform)
        sym = {k: ca.DM(_ratios(g0, k, n)) * ca.exp(self.z[i]) for i, k in enumerate(self.free)}
        self.start0 = _start(g0, self.free)
        self.z0 = np.log([self.start0[k] for k in self.free])
        keys, g_list, margins, lbg, rel, entry_keys = [], [], [], [], [], []
        for c in conditions:
            if not c.evaluable or c.build is None or c.key in exclude:
                continue
            lhs, rhs = (ca.SX(v) for v in c.build(sym, {k: ca.DM(np.atleast_1d(v)) for k, v in pl.items()}))
            m = max(lhs.numel(), rhs.numel())     # per-joint conditions: one constraint per entry
            lhs = lhs if lhs.numel() == m else ca.repmat(lhs, m, 1)
            rhs = rhs if rhs.numel() == m else ca.repmat(rhs, m, 1)
            keys.append(c.key)
            for j in _distinct_entries(self.z, lhs - rhs):
                entry_keys.append(c.key)
                # asinh keeps the sign of lhs - rhs and compresses its range (65.3 spans 1e11
                # near zeta = 1e-4); the check uses the margin itself.
                g_list.append(ca.asinh(lhs[j] - rhs[j]))
                margins.append(lhs[j] - rhs[j])
                lbg.append(float(np.arcsinh(_STRICT_EPS)) if c.strict else 0.0)
                rel.append(1 + ca.fabs(lhs[j]) + ca.fabs(rhs[j]))
        self.keys = tuple(keys)
        self.lbg = lbg
        self.margins, self.rel = ca.vertcat(*margins), ca.vertcat(*rel)
        self.entry_keys = tuple(entry_keys)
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
    """``g0`` with the gains of ``solution`` (each a geometric mean over the joints: a per-joint
    field gets it times each joint's ratio in g0; other fields from g0)."""
    n = g0.n
    change = {k: tuple(float(v) * _ratios(g0, k, n)) if declared(type(g0), k).kind.per_joint else float(v)
              for k, v in solution.items()}
    return replace(g0, **change)


@dataclass(frozen=True)
class DesignResult:
    """The gain designer's outcome: gains (one factor each on the start's per-joint values, the
    geometric means in ``gains``) maximising the smallest normalised margin
    (lhs - rhs)/(1 + |lhs| + |rhs|) over the imposed conditions."""

    conditions: tuple[str, ...]          # the condition keys imposed
    dropped: tuple[str, ...]
    span: float                          # each gain within this factor of the starting set
    gains: dict[str, float]              # the free gains at the best point found
    smallest_margin: float               # the smallest normalised margin there (>= 0: all hold)
    hardest: str                         # the condition that sets it
    solver_status: str
    starts: int

    @property
    def exists(self) -> bool:
        """Whether the gains meet every imposed condition (the smallest margin >= 0)."""
        return self.smallest_margin >= -FEASIBILITY_TOL

    def as_dict(self) -> dict:
        return {**asdict(self), "exists": self.exists}


#: The designer keeps each gain within this factor of the starting set (both ways): the
#: normalised margins saturate at 1 as gains grow, so without a box they run to 1e13.
DESIGN_SPAN = 1e8
#: Weight of the squared log distance to the starting set in the designer's objective: among
#: gain sets with (nearly) the same smallest margin, the nearest one.
DESIGN_PULL = 1e-4


def design_gains(plant: PlantParams, g0: DnismcoGains, *, drop: tuple[str, ...] = (),
                 extremes: InertiaExtremes | None = None, span: float = DESIGN_SPAN,
                 conditions: Sequence[Condition] = CONDITIONS) -> DesignResult:
    """Gains (one factor each on ``g0``'s per-joint values, their joint ratios kept) that maximise the smallest normalised margin
    t = min_i (lhs_i - rhs_i)/(1 + |lhs_i| + |rhs_i|) over the evaluable conditions not in
    ``drop`` (every distinct per-joint entry), each gain within a factor ``span`` of ``g0``'s.

    Two stages, IPOPT: :func:`nearest_feasible` (multi-start) finds a point where every imposed
    condition holds, or reports none exists; from there (or from the least-violating point)
    maximise t - DESIGN_PULL |ln g - ln g0|^2 / dim.  The normalised margin is flat far from
    feasibility, which is why the first stage works on asinh(lhs - rhs) instead."""
    prob = _Problem(plant, g0, drop, extremes, conditions)
    lo, hi = prob.z0 - np.log(span), prob.z0 + np.log(span)
    first = nearest_feasible(plant, g0, exclude=drop, extremes=extremes, conditions=conditions)
    z_start = (np.log([first.gains[k] for k in prob.free]) if first.gains is not None else prob.z0)
    t = ca.SX.sym("t")
    x = ca.vertcat(prob.z, t)
    norm = prob.margins / prob.rel
    opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": 2000}
    f = -t + DESIGN_PULL * ca.sumsqr(prob.z - prob.z0) / prob.z.numel()
    solver = ca.nlpsol("fjrm_design", "ipopt", {"x": x, "f": f, "g": norm - t}, opts)
    score = ca.Function("fjrm_design_score", [prob.z], [norm])
    z0 = np.clip(z_start, lo, hi)
    t0 = float(np.min(np.asarray(score(z0)).ravel()))
    sol = solver(x0=np.concatenate([z0, [t0]]), lbg=0.0, ubg=np.inf, lbx=[*lo, -1.0], ubx=[*hi, 1.0])
    zs = np.asarray(sol["x"]).ravel()[:-1]
    vals = np.asarray(score(zs)).ravel()
    if np.min(vals) < t0:             # IPOPT did worse than its start: keep the start
        zs, vals = z0, np.asarray(score(z0)).ravel()
    k = int(np.argmin(vals))
    return DesignResult(conditions=prob.keys, dropped=tuple(drop), span=span,
                        gains={name: float(np.exp(zs[i])) for i, name in enumerate(prob.free)},
                        smallest_margin=float(vals[k]), hardest=prob.entry_keys[k],
                        solver_status=str(solver.stats()["return_status"]), starts=len(STARTS))
