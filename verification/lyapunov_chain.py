"""The rest of the Lyapunov chain of Section 3.4, by machine (issue 11): the NN update laws
with V_NN (41)-(42), (56), (67); the sigma-modification step of (70)-(71); the observer term
V_D (57), (74)-(78); the filter errors (33), (35), (54) behind (59)-(61); and the total V3 (52)
with its derivative, for the trajectories.

Each identity is a Lie derivative along the closed-loop vector field compared with terms
written here from the paper's definitions (the basis by the plain formula (7)-(9), r and dq_r
from (43)-(44), the filter estimates from (33), (35), the observer estimate from (46)), never
with the controller's own signals for the quantity under test.

Operational choices where the paper leaves quantities undefined (docs/verification.md "Verification"):

- the ideal weights W* of (53) are constants; the identities hold for any constant W*, so the
  checks draw them at random; the trajectory study uses the least-squares weights that best fit
  the true C(q, dq) and G(q) over the run (:func:`least_squares_weights`);
- the lumped uncertainty is tau_D = M_no Delta with Delta = ddq - M_no^-1 (K (qm - q) - C_NN dq
  - G_NN), the part of the acceleration the observer's model does not explain; with this tau_D
  the W~ terms of (77) are inside tau_D;
- the filter errors (54) are q~ = a - q_md, dq~ = (q_md - a)/zeta1 - dq_md and
  ddq~ = (w - b)/zeta2 - ddq_md with w = (q_md - a)/zeta1, the true derivatives being Lie
  derivatives of q_md along the closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from symbolic import Controller, ScenarioParams, build_plant, build_reference
from symbolic import blocks as B
from symbolic.ideal import lie_derivative

from .exact import ExactDraw  # noqa: F401  (the type of ``exact``)
from .checks import CheckResult
from .lyapunov import SAMPLES, SEED, _closed_loop, _controller_sampler, _evaluate, _Identity, _Loop, _nominal_accel

__all__ = ["check_nn_update", "sigma_modification_forms", "check_do_energy", "check_filter_errors",
           "LyapunovTerms", "lyapunov_terms", "least_squares_weights", "TERM_NAMES", "paper_vartheta"]


def _errors(scenario: ScenarioParams, L: _Loop):
    n = scenario.n
    q, dq = L.y[:n], L.y[n:2 * n]
    qd, dqd, ddqd = build_reference(scenario.reference)(L.t)
    return q, dq, qd, dqd, ddqd, q - qd, dq - dqd


def _weights(controller: Controller, L: _Loop) -> tuple[ca.SX, ca.SX]:
    layout = controller.layout
    return L.xi[layout.slice("W_C")], L.xi[layout.slice("W_G")]


def _bases(scenario: ScenarioParams, q: ca.SX, dq: ca.SX) -> tuple[ca.SX, ca.SX]:
    """h_C([q; dq]) and h_G(q) by the plain formula (7)-(9) (not the controller's recurrence)."""
    g = scenario.gains
    n = scenario.n
    h_C = B.rbf_basis(ca.vertcat(q, dq), B.rbf_centres(2 * n, g.nodes, g.centre_span), g.b)
    h_G = B.rbf_basis(q, B.rbf_centres(n, g.nodes, g.centre_span), g.b)
    return h_C, h_G


def _v_nn(scenario: ScenarioParams, controller: Controller, L: _Loop, Wc_star, Wg_star):
    """r (43), dq_r (44) and V_NN (56) with Gamma = gamma I, for the ideal weights W*."""
    g = scenario.gains
    q, dq, qd, dqd, _, e, de = _errors(scenario, L)
    Lam = ca.DM(g.Lambda)
    r = -de - Lam * e
    dqr = dqd - Lam * e
    M = build_plant(scenario.actual).M(q)
    W_C, W_G = _weights(controller, L)
    Wt_C, Wt_G = W_C - Wc_star, W_G - Wg_star
    V = 0.5 * ca.dot(r, ca.mtimes(M, r)) + 0.5 / g.gamma_C * ca.dot(Wt_C, Wt_C) + 0.5 / g.gamma_G * ca.dot(Wt_G, Wt_G)
    return r, dqr, V, W_C, W_G, Wt_C, Wt_G


def check_nn_update(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                    seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """(41)-(42) in (67): dV_NN/dt = r^T (M dr/dt + C r) + sum_ij W~_Cij^T (h_C dq_rj r_i - eta_C W_Cij)
    + sum_i W~_Gi^T (h_G r_i - eta_G W_Gi), for constant ideal weights W* (drawn at random)."""
    L = _closed_loop(scenario, controller)
    g = scenario.gains
    n = scenario.n
    rng = np.random.default_rng(seed + 41)
    W_C, W_G = _weights(controller, L)
    Wc_star = ca.DM(rng.uniform(-1, 1, W_C.numel()))
    Wg_star = ca.DM(rng.uniform(-1, 1, W_G.numel()))
    r, dqr, V, W_C, W_G, Wt_C, Wt_G = _v_nn(scenario, controller, L, Wc_star, Wg_star)
    q, dq = L.y[:n], L.y[n:2 * n]
    plant = build_plant(scenario.actual)
    lhs = lie_derivative(V, L.x, L.t, L.f)
    dr = lie_derivative(r, L.x, L.t, L.f)
    h_C, h_G = _bases(scenario, q, dq)
    l = g.nodes
    terms = [ca.dot(r, ca.mtimes(plant.M(q), dr) + ca.mtimes(plant.C(q, dq), r))]
    for i in range(n):
        for j in range(n):
            k = (i * n + j) * l
            terms.append(ca.dot(Wt_C[k:k + l], h_C * dqr[j] * r[i] - g.eta_C * W_C[k:k + l]))
        terms.append(ca.dot(Wt_G[i * l:(i + 1) * l], h_G * r[i] - g.eta_G * W_G[i * l:(i + 1) * l]))
    return _evaluate("dV_NN/dt along the update laws", "(41)-(44), (56), (67)",
                     _Identity(L.t, L.x, lhs, terms), _controller_sampler(scenario, controller),
                     samples=samples, seed=seed, exact=exact)


def sigma_modification_forms(*, samples: int = 10_000, seed: int = SEED, size: int = 11) -> list[CheckResult]:
    """The step of (70)-(71): -W~^T eta W^ <= -eta/2 |W~|^2 + eta/2 |W*|^2 rests on
    2 W~^T W^ >= |W~|^2 - |W*|^2 (W^ = W~ + W*).  The paper prints |W^|^2 for |W*|^2.  Both
    forms at seeded random (W~, W*) in U(-1, 1)^size: the worst margin lhs - rhs, as printed
    and as corrected."""
    rng = np.random.default_rng(seed + 70)
    worst = {"printed": np.inf, "corrected": np.inf}
    held = {"printed": 0, "corrected": 0}
    for _ in range(samples):
        Wt, Ws = rng.uniform(-1, 1, size), rng.uniform(-1, 1, size)
        Wh = Wt + Ws
        lhs = 2 * Wt @ Wh
        for form, rhs in (("printed", Wt @ Wt - Wh @ Wh), ("corrected", Wt @ Wt - Ws @ Ws)):
            m = lhs - rhs
            worst[form] = min(worst[form], m)
            held[form] += m >= -1e-12
    out = []
    for form, eq in (("printed", "(70)-(71) as printed: 2 W~^T W^ >= |W~|^2 - |W^|^2"),
                     ("corrected", "(70)-(71) corrected: 2 W~^T W^ >= |W~|^2 - |W*|^2")):
        out.append(CheckResult(
            name=f"sigma-modification inequality, {form}", equation=eq,
            method=f"{samples} seeded (W~, W*) in U(-1, 1)^{size}, seed {seed + 70}; holds at "
                   f"{held[form]}/{samples}; residual = worst margin lhs - rhs (>= 0 to pass)",
            residual=float(worst[form]), tolerance=0.0, passed=bool(worst[form] >= -1e-12)))
    return out


def _lumped_uncertainty(scenario: ScenarioParams, L: _Loop) -> tuple[ca.SX, ca.SX]:
    """(M_no, tau_D = M_no Delta): Delta the part of ddq the observer's nominal model
    (:func:`~verification.lyapunov._nominal_accel`) does not explain (module docstring)."""
    n = scenario.n
    M_no = scenario.nominal.links().mass_matrix(L.y[:n])
    return M_no, ca.mtimes(M_no, L.f[n:2 * n] - _nominal_accel(scenario, L))


def _observer(scenario: ScenarioParams, controller: Controller, L: _Loop):
    """Delta_hat = p + Ko dq (46) from the state p, tau^_D = M_no Delta_hat (48), and
    tau_D = M_no Delta (:func:`_lumped_uncertainty`)."""
    n = scenario.n
    Ko = ca.DM(scenario.gains.Ko)
    Delta_hat = L.xi[controller.layout.slice("p")] + Ko * L.y[n:2 * n]
    M_no, tau_D = _lumped_uncertainty(scenario, L)
    return M_no, Ko, Delta_hat, ca.mtimes(M_no, Delta_hat), tau_D


def check_do_energy(scenario: ScenarioParams, controller: Controller, *, printed_sign: bool = False,
                    samples: int = SAMPLES, seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """(74)-(78): with tau~ = tau^_D - tau_D, dV_D/dt = -tau~^T Ko tau~ + tau~^T dM_no/dt Delta_hat
    - tau~^T dtau_D/dt, where (75)-(77) give d tau^_D/dt = dM_no/dt Delta_hat - Ko tau~ + dtau_D/dt...
    (the -Ko tau~ step needs Ko M_no = M_no Ko, i.e. Ko = ko I).  ``printed_sign`` uses (78)'s
    printed +tau~^T Ko tau~."""
    L = _closed_loop(scenario, controller)
    n = scenario.n
    M_no, Ko, Delta_hat, tau_hat, tau_D = _observer(scenario, controller, L)
    tt = tau_hat - tau_D
    V_D = 0.5 * ca.dot(tt, tt)                                                    # (57)
    lhs = lie_derivative(V_D, L.x, L.t, L.f)
    dMno = ca.reshape(lie_derivative(ca.vec(M_no), L.x, L.t, L.f), n, n)
    dtau_D = lie_derivative(tau_D, L.x, L.t, L.f)
    sign = 1.0 if printed_sign else -1.0
    terms = [sign * ca.dot(tt, Ko * tt), ca.dot(tt, ca.mtimes(dMno, Delta_hat)), -ca.dot(tt, dtau_D)]
    name = "dV_D/dt of the observer error" + (" (the sign of (78) as printed)" if printed_sign else "")
    return _evaluate(name, "(46)-(48), (57), (74)-(78)", _Identity(L.t, L.x, lhs, terms),
                     _controller_sampler(scenario, controller), samples=samples, seed=seed, exact=exact)


def _filters(scenario: ScenarioParams, controller: Controller, L: _Loop):
    """q_md (the virtual control (49)), its exact first derivative, and the filter states a, b."""
    layout = controller.layout
    qmd = L.sig["qmd"]
    return qmd, L.xi[layout.slice("a")], L.xi[layout.slice("b")]


def check_filter_errors(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                        seed: int = SEED, exact: "bool | ExactDraw" = False) -> list[CheckResult]:
    """The filter-error dynamics behind (59)-(61), from the filter states and (33), (35) alone:
    with q~ = a - q_md, d(|q~|^2/2)/dt = -|q~|^2/zeta1 - q~^T dq_md/dt (FOF1); with
    w = (q_md - a)/zeta1 (the estimate (33) defines) and b~ = b - w,
    d(|b~|^2/2)/dt = -|b~|^2/zeta2 - b~^T dw/dt (FOF2)."""
    L = _closed_loop(scenario, controller)
    g = scenario.gains
    qmd, a, b = _filters(scenario, controller, L)
    dqmd = lie_derivative(qmd, L.x, L.t, L.f)
    qt = a - qmd
    w = (qmd - a) / g.zeta1
    bt = b - w
    out = []
    for name, eq, err, tau, drive in (
            ("FOF1 error q~ = a - q_md decays at 1/zeta1", "(33), (54), (59)", qt, g.zeta1, dqmd),
            ("FOF2 error b - (q_md - a)/zeta1 decays at 1/zeta2", "(33), (35), (54), (60), (61)", bt, g.zeta2,
             lie_derivative(w, L.x, L.t, L.f))):
        lhs = lie_derivative(0.5 * ca.dot(err, err), L.x, L.t, L.f)
        out.append(_evaluate(name, eq, _Identity(L.t, L.x, lhs, [-ca.dot(err, err) / tau, -ca.dot(err, drive)]),
                             _controller_sampler(scenario, controller), samples=samples, seed=seed, exact=exact))
    return out


#: The terms of V3 (52) the trajectory study reports, in order.
TERM_NAMES = ("V1 (BLF)", "V2 rest (em, s, sm, e - em)", "filters (q~, dq~, ddq~)", "V_NN", "V_D", "V3")


def paper_vartheta(scenario: ScenarioParams) -> float:
    """vartheta of (81): min(2 k1 - k2, 1, lambda_min(Ko - 2 I)) [1/s]."""
    g = scenario.gains
    return float(min(2 * g.k1 - g.k2, 1.0, min(g.Ko) - 2.0))


@dataclass(frozen=True)
class LyapunovTerms:
    """``terms(t, x) -> (the TERM_NAMES values..., dV3/dt)`` along the closed loop (Function)."""

    function: ca.Function
    names: tuple[str, ...]


def lyapunov_terms(scenario: ScenarioParams, controller: Controller, W_star: dict[str, np.ndarray]
                   ) -> LyapunovTerms:
    """V3 (52) = V2 (55) + V_NN (56) + V_D (57) and its exact derivative, as a Function of (t, x),
    for DNISMCO and the baselines of its family: k2 = 0 for LSS; V_NN over the weight blocks
    the controller has (``W_star`` gives each block's ideal weights; a missing block: zero);
    V_D = 0 without an observer (NNC), and with the observer's own estimate tauD_hat when it is
    not the DO of (46)-(48) (NN-TSMD)."""
    L = _closed_loop(scenario, controller)
    g = scenario.gains
    n = scenario.n
    p = scenario.actual
    layout = controller.layout
    names = set(layout.names)
    k2 = 0.0 if controller.name == "lss" else g.k2
    q, dq, _, _, _, e, de = _errors(scenario, L)
    qm, dqm = L.y[2 * n:3 * n], L.y[3 * n:]
    int_e, int_em = L.xi[layout.slice("int_e")], L.xi[layout.slice("int_em")]
    qmd, a, b = _filters(scenario, controller, L)
    dqmd = lie_derivative(qmd, L.x, L.t, L.f)
    ddqmd = lie_derivative(dqmd, L.x, L.t, L.f)
    em = qm - qmd
    sm = (dqm - dqmd) + g.k1 * em + k2 * int_em
    s = de + g.k1 * e + k2 * int_e                                              # (5)
    K, Jm = ca.DM(p.stiffness), ca.DM(p.motor_inertias)
    M = build_plant(p).M(q)
    V1 = B.blf_value(e, g.ka)                                                    # (16)
    u = e - em
    V2rest = 0.5 * ca.dot(em, em) + 0.5 * ca.dot(s, ca.mtimes(M, s)) + 0.5 * ca.dot(sm, Jm * sm) \
        + 0.5 * ca.dot(u, K * u)
    w = (qmd - a) / g.zeta1
    qt, dqt, ddqt = a - qmd, w - dqmd, (w - b) / g.zeta2 - ddqmd                 # (54)
    Vf = 0.5 * (ca.dot(qt, qt) + ca.dot(dqt, dqt) + ca.dot(ddqt, ddqt))
    r = -de - ca.DM(g.Lambda) * e                                                # (43)
    V_NN = 0.5 * ca.dot(r, ca.mtimes(M, r))
    for block, gamma in (("W_C", g.gamma_C), ("W_G", g.gamma_G), ("W_S", g.gamma_G)):
        if block in names:
            Wt = L.xi[layout.slice(block)] - ca.DM(W_star.get(block, np.zeros(layout.slice(block).stop
                                                                              - layout.slice(block).start)))
            V_NN += 0.5 / gamma * ca.dot(Wt, Wt)                                 # (56)
    if "p" in names:
        _, _, _, tau_hat, tau_D = _observer(scenario, controller, L)
        V_D = 0.5 * ca.dot(tau_hat - tau_D, tau_hat - tau_D)                      # (57)
    elif controller.name != "nnc" and "tauD_hat" in L.sig:
        _, tau_D = _lumped_uncertainty(scenario, L)
        V_D = 0.5 * ca.dot(L.sig["tauD_hat"] - tau_D, L.sig["tauD_hat"] - tau_D)
    else:
        V_D = ca.SX(0)
    V3 = V1 + V2rest + Vf + V_NN + V_D                                           # (52)
    dV3 = lie_derivative(V3, L.x, L.t, L.f)
    f = ca.Function("fjrm_lyapunov_terms", [L.t, L.x], [V1, V2rest, Vf, V_NN, V_D, V3, dV3],
                    ["t", "x"], ["V1", "V2rest", "Vf", "V_NN", "V_D", "V3", "dV3"])
    return LyapunovTerms(function=f, names=TERM_NAMES)


#: Singular values of the basis matrix below this fraction of the largest are dropped in the
#: least-squares fit of W*: with b = 10 over a 0.6-wide span the 11 Gaussians are nearly equal,
#: and the plain fit returns weights of order 1e6 that cancel (a V_NN of 4e10 that says nothing).
LS_RCOND = 1e-6


def least_squares_weights(scenario: ScenarioParams, y: np.ndarray) -> tuple[dict[str, np.ndarray], float]:
    """The ideal weights W* of (53) as the least-squares fit (singular values below LS_RCOND of
    the largest dropped) of the true C(q, dq) and G(q) over the measured states ``y`` (K, 4n)
    by the basis (7)-(9): ({"W_C": (n n l,), "W_G": (n l,)}, the fit's worst relative residual
    over the samples and elements)."""
    n = scenario.n
    g = scenario.gains
    plant = build_plant(scenario.actual)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    h_C, h_G = _bases(scenario, q, dq)
    f = ca.Function("fjrm_ls_rows", [q, dq], [h_C, h_G, ca.vec(plant.C(q, dq).T), plant.G(q)])
    hC, hG, Cv, Gv = (np.asarray(v) for v in f.map(len(y))(y[:, :n].T, y[:, n:2 * n].T))
    l = g.nodes
    Wc = np.zeros(n * n * l)
    Wg = np.zeros(n * l)
    worst = 0.0
    for k, (basis, target, out) in enumerate([(hC, Cv[i], Wc) for i in range(n * n)] + [(hG, Gv[i], Wg)
                                                                                          for i in range(n)]):
        w_k, *_ = np.linalg.lstsq(basis.T, target, rcond=LS_RCOND)
        j = k if k < n * n else k - n * n
        out[j * l:(j + 1) * l] = w_k
        worst = max(worst, float(np.abs(basis.T @ w_k - target).max() / max(np.abs(target).max(), 1e-12)))
    return {"W_C": Wc, "W_G": Wg}, worst
