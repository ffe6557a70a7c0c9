"""The chain's remaining steps as printed (issue 25): (68)-(70), (59)-(61), the V2 part of
(62)-(64), and (77)-(78), each with the paper's lumped uncertainty tau_D of (37).

With the ideal weights W* (constants; the identities hold for any, so they are drawn at random)
the paper's approximation errors are *defined* by (10)-(11):
eps_C = C - W*_C (x) h_C and eps_G = G - W*_G (x) h_G, with W~ = W^ - W* and the basis by the
plain formula (7)-(9); then (37) is (1) rewritten, with
tau_D = tau_d - F - Delta M ddq - eps_C dq - eps_G and Delta M = M - M_no, and
tau~_D = tau^_D - tau_D (54).  C_NN and G_NN are formed here from the weights in the state,
never read from the controller, so that a wrong assembly of C_NN in the law (the mutation "C_NN
transposed") shows: the r-part of dV_NN/dt checked by :func:`~verification.lyapunov_chain.check_nn_update`
is the skew-symmetry identity again and cannot see it.

Every time derivative is a Lie derivative along the closed loop; the sampling box and the
tolerance are those of :mod:`verification.lyapunov`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from symbolic import Controller, ScenarioParams, build_disturbance, build_plant, build_reference
from symbolic.ideal import lie_derivative

from .exact import ExactDraw  # noqa: F401  (the type of ``exact``)
from .checks import CheckResult, not_checked
from .lyapunov import SAMPLES, SEED, _closed_loop, _controller_sampler, _evaluate, _Identity, _Loop, _rhs26, _V2, worse
from .lyapunov_chain import _bases, _weights

__all__ = ["check_plant_in_r", "check_r_dynamics", "check_v_nn_expanded", "check_filter_steps",
           "check_v2_expanded", "check_do_steps", "chain_step_checks", "CHAIN_STEPS", "STEP_ERRORS",
           "guarded"]


@dataclass(frozen=True)
class _Paper:
    """The quantities of the paper's analysis along the closed loop (module docstring)."""

    L: _Loop
    q: ca.SX
    dq: ca.SX
    ddq: ca.SX
    e: ca.SX
    de: ca.SX
    dde: ca.SX
    int_e: ca.SX
    qd: ca.SX
    dqd: ca.SX
    ddqd: ca.SX
    M: ca.SX
    M_no: ca.SX
    C: ca.SX
    G: ca.SX
    F: ca.SX
    tau_d: ca.SX
    C_NN: ca.SX
    G_NN: ca.SX
    Wt_C_h: ca.SX      # W~_C (x) h_C (n, n)
    Wt_G_h: ca.SX      # W~_G (x) h_G (n,)
    eps_C: ca.SX
    eps_G: ca.SX
    tau_D: ca.SX       # (37)
    tau_hat: ca.SX     # (48)
    Delta_hat: ca.SX   # (46)
    layout: object     # the controller's state layout


def _networks(W: ca.SX, h: ca.SX, rows: int, cols: int) -> ca.SX:
    """(W (x) h)_ij = W_ij^T h, the block (i, j) of W at offset (i cols + j) l (38)-(39)."""
    l = h.numel()
    out = ca.SX(rows, cols)
    for i in range(rows):
        for j in range(cols):
            k = (i * cols + j) * l
            out[i, j] = ca.dot(W[k:k + l], h)
    return out


