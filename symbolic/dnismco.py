"""DNISMCO: the paper's controller, assembled from the blocks of :mod:`symbolic.blocks`.

Internal state xi (blocks in this order):

- ``int_e`` (n): int_0^t e, for the ISS (5);
- ``int_em`` (n): int_0^t e_m, for the ISS (6);
- ``W_C`` (n*n*l): RBFNN weights of C_NN, (38), updated by (41);
- ``W_G`` (n*l): RBFNN weights of G_NN, (39), updated by (42);
- ``p`` (n): DO state, (46)-(47);
- ``a`` (n): FOF1 state, (33)-(34), whose derivative estimates dq_md;
- ``b`` (n): FOF2 state, (35)-(36), whose derivative estimates ddq_md.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from . import blocks as B
from .controller import Controller, StateLayout
from .params import DnismcoGains, ParameterError, PlantParams, ReferenceParams
from .plant import build_plant, split_state
from .signals import build_reference

__all__ = ["build_dnismco", "dnismco_layout", "DNISMCO_SIGNALS"]

#: Names of the outputs of ``fjrm_dnismco_signals``, in order.
DNISMCO_SIGNALS = ("qd", "dqd", "ddqd", "e", "de", "s", "Psi", "qmd", "dqmd_hat", "ddqmd_hat",
                   "em", "dem", "sm", "Delta_hat", "tauD_hat", "C_NN", "G_NN", "r", "dqr", "tau")


def dnismco_layout(n: int, nodes: int) -> StateLayout:
    """State layout of DNISMCO for n joints and l = ``nodes`` RBF nodes."""
    return StateLayout(blocks=(("int_e", n), ("int_em", n), ("W_C", n * n * nodes),
                               ("W_G", n * nodes), ("p", n), ("a", n), ("b", n)))


def _check_dims(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams) -> None:
    n = nominal.n
    if gains.n != n:
        raise ParameterError(f"DnismcoGains: has {gains.n} joints, expected {n} (the plant's)")
    if reference.n != n:
        raise ParameterError(f"ReferenceParams: has {reference.n} joints, expected {n} (the plant's)")


@dataclass(frozen=True)
class _Laws:
    """Every DNISMCO signal as an expression of (t, y, xi)."""

    sig: dict[str, ca.SX]
    dxi: ca.SX


def _laws(nominal: PlantParams, g: DnismcoGains, reference: ReferenceParams,
          t: ca.SX, y: ca.SX, xi: ca.SX) -> _Laws:
    n = nominal.n
    layout = dnismco_layout(n, g.nodes)
    x = layout.split(xi)
    q, dq, qm, dqm = split_state(y, n)
    qd, dqd, ddqd = build_reference(reference)(t)
    M_no = build_plant(nominal).M(q)
    K = ca.DM(nominal.stiffness)
    Jm = ca.DM(nominal.motor_inertias)

    e = q - qd                                                      # (3)
    de = dq - dqd
    s = B.iss_surface(de, e, x["int_e"], g.k1, g.k2)                # (5)
    Psi = B.blf_psi(e, g.ka)                                        # (21)

    h_C = B.rbf_basis(ca.vertcat(q, dq), B.rbf_centres(2 * n, g.nodes, g.centre_span), g.b)
    h_G = B.rbf_basis(q, B.rbf_centres(n, g.nodes, g.centre_span), g.b)
    C_NN = B.rbfnn_C_matrix(x["W_C"], h_C, n)                       # (12), (38)
    G_NN = B.rbfnn_G_vector(x["W_G"], h_G, n)                       # (13), (39)

    Delta_hat = B.do_estimate(x["p"], dq, g.Ko)                     # (46)
    tauD_hat = B.do_torque(M_no, Delta_hat)                         # (48)

    qmd = (B.diag_times(g.K1, -s) - Psi                             # (49)
           + ca.mtimes(M_no, ddqd - g.k1 * de - g.k2 * e)
           + ca.mtimes(C_NN, dqd - g.k1 * e - g.k2 * x["int_e"])
           + G_NN - tauD_hat) / K + qd

    dqmd_hat = B.first_order_filter_derivative(x["a"], qmd, g.zeta1)        # (33)
    ddqmd_hat = B.first_order_filter_derivative(x["b"], dqmd_hat, g.zeta2)  # (35)

    em = qm - qmd                                                   # (4)
    dem = dqm - dqmd_hat
    sm = B.iss_surface(dem, em, x["int_em"], g.k1, g.k2)            # (6)
    tau = (B.diag_times(g.K2, -sm) - em                             # (25) with filter estimates
           + Jm * (ddqmd_hat - g.k1 * dem - g.k2 * em) + K * (qmd - qd))

    r = B.nn_auxiliary_r(de, e, g.Lambda)                           # (43)
    dqr = B.nn_reference_velocity(dqd, e, g.Lambda)                 # (44)
    dW_C = B.rbfnn_C_update(x["W_C"], h_C, dqr, r, g.gamma_C, g.eta_C)   # (41)
    dW_G = B.rbfnn_G_update(x["W_G"], h_G, r, g.gamma_G, g.eta_G)        # (42)
    nominal_accel = ca.solve(M_no, K * (qm - q) - ca.mtimes(C_NN, dq) - G_NN)   # (45)
    dp = B.do_state_derivative(Delta_hat, nominal_accel, g.Ko)      # (47)

    sig = dict(qd=qd, dqd=dqd, ddqd=ddqd, e=e, de=de, s=s, Psi=Psi, qmd=qmd, dqmd_hat=dqmd_hat,
               ddqmd_hat=ddqmd_hat, em=em, dem=dem, sm=sm, Delta_hat=Delta_hat, tauD_hat=tauD_hat,
               C_NN=ca.reshape(C_NN.T, n * n, 1), G_NN=G_NN, r=r, dqr=dqr, tau=tau)
    dxi = ca.vertcat(e, em, dW_C, dW_G, dp, dqmd_hat, ddqmd_hat)
    return _Laws(sig=sig, dxi=dxi)


def build_dnismco(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams) -> Controller:
    """Build DNISMCO: virtual control (49), torque (25), updates (41)-(42), DO (46)-(48),
    filters (33)-(36), behind the :class:`~symbolic.controller.Controller` interface.

    Parameters
    ----------
    nominal : PlantParams
        The model the controller knows: M_no, K and Jm are taken from it.
    gains : DnismcoGains
    reference : ReferenceParams
        The desired trajectory q_d(t), known to the controller.

    Returns
    -------
    Controller
        Functions ``fjrm_dnismco_init``, ``fjrm_dnismco_output``, ``fjrm_dnismco_dynamics``,
        ``fjrm_dnismco_signals``.
    """
    _check_dims(nominal, gains, reference)
    n = nominal.n
    layout = dnismco_layout(n, gains.nodes)
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 4 * n)
    xi = ca.SX.sym("xi", layout.size)
    laws = _laws(nominal, gains, reference, t, y, xi)

    output = ca.Function("fjrm_dnismco_output", [t, y, xi], [laws.sig["tau"]], ["t", "y", "xi"], ["tau"])
    dynamics = ca.Function("fjrm_dnismco_dynamics", [t, y, xi], [laws.dxi], ["t", "y", "xi"], ["dxi"])
    signals = ca.Function("fjrm_dnismco_signals", [t, y, xi], [laws.sig[k] for k in DNISMCO_SIGNALS],
                          ["t", "y", "xi"], list(DNISMCO_SIGNALS))

    # Initial state: integrals and weights zero (Section 4), p(0) = -Ko dq(0), a(0) = qmd(0)
    # (34), b(0) = dqmd_hat(0) (36), which is then exactly 0.
    t0 = ca.SX.sym("t0")
    y0 = ca.SX.sym("y0", 4 * n)
    _, dq0, _, _ = split_state(y0, n)
    partial = ca.vertcat(ca.SX.zeros(2 * n + n * n * gains.nodes + n * gains.nodes),
                         B.do_initial_state(dq0, gains.Ko), ca.SX.zeros(2 * n))
    qmd0 = signals(t0, y0, partial)[DNISMCO_SIGNALS.index("qmd")]
    with_a = ca.vertcat(partial[:layout.slice("a").start], qmd0, ca.SX.zeros(n))
    dqmd0 = signals(t0, y0, with_a)[DNISMCO_SIGNALS.index("dqmd_hat")]
    xi0 = ca.vertcat(with_a[:layout.slice("b").start], dqmd0)
    init = ca.Function("fjrm_dnismco_init", [t0, y0], [xi0], ["t0", "y0"], ["xi0"])

    return Controller(name="dnismco", n=n, layout=layout, init=init, output=output,
                      dynamics=dynamics, signals=signals)
