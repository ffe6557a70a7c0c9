"""The n-link flexible-joint robot, eq. (1)-(2), built symbolically on either rigid-body model
(:mod:`symbolic.rigid_body`): Spong's model, M(q) ddq + C(q, dq) dq + G(q) + F = K (qm - q) +
tau_d and Jm ddqm + K (qm - q) = tau, the rotor inertia on the motor side.

The planar chain (:class:`~symbolic.params.PlantParams`): M(q) from the point-mass
kinematics (mass m_k at the tip of link k) plus the link inertia J_k on the k-th diagonal
entry; C(q, dq) from the Christoffel symbols of M (CasADi Jacobians); G(q) from the gradient
of the potential.  For n = 2 these reduce to the Section 4 formulas (checked in the tests).
A URDF arm (:class:`~symbolic.params.ArmParams`): M by CRBA, C dq + G by RNEA, the
accelerations by an unrolled L^T D L solve, C (for the Lyapunov checks) by Christoffel.

Measured plant state y = [q; dq; qm; dqm] in R^{4n}.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .declare import RecordSymbols, declarations
from .params import ArmParams, PlantParams
# the planar chain's M, C and U are the rigid-body model's (symbolic/rigid_body.py), re-exported here
from .rigid_body import coriolis_matrix_expr, mass_matrix_expr, potential_expr, solve_spd

__all__ = ["PlantModel", "build_plant", "build_plant_ode_uncertain", "split_state", "mass_matrix_expr", "coriolis_matrix_expr",
           "potential_expr"]


def split_state(y: ca.SX, n: int) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Split y = [q; dq; qm; dqm] (4n,) into its four n-blocks."""
    return y[0:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n]


@dataclass(frozen=True)
class PlantModel:
    """Named CasADi Functions of one plant parameter set.

    Attributes
    ----------
    params : PlantParams
    M : Function ``fjrm_plant_M(q) -> M`` (n,) -> (n, n), eq. (1).
    C : Function ``fjrm_plant_C(q, dq) -> C`` -> (n, n), eq. (1).
    G : Function ``fjrm_plant_G(q) -> G`` -> (n,), eq. (1).
    F : Function ``fjrm_plant_F(dq) -> F`` -> (n,), friction 0.2 sign(dq) in Section 4.
    ode : Function ``fjrm_plant_ode(y, tau, tau_d) -> dy``, eq. (1)-(2), y (4n,).
    energy : Function ``fjrm_plant_energy(y) -> E``: link and motor kinetic, spring and
        gravity energy [J]; conserved when tau = 0, F = 0, tau_d = 0.
    """

    params: PlantParams | ArmParams
    M: ca.Function
    C: ca.Function
    G: ca.Function
    F: ca.Function
    ode: ca.Function
    energy: ca.Function

    @property
    def n(self) -> int:
        return self.params.n


def _plant_expressions(p, q: ca.SX, dq: ca.SX, qm: ca.SX, dqm: ca.SX, tau: ca.SX, tau_d: ca.SX,
                       record: PlantParams | ArmParams | None = None) -> dict:
    """M, C, G, F, dy and the energy of (1)-(2); ``p`` may hold expressions for the uncertain
    fields (runtime plant parameters), ``record`` is the plant record of its structure (default
    ``p`` itself)."""
    rec = p if record is None else record
    if isinstance(rec, ArmParams):
        return _arm_expressions(rec, p, q, dq, qm, dqm, tau, tau_d)
    M = mass_matrix_expr(p, q)
    C = coriolis_matrix_expr(M, q, dq)
    U = potential_expr(p, q)
    G = ca.gradient(U, q)
    F = p.friction * ca.sign(dq)
    K = ca.diag(ca.DM(p.stiffness))
    Jm = ca.diag(ca.DM(p.motor_inertias))
    spring = ca.mtimes(K, qm - q)
    ddq = ca.solve(M, spring + tau_d - ca.mtimes(C, dq) - G - F)      # (1)
    ddqm = (tau - spring) / ca.DM(p.motor_inertias)                    # (2), Jm diagonal
    energy = (0.5 * ca.dot(dq, ca.mtimes(M, dq)) + 0.5 * ca.dot(dqm, ca.mtimes(Jm, dqm))
              + 0.5 * ca.dot(qm - q, spring) + U)
    return {"M": M, "C": C, "G": G, "F": F, "dy": ca.vertcat(dq, ddq, dqm, ddqm), "energy": energy}


