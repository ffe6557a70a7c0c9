"""The Lyapunov-derivative identities of Section 3, derived with CasADi Jacobians.

Every time derivative is a Lie derivative along the closed-loop vector field, never a
hand derivation.  Each check first asks whether CasADi can show the residual to be a
structural zero; otherwise it samples seeded random states and times in a stated box and
reports the worst residual relative to the size of the terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symbolic import (Controller, DnismcoGains, LawMutation, ScenarioParams, build_disturbance, build_plant, build_reference)
from symbolic import blocks as B
from symbolic.closed_loop import closed_loop_field, closed_loop_symbols
from symbolic.ideal import build_ideal_closed_loop, lie_derivative

from .checks import CheckResult
from .exact import ExactDraw
from .exact_record import exact_check

__all__ = ["IDENTITY_TOL", "SAMPLES", "SEED", "BOX", "check_dV1", "check_ideal_law", "check_do_error",
           "check_full_law", "full_law_error_terms"]

#: The identities hold exactly; evaluated in doubles the residual relative to the sum of
#: the magnitudes of all terms is rounding only (observed below 1e-13), so 1e-9 leaves
#: four orders of margin while a wrong law gives residuals of order 1e-3 and more.
IDENTITY_TOL = 1e-9
SAMPLES = 200
SEED = 1729
#: The share of the sampled points drawn next to the barrier (issue 33): there every joint's
#: |e_i| / ka_i is 1 - 10^U(-6, -1), in (0.9, 1 - 1e-6), with a random sign, so that a law that
#: guards, clips or flattens Psi (21) near |e| = ka (above 0.95 ka, say) fails a check; the rest
#: fill the interior.
NEAR_BARRIER_SHARE = 0.25
#: The distance to the barrier 1 - |e|/ka of a near-barrier point is 10^U(-NEAR_BARRIER_DECADES[0], ...).
NEAR_BARRIER_DECADES = (6.0, 1.0)
#: The sampling box, stated in every record.
BOX = ("t in [0, 10] s; q = q_d(t) + e with e = U(-0.9, 0.9) ka at 3/4 of the points and "
       "|e| = (1 - 10^U(-6, -1)) ka on every joint (random sign) at 1/4, up to the barrier; dq = dq_d(t) + U(-1, 1) rad/s; "
       "qm = q + U(-0.2, 0.2) rad; dqm in U(-1, 1) rad/s; ISS integrals in U(-0.05, 0.05); "
       "RBFNN weights in U(-1, 1); DO and filter states set so that Delta_hat, dqmd_hat and "
       "ddqmd_hat lie in U(-5, 5), U(-1, 1), U(-1, 1)")


def worse(a: CheckResult, b: CheckResult) -> bool:
    """``a`` is the record to keep over ``b`` among per-joint rows: a refused exact record
    (NaN residual) first, then the larger residual."""
    na, nb = math.isnan(a.residual), math.isnan(b.residual)
    return (na and not nb) or (na == nb and not na and a.residual > b.residual)


def _structural_zero(expr: ca.SX) -> bool:
    r = ca.simplify(expr)
    return all(r[i].is_zero() for i in range(r.numel()))


@dataclass(frozen=True)
class _Identity:
    """lhs and the terms whose sum is the rhs, as expressions of (t, x)."""

    t: ca.SX
    x: ca.SX
    lhs: ca.SX
    terms: list[ca.SX]


def _evaluate(name: str, equation: str, ident: _Identity, sampler, *, samples: int, seed: int,
              exact: "bool | ExactDraw" = False) -> CheckResult:
    """The record of one identity: a structural zero, else the worst relative residual at
    ``samples`` seeded points of ``sampler``; ``exact`` (True, or the :class:`ExactDraw` of the
    run): instead the exact record of :func:`verification.exact.exact_check` (the randomized
    identity test in fmpq, and the symbolic proof where it is small enough; python-flint)."""
    rhs = sum(ident.terms)
    resid = ident.lhs - rhs
    if exact:
        draw = exact if isinstance(exact, ExactDraw) else ExactDraw()
        f = ca.Function("fjrm_identity_exact", [ident.t, ident.x], [resid, ident.lhs, *ident.terms])
        return exact_check(name, equation, f, residual_outputs=(0,),
                           scale_outputs=tuple(range(1, 2 + len(ident.terms))), seed=draw.seed, points=draw.points,
                           prove=draw.prove)
    if _structural_zero(resid):
        return CheckResult(name=name, equation=equation, method="structural zero (CasADi simplify)",
                           residual=0.0, tolerance=0.0, passed=True)
    scale = ca.fabs(ident.lhs) + sum(ca.sum1(ca.fabs(term)) for term in ident.terms)
    f = ca.Function("fjrm_identity_residual", [ident.t, ident.x], [ca.norm_inf(resid), scale])
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        t, x = sampler(rng)
        r, sc = f(t, x)
        worst = max(worst, float(r) / max(float(sc), 1e-300))
    return CheckResult(name=name, equation=equation,
                       method=f"seeded sampling ({samples} points, seed {seed}); {BOX}; residual relative "
                              "to |lhs| + sum of |terms|",
                       residual=worst, tolerance=IDENTITY_TOL, passed=bool(worst <= IDENTITY_TOL))


def _tracking_error(rng: np.random.Generator, ka: np.ndarray) -> np.ndarray:
    """e = q - q_d of one sampled point (:data:`BOX`): interior, or next to the barrier on every
    joint (:data:`NEAR_BARRIER_SHARE`)."""
    n = ka.size
    if rng.random() >= NEAR_BARRIER_SHARE:
        return rng.uniform(-0.9, 0.9, n) * ka
    hi, lo = NEAR_BARRIER_DECADES
    gap = 10.0 ** rng.uniform(-hi, -lo, n)
    return rng.choice((-1.0, 1.0), n) * (1.0 - gap) * ka


def _plant_sampler(scenario: ScenarioParams, extra: int, extra_fill):
    ka = np.array(scenario.gains.ka)
    n = scenario.n
    ref = build_reference(scenario.reference)

    def sample(rng: np.random.Generator) -> tuple[float, np.ndarray]:
        t = rng.uniform(0.0, 10.0)
        qd, dqd, _ = ref(t)
        q = np.asarray(qd).ravel() + _tracking_error(rng, ka)
        dq = np.asarray(dqd).ravel() + rng.uniform(-1, 1, n)
        qm = q + rng.uniform(-0.2, 0.2, n)
        dqm = rng.uniform(-1, 1, n)
        return t, np.concatenate([q, dq, qm, dqm, extra_fill(rng)])
    return sample


def _controller_sampler(scenario: ScenarioParams, controller: Controller):
    """States in :data:`BOX`: random integrals and weights, then the DO and filter states
    placed so that their estimates are of order one (random a, b would give filter
    derivative estimates of order 1/zeta^2 = 1e8 and drown every other term)."""
    layout = controller.layout
    n = scenario.n
    base = _plant_sampler(scenario, layout.size, lambda rng: rng.uniform(-1, 1, layout.size))
    names = [controller.signals.name_out(i) for i in range(controller.signals.n_out())]
    g = scenario.gains

    def sample(rng: np.random.Generator) -> tuple[float, np.ndarray]:
        t, x = base(rng)
        y, xi = x[:4 * n], x[4 * n:]
        for name in ("int_e", "int_em"):
            sl = layout.slice(name)
            xi[sl] = rng.uniform(-0.05, 0.05, sl.stop - sl.start)
        if {"p", "a", "b"} <= set(layout.names):
            xi[layout.slice("p")] = -np.array(g.Ko) * y[n:2 * n] + rng.uniform(-5, 5, n)
            qmd = np.asarray(controller.signals(t, y, xi)[names.index("qmd")]).ravel()
            w = rng.uniform(-1, 1, n)
            xi[layout.slice("a")] = qmd - g.zeta1 * w
            xi[layout.slice("b")] = w - g.zeta2 * rng.uniform(-1, 1, n)
        return t, np.concatenate([y, xi])
    return sample


@dataclass(frozen=True)
class _Loop:
    t: ca.SX
    x: ca.SX
    y: ca.SX
    xi: ca.SX
    f: ca.SX
    sig: dict[str, ca.SX]


def _closed_loop(scenario: ScenarioParams, controller: Controller) -> _Loop:
    plant = build_plant(scenario.actual)
    t, x, y, xi = closed_loop_symbols(controller)
    sig_out = controller.signals(t, y, xi)
    names = [controller.signals.name_out(i) for i in range(controller.signals.n_out())]
    sig = dict(zip(names, sig_out))
    f = closed_loop_field(plant, controller, build_disturbance(scenario.disturbance), t, x)
    return _Loop(t=t, x=x, y=y, xi=xi, f=f, sig=sig)


def check_dV1(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
              seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """(17): dV1/dt = sum_i e_i de_i / (ka_i^2 - e_i^2) = Psi^T de, Psi the controller's (21)."""
    L = _closed_loop(scenario, controller)
    n = scenario.n
    e = L.sig["e"]
    V1 = B.blf_value(e, scenario.gains.ka)                            # (16)
    lhs = lie_derivative(V1, L.x, L.t, L.f)
    de = L.y[n:2 * n] - build_reference(scenario.reference)(L.t)[1]
    terms = [L.sig["Psi"][i] * de[i] for i in range(n)]
    return _evaluate("dV1/dt of the BLF", "(16), (17), (21)", _Identity(L.t, L.x, lhs, terms),
                     _controller_sampler(scenario, controller), samples=samples, seed=seed, exact=exact)


