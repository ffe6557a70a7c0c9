"""The preliminary laws of Section 3.1: virtual control (23) and torque (25) with exact
knowledge of M, C, G, F, tau_d and exact dq_md, ddq_md.

The closed-loop state is x = [q; dq; qm; dqm; int_e; int_em] (6n,).  dq_md and ddq_md are
Lie derivatives of q_md along the plant's vector field (CasADi Jacobians); neither
depends on tau, so (25) is explicit.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from . import blocks as B
from .dnismco import LawMutation
from .params import DisturbanceParams, DnismcoGains, PlantParams, ReferenceParams
from .plant import build_plant
from .signals import build_disturbance, build_reference

__all__ = ["IdealClosedLoop", "build_ideal_closed_loop", "lie_derivative"]


def lie_derivative(expr: ca.SX, x: ca.SX, t: ca.SX, f: ca.SX) -> ca.SX:
    """d expr / dt along dx/dt = f(t, x): (d expr/dx) f + d expr/dt."""
    return ca.mtimes(ca.jacobian(expr, x), f) + ca.jacobian(expr, t)


@dataclass(frozen=True)
class IdealClosedLoop:
    """Expressions of the ideal-law closed loop over the symbols ``t`` and ``x``.

    ``sig`` holds e, de, s, Psi, qmd, dqmd, ddqmd, em, dem, sm, tau, M, and ``f`` is dx/dt.
    """

    n: int
    t: ca.SX
    x: ca.SX
    f: ca.SX
    sig: dict[str, ca.SX]


def build_ideal_closed_loop(plant: PlantParams, gains: DnismcoGains, reference: ReferenceParams,
                            disturbance: DisturbanceParams, *, mutation: LawMutation | None = None
                            ) -> IdealClosedLoop:
    """The plant (1)-(2) under (23) and (25) with the true model.

    ``mutation`` makes the law deliberately wrong (for showing that checks can fail).
    """
    mu = mutation if mutation is not None else LawMutation()
    n = plant.n
    model = build_plant(plant)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 6 * n)
    q, dq, qm, dqm = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:4 * n]
    int_e, int_em = x[4 * n:5 * n], x[5 * n:]
    qd, dqd, ddqd = build_reference(reference)(t)
    tau_d = build_disturbance(disturbance)(t)
    M, C, G, F = model.M(q), model.C(q, dq), model.G(q), model.F(dq)
    K = ca.DM(plant.stiffness)
    Jm = ca.DM(plant.motor_inertias)

    e = q - qd                                                         # (3)
    de = dq - dqd
    s = B.iss_surface(de, e, int_e, gains.k1, gains.k2)                # (5)
    Psi = mu.psi_scale * B.blf_psi(e, gains.ka)                        # (21)
    k2_law = mu.integral_gain_scale * gains.k2
    qmd = (mu.K1_sign * B.diag_times(gains.K1, -s) - Psi               # (23)
           + ca.mtimes(M, ddqd - gains.k1 * de - k2_law * e)
           + ca.mtimes(C, dqd - gains.k1 * e - k2_law * int_e) + F + G - tau_d) / K + qd

    ddq = ca.solve(M, K * (qm - q) + tau_d - ca.mtimes(C, dq) - G - F)  # (1)
    em = qm - qmd                                                      # (4)
    # Vector field without the torque: qmd and its first derivative do not depend on dqm,
    # so the dqm component (which needs tau) is never used by the Lie derivatives below.
    f_no_tau = ca.vertcat(dq, ddq, dqm, ca.SX.zeros(n), e, em)
    dqmd = lie_derivative(qmd, x, t, f_no_tau)
    ddqmd = lie_derivative(dqmd, x, t, f_no_tau)
    for expr, name in ((qmd, "qmd"), (dqmd, "dqmd")):
        if ca.depends_on(expr, dqm):
            raise AssertionError(f"{name} depends on dqm; the ideal torque would be implicit")

    dem = dqm - dqmd
    sm = B.iss_surface(dem, em, int_em, gains.k1, gains.k2)            # (6)
    tau = (B.diag_times(gains.K2, -sm) - em                            # (25)
           + Jm * (ddqmd - gains.k1 * dem - gains.k2 * em) + K * (qmd - qd))
    ddqm = (tau - K * (qm - q)) / Jm                                   # (2)
    f = ca.vertcat(dq, ddq, dqm, ddqm, e, em)
    sig = dict(e=e, de=de, s=s, Psi=Psi, qmd=qmd, dqmd=dqmd, ddqmd=ddqmd, em=em, dem=dem, sm=sm,
               tau=tau, M=M, int_e=int_e, int_em=int_em)
    return IdealClosedLoop(n=n, t=t, x=x, f=f, sig=sig)