def _paper(scenario: ScenarioParams, controller: Controller, seed: int) -> _Paper:
    L = _closed_loop(scenario, controller)
    n = scenario.n
    q, dq = L.y[:n], L.y[n:2 * n]
    qd, dqd, ddqd = build_reference(scenario.reference)(L.t)
    plant = build_plant(scenario.actual)
    M, C, G, F = plant.M(q), plant.C(q, dq), plant.G(q), plant.F(dq)
    M_no = scenario.nominal.links().mass_matrix(q)
    ddq = L.f[n:2 * n]
    W_C, W_G = _weights(controller, L)
    rng = np.random.default_rng(seed + 37)
    Wc_star = ca.DM(rng.uniform(-1, 1, W_C.numel()))
    Wg_star = ca.DM(rng.uniform(-1, 1, W_G.numel()))
    h_C, h_G = _bases(scenario, q, dq)
    C_NN, G_NN = _networks(W_C, h_C, n, n), _networks(W_G, h_G, n, 1)
    Cs, Gs = _networks(Wc_star, h_C, n, n), _networks(Wg_star, h_G, n, 1)
    eps_C, eps_G = C - Cs, G - Gs                                                # (10)-(11)
    tau_d = build_disturbance(scenario.disturbance)(L.t)
    tau_D = tau_d - F - ca.mtimes(M - M_no, ddq) - ca.mtimes(eps_C, dq) - eps_G   # (37)
    Delta_hat = L.xi[controller.layout.slice("p")] + ca.DM(scenario.gains.Ko) * dq   # (46)
    return _Paper(L=L, q=q, dq=dq, ddq=ddq, e=q - qd, de=dq - dqd, dde=ddq - ddqd,
                  int_e=L.xi[controller.layout.slice("int_e")], qd=qd, dqd=dqd, ddqd=ddqd, M=M, M_no=M_no, C=C, G=G,
                  F=F, tau_d=tau_d, C_NN=C_NN, G_NN=G_NN, Wt_C_h=C_NN - Cs, Wt_G_h=G_NN - Gs, eps_C=eps_C,
                  eps_G=eps_G, tau_D=tau_D, tau_hat=ca.mtimes(M_no, Delta_hat), Delta_hat=Delta_hat,
                  layout=controller.layout)


def _r(scenario: ScenarioParams, P: _Paper):
    Lam = ca.DM(scenario.gains.Lambda)
    r = -P.de - Lam * P.e                                                         # (43)
    dqr = P.dqd - Lam * P.e                                                       # (44)
    return Lam, r, dqr


def _run(name: str, eq: str, P: _Paper, lhs, terms, scenario, controller, samples, seed,
         exact: "bool | ExactDraw" = False) -> CheckResult:
    return _evaluate(name, eq, _Identity(P.L.t, P.L.x, lhs, terms), _controller_sampler(scenario, controller),
                     samples=samples, seed=seed, exact=exact)