def _rhs26(g: DnismcoGains, K: ca.DM, e, int_e, em, int_em, s, sm, *, inv_d=None) -> list[ca.SX]:
    """The terms of (26); ``inv_d`` (n,) stands for the BLF factors 1/(ka^2 - e^2) when given
    (the Young's step (28) treats them as free positive weights, verification/young.py)."""
    ka = ca.DM(g.ka)
    d = ka ** 2 - e ** 2 if inv_d is None else 1 / inv_d
    u = e - em
    return [
        -ca.sum1(g.k1 * e ** 2 / d),
        -ca.sum1(g.k2 * e * int_e / d),
        -g.k1 * ca.dot(em, em),
        -g.k2 * ca.dot(em, int_em),
        -g.k1 * ca.dot(u, K * u),
        -ca.dot(s, ca.DM(g.K1) * s),
        -g.k2 * ca.dot(u, K * (int_e - int_em)),
        -ca.dot(sm, ca.DM(g.K2) * sm),
    ]


def _V2(g: DnismcoGains, M, Jm: ca.DM, K: ca.DM, e, em, s, sm) -> ca.SX:
    """(18)."""
    u = e - em
    return (B.blf_value(e, g.ka) + 0.5 * ca.dot(em, em) + 0.5 * ca.dot(s, ca.mtimes(M, s))
            + 0.5 * ca.dot(sm, Jm * sm) + 0.5 * ca.dot(u, K * u))


