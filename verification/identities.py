"""Identities of the model that the Lyapunov steps rely on, checked with CasADi Jacobians."""

from __future__ import annotations

import casadi as ca
import numpy as np

from symbolic import PlantModel

from .checks import CheckResult
from .exact import ExactDraw
from .exact_record import exact_check

__all__ = ["SKEW_TOL", "skew_symmetry_check"]

#: dM/dt - 2C is exactly skew in exact arithmetic; sampled in doubles the residual relative
#: to |dM/dt| + 2|C| is a few ulp, so 1e-12 leaves three orders of margin.
SKEW_TOL = 1e-12


def skew_symmetry_check(plant: PlantModel, *, samples: int = 200, seed: int = 0,
                        box: float = np.pi, exact: "bool | ExactDraw" = False) -> CheckResult:
    """dM/dt - 2C(q, dq) is skew-symmetric (used in (19) and (58)).

    dM/dt = sum_i dM/dq_i dq_i is formed with a CasADi Jacobian of M(q).  The check first
    asks CasADi whether N + N^T, N = dM/dt - 2C, is structurally zero; if not, it evaluates
    max |N + N^T| / (|dM/dt| + 2|C|) at ``samples`` seeded random (q, dq) in [-box, box]^2n.
    ``exact``: instead N + N^T in rational arithmetic at random rational points
    (:func:`verification.exact.exact_check`, python-flint).
    """
    n = plant.n
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    M = plant.M(q)
    dMdt = ca.reshape(ca.mtimes(ca.jacobian(ca.vec(M), q), dq), n, n)
    C = plant.C(q, dq)
    N = dMdt - 2 * C
    sym = ca.simplify(N + N.T)
    name = f"skew symmetry of dM/dt - 2C (n = {n})"
    if exact:
        draw = exact if isinstance(exact, ExactDraw) else ExactDraw()
        return exact_check(name, "(19), (58)", ca.Function("fjrm_skew_exact", [q, dq], [N + N.T, dMdt, 2 * C]),
                           residual_outputs=(0,), scale_outputs=(1, 2), seed=draw.seed, points=draw.points,
                           prove=draw.prove)
    if all(sym[i, j].is_zero() for i in range(n) for j in range(n)):
        return CheckResult(name=name, equation="(19), (58)", method="structural zero (CasADi)",
                           residual=0.0, tolerance=0.0, passed=True)
    f = ca.Function("fjrm_skew_residual", [q, dq], [N + N.T, ca.norm_inf(dMdt) + 2 * ca.norm_inf(C)])
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        res, scale = f(rng.uniform(-box, box, n), rng.uniform(-box, box, n))
        worst = max(worst, float(np.abs(np.array(res)).max()) / max(float(scale), 1e-300))
    return CheckResult(name=name, equation="(19), (58)",
                       method=f"seeded sampling ({samples} points, seed {seed}, |q|,|dq| <= {box:.3g}), "
                              "residual relative to |dM/dt| + 2|C|",
                       residual=worst, tolerance=SKEW_TOL, passed=worst <= SKEW_TOL)