def check_plant_in_r(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                     seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """(68): M (ddq_r - dr/dt) + C (dq_r - r) + G + F = K (q_md + e_m - q_d - e) + tau_d, the plant
    (1) in r and dq_r.  A plant identity: it holds for any law (no mutation can fail it)."""
    P = _paper(scenario, controller, seed)
    Lam, r, dqr = _r(scenario, P)
    dr = lie_derivative(r, P.L.x, P.L.t, P.L.f)
    ddqr = P.ddqd - Lam * P.de
    n = scenario.n
    K = ca.DM(scenario.actual.stiffness)
    qmd = P.L.sig["qmd"]
    em = P.L.y[2 * n:3 * n] - qmd
    lhs = ca.mtimes(P.M, ddqr - dr) + ca.mtimes(P.C, dqr - r) + P.G + P.F
    rhs = K * (qmd + em - P.qd - P.e) + P.tau_d
    return _worst_joint([_run(f"(68), joint {i + 1}", "(43), (44), (68)", P, lhs[i], [rhs[i]], scenario, controller,
                              samples, seed, exact) for i in range(n)], "the plant (1) in r, dq_r as printed in (68)")


def _worst_joint(rows: list[CheckResult], name: str) -> CheckResult:
    w = rows[0]
    for r in rows[1:]:
        if worse(r, w):
            w = r
    return CheckResult(name=name, equation=w.equation, method=w.method + "; worst joint", residual=w.residual,
                       tolerance=w.tolerance, passed=all(r.passed for r in rows))


def _r_dynamics_terms(scenario: ScenarioParams, P: _Paper) -> list[ca.SX]:
    """The right side of (69), term by term (vectors)."""
    g = scenario.gains
    Lam, r, dqr = _r(scenario, P)
    n = scenario.n
    K = ca.DM(scenario.actual.stiffness)
    em = P.L.y[2 * n:3 * n] - P.L.sig["qmd"]
    dM = P.M - P.M_no
    s = P.de + g.k1 * P.e + g.k2 * P.int_e
    Psi = P.e / (ca.DM(g.ka) ** 2 - P.e ** 2)                                     # (21)
    tt = P.tau_hat - P.tau_D
    return [-ca.mtimes(dM, P.dde), -ca.mtimes(dM, Lam * P.de), -ca.mtimes(P.eps_C, P.de),
            -ca.mtimes(P.eps_C, Lam * P.e), ca.DM(g.K1) * s, Psi, -ca.mtimes(P.Wt_C_h, dqr), -P.Wt_G_h,
            -ca.mtimes(P.M_no, Lam * P.de - g.k1 * P.de - g.k2 * P.e),
            -ca.mtimes(P.C_NN, Lam * P.e - g.k1 * P.e - g.k2 * P.int_e), -K * (em - P.e), tt]


def check_r_dynamics(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                     seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """(69) as printed, with tau_D of (37): M dr/dt + C r = -dM dde - dM Lambda de - eps_C de
    - eps_C Lambda e + K1 s + Psi - W~_C (x) h_C dq_r - W~_G (x) h_G - M_no (Lambda de - k1 de
    - k2 e) - C_NN (Lambda e - k1 e - k2 int e) - K (e_m - e) + tau~_D (the law (49) in (68))."""
    P = _paper(scenario, controller, seed)
    _, r, _ = _r(scenario, P)
    dr = lie_derivative(r, P.L.x, P.L.t, P.L.f)
    lhs = ca.mtimes(P.M, dr) + ca.mtimes(P.C, r)
    terms = _r_dynamics_terms(scenario, P)
    rows = [_run(f"(69), joint {i + 1}", "(49), (68), (69)", P, lhs[i], [t[i] for t in terms], scenario, controller,
                 samples, seed, exact) for i in range(scenario.n)]
    return _worst_joint(rows, "M dr/dt + C r as printed in (69), tau_D of (37)")


def _v_nn_terms(g, M, r, e, Lam, K, w, s, *, dM_mixed, dM_dde, dM_eps_de, C_sigma_v, eps_lam_e, psi, tt, Wt_C, W_C,
                Wt_G, W_G) -> list[ca.SX]:
    """The terms of (70), given its vector factors (:func:`check_v_nn_expanded` along the loop;
    verification/young.py's step (70) -> (71) with them free): w = e_m - e, dM_mixed =
    Delta M (Lambda de - k1 de - k2 e), dM_dde = Delta M dde, dM_eps_de = (Delta M Lambda + eps_C) de,
    C_sigma_v = (C - sigma_C) v, eps_lam_e = eps_C Lambda e, W^ = W~ + W*."""
    return [-ca.dot(r, ca.mtimes(M, (g.k1 - Lam) * r)), -ca.dot(r, ca.mtimes(M, g.k1 * Lam * e)),
            ca.dot(r, ca.mtimes(M, Lam ** 2 * e) + g.k2 * ca.mtimes(M, e)), ca.dot(r, dM_mixed), -ca.dot(r, K * w),
            ca.dot(r, ca.DM(g.K1) * s), -ca.dot(r, dM_dde), -ca.dot(r, dM_eps_de), -ca.dot(r, C_sigma_v),
            -ca.dot(r, eps_lam_e), ca.dot(r, psi), ca.dot(r, tt), -g.eta_C * ca.dot(Wt_C, W_C),
            -g.eta_G * ca.dot(Wt_G, W_G)]


def check_v_nn_expanded(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                        seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """(70) as printed: dV_NN/dt along the closed loop (V_NN of (56), the update laws (41)-(42)
    in the state) equals -r^T M (k1 I - Lambda) r - r^T M k1 Lambda e + r^T (M Lambda^2 + k2 M) e
    + r^T dM (Lambda de - k1 de - k2 e) - r^T K (e_m - e) + r^T K1 s - r^T dM dde
    - r^T (dM Lambda + eps_C) de - r^T (C - sigma_C)(Lambda e - k1 e - k2 int e) - r^T eps_C Lambda e
    + r^T Psi + r^T tau~_D - sum eta_C W~_Cij^T W^_Cij - sum eta_G W~_Gi^T W^_Gi, sigma_C = C - C_NN."""
    g = scenario.gains
    P = _paper(scenario, controller, seed)
    Lam, r, dqr = _r(scenario, P)
    n = scenario.n
    W_C, W_G = _weights(controller, P.L)
    rng = np.random.default_rng(seed + 37)          # the W* of _paper (same seed, same draws)
    Wc_star = ca.DM(rng.uniform(-1, 1, W_C.numel()))
    Wg_star = ca.DM(rng.uniform(-1, 1, W_G.numel()))
    V = 0.5 * ca.dot(r, ca.mtimes(P.M, r)) + 0.5 / g.gamma_C * ca.sumsqr(W_C - Wc_star) \
        + 0.5 / g.gamma_G * ca.sumsqr(W_G - Wg_star)                               # (56)
    lhs = lie_derivative(V, P.L.x, P.L.t, P.L.f)
    K = ca.DM(scenario.actual.stiffness)
    em = P.L.y[2 * n:3 * n] - P.L.sig["qmd"]
    dM = P.M - P.M_no
    s = P.de + g.k1 * P.e + g.k2 * P.int_e
    Psi = P.e / (ca.DM(g.ka) ** 2 - P.e ** 2)
    sigma_C = P.C - P.C_NN
    tt = P.tau_hat - P.tau_D
    v = Lam * P.e - g.k1 * P.e - g.k2 * P.int_e
    terms = _v_nn_terms(g, P.M, r, P.e, Lam, K, em - P.e, s, dM_mixed=ca.mtimes(dM, Lam * P.de - g.k1 * P.de - g.k2 * P.e),
                        dM_dde=ca.mtimes(dM, P.dde), dM_eps_de=ca.mtimes(dM, Lam * P.de) + ca.mtimes(P.eps_C, P.de),
                        C_sigma_v=ca.mtimes(P.C - sigma_C, v), eps_lam_e=ca.mtimes(P.eps_C, Lam * P.e), psi=Psi,
                        tt=tt, Wt_C=W_C - Wc_star, W_C=W_C, Wt_G=W_G - Wg_star, W_G=W_G)
    return _run("dV_NN/dt as printed in (70), tau_D of (37)", "(41)-(44), (56), (67)-(70)", P, lhs, terms,
                scenario, controller, samples, seed, exact)


def _filter_errors(scenario: ScenarioParams, P: _Paper, depth: int):
    """q_md and its Lie derivatives up to ``depth``, and the filter errors (54):
    q~ = a - q_md, dq~ = (q_md - a)/zeta1 - dq_md, ddq~ = (w - b)/zeta2 - ddq_md, w = (q_md - a)/zeta1."""
    g = scenario.gains
    layout_a, layout_b = P.L.xi[_slice(P, "a")], P.L.xi[_slice(P, "b")]
    ders = [P.L.sig["qmd"]]
    for _ in range(depth):
        ders.append(lie_derivative(ders[-1], P.L.x, P.L.t, P.L.f))
    qmd = ders[0]
    w = (qmd - layout_a) / g.zeta1
    return ders, layout_a - qmd, w - ders[1], (w - layout_b) / g.zeta2 - ders[2]


def _slice(P: _Paper, name: str):
    return P.layout.slice(name)


def check_filter_steps(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                       seed: int = SEED, exact: "bool | ExactDraw" = False) -> list[CheckResult]:
    """(59)-(61) as printed, with the hats the extraction lost restored (docs/verification.md):
    (59) q~^T d(q~)/dt = -|q~|^2/zeta1 - q~^T dq_md;
    (60) ddq~^T d(ddq~)/dt = -|ddq~|^2/zeta2 + ddq~^T q~/(zeta1^2 zeta2) + ddq~^T dq_md/(zeta1 zeta2)
    - ddq~^T ddq_md/zeta2 - ddq~^T dddq_md;
    (61) dq~^T d(dq~)/dt = -|dq~|^2/zeta1 - dq~^T ddq_md
    (the five coefficients of (60) as printed: -1/zeta2, 1/(zeta1^2 zeta2), 1/(zeta1 zeta2), -1/zeta2, -1)."""
    g = scenario.gains
    P = _paper(scenario, controller, seed)
    (qmd, d1, d2, d3), qt, dqt, ddqt = _filter_errors(scenario, P, 3)
    z1, z2 = g.zeta1, g.zeta2
    x, t, f = P.L.x, P.L.t, P.L.f
    rows = []
    for name, eq, err, terms in (
            ("(59) FOF1 error as printed", "(33), (54), (59)", qt, [-ca.dot(qt, qt) / z1, -ca.dot(qt, d1)]),
            ("(61) derivative error as printed", "(33), (54), (61)", dqt, [-ca.dot(dqt, dqt) / z1, -ca.dot(dqt, d2)]),
            ("(60) second-derivative error as printed", "(33), (35), (54), (60)", ddqt,
             [-ca.dot(ddqt, ddqt) / z2, ca.dot(ddqt, qt) / (z1 ** 2 * z2), ca.dot(ddqt, d1) / (z1 * z2),
              -ca.dot(ddqt, d2) / z2, -ca.dot(ddqt, d3)])):
        lhs = ca.dot(err, lie_derivative(err, x, t, f))
        rows.append(_run(name, eq, P, lhs, terms, scenario, controller, samples, seed, exact))
    return rows


def _v2_terms(g, K, Jm, e, int_e, em, int_em, s, sm, dqt, ddqt, *, b, tt, inv_d=None) -> list[ca.SX]:
    """The terms of the V2 part of (62)-(64), given its vector factors (:func:`check_v2_expanded`
    along the loop; verification/young.py's step (64) -> (65) with them free): b = (Delta M
    (dde + k1 de + k2 e), sigma_C (de + k1 e + k2 int e), W~_C (x) h_C dq, W~_G (x) h_G); ``inv_d``
    the BLF factors as in :func:`~verification.lyapunov._rhs26`."""
    return _rhs26(g, K, e, int_e, em, int_em, s, sm, inv_d=inv_d) + [ca.dot(s, bk) for bk in b] + [
        -ca.dot(s, tt), ca.dot(sm, (ca.DM(g.K2) + Jm * g.k1) * dqt + Jm * ddqt)]


def check_v2_expanded(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                      seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """The V2 (18) part of (62)-(64) as printed, with tau_D of (37): dV2/dt = (26)
    + s^T dM (dde + k1 de + k2 e) + s^T sigma_C (de + k1 e + k2 int e) + s^T W~_C (x) h_C dq
    + s^T W~_G (x) h_G - s^T tau~_D + s_m^T ((K2 + Jm k1) dq~ + Jm ddq~), sigma_C = C - C_NN
    (the filter terms of (55) are (59)-(61), :func:`check_filter_steps`)."""
    g = scenario.gains
    P = _paper(scenario, controller, seed)
    n = scenario.n
    (qmd, d1, d2), qt, dqt, ddqt = _filter_errors(scenario, P, 2)
    p = scenario.actual
    K, Jm = ca.DM(p.stiffness), ca.DM(p.motor_inertias)
    qm, dqm = P.L.y[2 * n:3 * n], P.L.y[3 * n:]
    int_em = P.L.xi[_slice(P, "int_em")]
    em = qm - qmd
    sm = (dqm - d1) + g.k1 * em + g.k2 * int_em
    s = P.de + g.k1 * P.e + g.k2 * P.int_e
    V2 = _V2(g, P.M, Jm, K, P.e, em, s, sm)
    lhs = lie_derivative(V2, P.L.x, P.L.t, P.L.f)
    dM = P.M - P.M_no
    sigma_C = P.C - P.C_NN
    tt = P.tau_hat - P.tau_D
    terms = _v2_terms(g, K, Jm, P.e, P.int_e, em, int_em, s, sm, dqt, ddqt,
                      b=(ca.mtimes(dM, P.dde + g.k1 * P.de + g.k2 * P.e), ca.mtimes(sigma_C, s),
                         ca.mtimes(P.Wt_C_h, P.dq), P.Wt_G_h), tt=tt)
    return _run("dV2/dt as printed in (62)-(64), tau_D of (37)", "(18), (49), (62)-(64)", P, lhs, terms, scenario,
                controller, samples, seed, exact)


def _vd_terms(Ko, tt, dMno_Delta, W, dtau_D, sign: float) -> list[ca.SX]:
    """The terms of (78), given its vector factors (:func:`check_do_steps` along the loop;
    verification/young.py's step (78) -> (79) with them free): W = W~_C (x) h_C dq + W~_G (x) h_G,
    ``sign`` -1 as derived, +1 as printed."""
    return [sign * ca.dot(tt, Ko * tt), ca.dot(tt, dMno_Delta), ca.dot(tt, Ko * W), -ca.dot(tt, dtau_D)]


def check_do_steps(scenario: ScenarioParams, controller: Controller, *, printed_sign: bool = False,
                   samples: int = SAMPLES, seed: int = SEED, exact: "bool | ExactDraw" = False) -> list[CheckResult]:
    """(77) and (78) with tau_D of (37): d tau^_D/dt = dM_no/dt Delta^ - Ko tau~_D + Ko W~_C (x) h_C dq
    + Ko W~_G (x) h_G (needs Ko M_no = M_no Ko), and dV_D/dt = -+tau~^T Ko tau~ + tau~^T dM_no/dt Delta^
    + tau~^T Ko W~_C (x) h_C dq + tau~^T Ko W~_G (x) h_G - tau~^T dtau_D/dt (``printed_sign``: the
    + of (78) as printed; the derivation gives -)."""
    P = _paper(scenario, controller, seed)
    n = scenario.n
    x, t, f = P.L.x, P.L.t, P.L.f
    Ko = ca.DM(scenario.gains.Ko)
    tt = P.tau_hat - P.tau_D
    dMno = ca.reshape(lie_derivative(ca.vec(P.M_no), x, t, f), n, n)
    W = ca.mtimes(P.Wt_C_h, P.dq) + P.Wt_G_h
    out = []
    if not printed_sign:
        dtau_hat = lie_derivative(P.tau_hat, x, t, f)
        terms = [ca.mtimes(dMno, P.Delta_hat), -Ko * tt, Ko * W]
        rows = [_run(f"(77), joint {i + 1}", "(46)-(48), (75)-(77)", P, dtau_hat[i], [v[i] for v in terms],
                     scenario, controller, samples, seed, exact) for i in range(n)]
        out.append(_worst_joint(rows, "d tau^_D/dt as printed in (77), tau_D of (37)"))
    sign = 1.0 if printed_sign else -1.0
    lhs = lie_derivative(0.5 * ca.dot(tt, tt), x, t, f)                            # (57), (74)
    dtau_D = lie_derivative(P.tau_D, x, t, f)
    terms = _vd_terms(Ko, tt, ca.mtimes(dMno, P.Delta_hat), W, dtau_D, sign)
    out.append(_run("dV_D/dt of (78), tau_D of (37)" + (", with its printed +tau~^T Ko tau~" if printed_sign
                                                        else ", corrected sign"),
                    "(74)-(78)", P, lhs, terms, scenario, controller, samples, seed, exact))
    return out


#: The steps of this module in the paper's order, each with the equations it covers (the
#: record of a step that cannot run names them).
CHAIN_STEPS = ((check_plant_in_r, "(68)"), (check_r_dynamics, "(69)"), (check_v_nn_expanded, "(70)"),
               (check_filter_steps, "(59)-(61)"), (check_v2_expanded, "(62)-(64)"), (check_do_steps, "(77)-(78)"))

#: The errors a step's CasADi construction or evaluation can raise on a model it cannot handle
#: (an operation without a derivative, a graph too large for memory): the step is then "not
#: checked", never silently dropped.
STEP_ERRORS = (RuntimeError, NotImplementedError, MemoryError)


def guarded(check, name: str, equation: str, *args, **kwargs) -> list[CheckResult]:
    """``check(*args, **kwargs)`` as a list of records, or one :func:`~verification.checks.not_checked`
    record saying why it could not run."""
    try:
        out = check(*args, **kwargs)
    except STEP_ERRORS as exc:
        return [not_checked(name, equation, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")]
    return out if isinstance(out, list) else [out]


def chain_step_checks(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                      seed: int = SEED, exact: "bool | ExactDraw" = False) -> list[CheckResult]:
    """Every step of this module on ``controller``, in the paper's order, for any number of
    joints (the identities stage runs them on DNISMCO and on each wrong law); a step that
    cannot run gives a "not checked" record (:func:`guarded`)."""
    out: list[CheckResult] = []
    for check, eq in CHAIN_STEPS:
        out += guarded(check, f"the chain step {eq}", eq, scenario, controller, samples=samples, seed=seed, exact=exact)
    return out