def _ideal_sampler(scenario: ScenarioParams):
    n = scenario.n
    return _plant_sampler(scenario, 2 * n, lambda rng: rng.uniform(-0.05, 0.05, 2 * n))


def check_ideal_law(scenario: ScenarioParams, *, mutation: LawMutation | None = None,
                    samples: int = SAMPLES, seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """With (23) and (25) built from the true M, C, G, F, tau_d and exact dqmd, ddqmd, the
    derivative of V2 (18) along the closed loop equals (26)."""
    p = scenario.actual
    g = scenario.gains
    cl = build_ideal_closed_loop(p, g, scenario.reference, scenario.disturbance, mutation=mutation)
    sg = cl.sig
    K = ca.DM(p.stiffness)
    Jm = ca.DM(p.motor_inertias)
    V2 = _V2(g, sg["M"], Jm, K, sg["e"], sg["em"], sg["s"], sg["sm"])
    lhs = lie_derivative(V2, cl.x, cl.t, cl.f)
    terms = _rhs26(g, K, sg["e"], sg["int_e"], sg["em"], sg["int_em"], sg["s"], sg["sm"])
    return _evaluate("dV2/dt under the ideal laws equals (26)", "(18), (23), (25), (26)",
                     _Identity(cl.t, cl.x, lhs, terms), _ideal_sampler(scenario), samples=samples, seed=seed,
                     exact=exact)


def _nominal_accel(scenario: ScenarioParams, L: _Loop) -> ca.SX:
    n = scenario.n
    q, qm, dq = L.y[:n], L.y[2 * n:3 * n], L.y[n:2 * n]
    M_no = scenario.nominal.links().mass_matrix(q)
    C_NN = ca.reshape(L.sig["C_NN"], n, n).T
    K = ca.DM(scenario.nominal.stiffness)
    return ca.solve(M_no, K * (qm - q) - ca.mtimes(C_NN, dq) - L.sig["G_NN"])


def check_do_error(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                   seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """The DO error dynamics: d(Delta_hat)/dt = Ko (Delta - Delta_hat) along the closed loop,
    Delta = ddq - M_no^-1 (K (qm - q) - C_NN dq - G_NN) (from (45)-(47))."""
    L = _closed_loop(scenario, controller)
    n = scenario.n
    Delta_hat = L.sig["Delta_hat"]
    lhs = lie_derivative(Delta_hat, L.x, L.t, L.f)
    ddq = L.f[n:2 * n]
    Delta = ddq - _nominal_accel(scenario, L)
    Ko = ca.DM(scenario.gains.Ko)
    worst, passed = None, True
    for i in range(n):       # one scalar identity per joint; the record keeps the worst
        r = _evaluate(f"DO error dynamics, joint {i + 1}", "(45)-(48), (76)-(77)",
                      _Identity(L.t, L.x, lhs[i], [Ko[i] * Delta[i], -Ko[i] * Delta_hat[i]]),
                      _controller_sampler(scenario, controller), samples=samples, seed=seed, exact=exact)
        passed &= r.passed       # the worst shown need not be the failing one (a refused exact record)
        if worst is None or worse(r, worst):
            worst = r
    assert worst is not None
    return CheckResult(name="DO error dynamics d(Delta_hat)/dt = Ko (Delta - Delta_hat)",
                       equation=worst.equation, method=worst.method + "; worst joint",
                       residual=worst.residual, tolerance=worst.tolerance, passed=bool(passed))


@dataclass(frozen=True)
class FullLawTerms:
    """The estimation-error terms of the full law (derived in the report)."""

    dA: ca.SX
    dB: ca.SX


def full_law_error_terms(scenario: ScenarioParams, L: _Loop, dqmd: ca.SX, ddqmd: ca.SX) -> FullLawTerms:
    """dA = (A) + K1 s and dB = (B) + K2 s_m for DNISMCO (49) with (25):

    dA = -(M - M_no)(ddq_d - k1 de - k2 e) - (C - C_NN)(dq_d - k1 e - k2 int e) - (G - G_NN)
         + tau_d - F - tauD_hat,
    dB = (K2 + Jm k1)(dqmd_hat - dqmd) + Jm (ddqmd_hat - ddqmd),
    with dqmd, ddqmd the exact derivatives of qmd along the closed loop.
    """
    n = scenario.n
    g = scenario.gains
    p = scenario.actual
    plant = build_plant(p)
    q, dq = L.y[:n], L.y[n:2 * n]
    qd, dqd, ddqd = build_reference(scenario.reference)(L.t)
    e, de = q - qd, dq - dqd
    int_e = L.xi[:n]
    M_no = scenario.nominal.links().mass_matrix(q)
    C_NN = ca.reshape(L.sig["C_NN"], n, n).T
    dA = (-ca.mtimes(plant.M(q) - M_no, ddqd - g.k1 * de - g.k2 * e)
          - ca.mtimes(plant.C(q, dq) - C_NN, dqd - g.k1 * e - g.k2 * int_e)
          - (plant.G(q) - L.sig["G_NN"])
          + build_disturbance(scenario.disturbance)(L.t) - plant.F(dq) - L.sig["tauD_hat"])
    Jm = ca.DM(p.motor_inertias)
    dB = ((ca.DM(g.K2) + Jm * g.k1) * (L.sig["dqmd_hat"] - dqmd) + Jm * (L.sig["ddqmd_hat"] - ddqmd))
    return FullLawTerms(dA=dA, dB=dB)


def check_full_law(scenario: ScenarioParams, controller: Controller, *, samples: int = SAMPLES,
                   seed: int = SEED, exact: "bool | ExactDraw" = False) -> CheckResult:
    """DNISMCO (49) with (25): dV2/dt = (26) + s^T dA + s_m^T dB (see :func:`full_law_error_terms`).

    V2 (18) is built with the true M and with s_m from the exact derivative of e_m along the
    closed loop (the quantities of the analysis), while the controller uses its estimates.
    """
    L = _closed_loop(scenario, controller)
    n = scenario.n
    g = scenario.gains
    p = scenario.actual
    qmd = L.sig["qmd"]
    dqmd = lie_derivative(qmd, L.x, L.t, L.f)
    ddqmd = lie_derivative(dqmd, L.x, L.t, L.f)
    q, qm, dqm = L.y[:n], L.y[2 * n:3 * n], L.y[3 * n:]
    int_e, int_em = L.xi[:n], L.xi[n:2 * n]
    e = L.sig["e"]
    s = L.sig["s"]
    em = qm - qmd
    sm = (dqm - dqmd) + g.k1 * em + g.k2 * int_em
    K = ca.DM(p.stiffness)
    Jm = ca.DM(p.motor_inertias)
    V2 = _V2(g, build_plant(p).M(q), Jm, K, e, em, s, sm)
    lhs = lie_derivative(V2, L.x, L.t, L.f)
    err = full_law_error_terms(scenario, L, dqmd, ddqmd)
    terms = _rhs26(g, K, e, int_e, em, int_em, s, sm) + [ca.dot(s, err.dA), ca.dot(sm, err.dB)]
    return _evaluate("dV2/dt under DNISMCO equals (26) + s^T dA + sm^T dB", "(18), (25), (26), (49), (62)-(64)",
                     _Identity(L.t, L.x, lhs, terms), _controller_sampler(scenario, controller),
                     samples=samples, seed=seed, exact=exact)