def _arm_expressions(rec: ArmParams, p, q: ca.SX, dq: ca.SX, qm: ca.SX, dqm: ca.SX, tau: ca.SX,
                     tau_d: ca.SX) -> dict:
    """(1)-(2) of a URDF arm: the link side by CRBA (M) and RNEA (h = C dq + G), solved by
    L^T D L; C by Christoffel (only the Lyapunov checks read it)."""
    links = rec.links(p)
    M = links.mass_matrix(q)
    h = links.bias(q, dq)
    G = links.gravity_torque(q)
    F = ca.DM(rec.friction) * ca.sign(dq)
    spring = ca.DM(rec.stiffness) * (qm - q)
    ddq = solve_spd(M, spring + tau_d - h - F)                          # (1)
    ddqm = (tau - spring) / ca.DM(rec.motor_inertias)                  # (2), Jm diagonal
    energy = (0.5 * ca.dot(dq, ca.mtimes(M, dq)) + 0.5 * ca.dot(dqm, ca.DM(rec.motor_inertias) * dqm)
              + 0.5 * ca.dot(qm - q, spring) + links.potential_energy(q))
    return {"M": M, "C": coriolis_matrix_expr(M, q, dq), "G": G, "F": F, "dy": ca.vertcat(dq, ddq, dqm, ddqm),
            "energy": energy}


def build_plant(p: PlantParams | ArmParams) -> PlantModel:
    """Build the plant Functions of eq. (1)-(2) for parameters ``p``."""
    n = p.n
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    qm = ca.SX.sym("qm", n)
    dqm = ca.SX.sym("dqm", n)
    tau = ca.SX.sym("tau", n)
    tau_d = ca.SX.sym("tau_d", n)
    y = ca.vertcat(q, dq, qm, dqm)
    ex = _plant_expressions(p, q, dq, qm, dqm, tau, tau_d)
    return PlantModel(
        params=p,
        M=ca.Function("fjrm_plant_M", [q], [ex["M"]], ["q"], ["M"]),
        C=ca.Function("fjrm_plant_C", [q, dq], [ex["C"]], ["q", "dq"], ["C"]),
        G=ca.Function("fjrm_plant_G", [q], [ex["G"]], ["q"], ["G"]),
        F=ca.Function("fjrm_plant_F", [dq], [ex["F"]], ["dq"], ["F"]),
        ode=ca.Function("fjrm_plant_ode", [y, tau, tau_d], [ex["dy"]], ["y", "tau", "tau_d"], ["dy"]),
        energy=ca.Function("fjrm_plant_energy", [y], [ex["energy"]], ["y"], ["E"]),
    )


def build_plant_ode_uncertain(p: PlantParams | ArmParams) -> ca.Function:
    """``fjrm_plant_ode_u(y, tau, tau_d, theta) -> dy``, eq. (1)-(2) with the plant's uncertain
    fields (``p.UNCERTAIN``: the tip masses and link inertias of a planar chain, the per-link
    mass and inertia factors of an arm) as a runtime input theta (2n,); the other parameters
    are ``p``'s.  One compiled simulator then serves every sample of a sweep."""
    n = p.n
    q, dq, qm, dqm = (ca.SX.sym(k, n) for k in ("q", "dq", "qm", "dqm"))
    tau = ca.SX.sym("tau", n)
    tau_d = ca.SX.sym("tau_d", n)
    theta = ca.SX.sym("theta", 2 * n)
    first, second = p.UNCERTAIN
    like = RecordSymbols({**{k: getattr(p, k) for k, _ in declarations(p)}, first: theta[:n],
                          second: theta[n:]}, n)
    dy = _plant_expressions(like, q, dq, qm, dqm, tau, tau_d, record=p)["dy"]
    return ca.Function("fjrm_plant_ode_u", [ca.vertcat(q, dq, qm, dqm), tau, tau_d, theta], [dy],
                       ["y", "tau", "tau_d", "theta"], ["dy"])
