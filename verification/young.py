"""The Young's-inequality steps (28), (65), (71) and (79) (issue 25), and the coefficients of
the stability conditions derived from them.

Each step bounds an exact left side (a Lyapunov derivative written term by term) by a printed
right side: every cross term a^T b becomes |a|^2/2 + |b|^2/2 (Young's inequality with weight 1),
the kept variables (s, s_m, the filter errors, r, tau~_D, ...) collect a quadratic form whose
coefficients become the conditions, and the rest is the paper's bounded remainder (B_2, B_N,
B_D, Q), which the paper never writes out: here it is the sum of the Young's remainders |b|^2/2.
The free vectors b (e.g. Delta M (dde + k1 de + k2 e) in (64)) are independent symbols: the
step uses nothing else about them.  The left sides (64), (70), (78) are the term lists of
verification/lyapunov_steps.py (``_v2_terms``, ``_v_nn_terms``, ``_vd_terms``), which checks them
along the closed loop with the vectors as the loop forms them: one transcription of each.

**The check** (:func:`check_step`, exact).  gap = bound - left side must be >= 0 for every value
of the free variables z.  It is a quadratic form in z (its Hessian H does not depend on z,
structurally; its value and gradient at z = 0 are exactly zero), so gap >= 0 everywhere iff H
is positive semidefinite.  H is replayed in rational arithmetic (``fractions.Fraction``, no
python-flint: :func:`~verification.exact.rational_eval`, the shared instruction walker; the
graph's double constants taken exactly, docs/verification.md "Certified bounds") and its
semidefiniteness decided by an exact LDL^T.  Two kinds of parameters:

- *cone factors* (the BLF factors 1/(ka_i^2 - e_i^2) > 0 of (26)): H is affine in them, so
  gap >= 0 for all positive factors iff H at zero factors and each derivative dH/dv_i are
  positive semidefinite;
- *vertices* (M(q) in (70)-(71)): H is affine in the entries of M; for two links M is affine
  in cos q2, so PSD at q2 in {0, pi} proves it for every q (convexity); for more links the
  vertices are seeded samples of q and the verdict is a search over q, not a proof.

**The coefficients** (:func:`coefficient_checks`): the kept blocks' coefficients are read off
the Hessian of the printed bound (A = -H_block/2, the bound's -x^T A x) and of the Lyapunov
function (B = H_block/2 of V2 (18), (55), V_NN (56), V_D (57)); the next step
dV <= -rho V + N (rho as (29), (66), (72), (80) state it) needs A >= rho B, and this derived
condition is compared, left and right side, with the condition as
verification/conditions.py builds it, at the gain set and at seeded perturbations of it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Mapping

import casadi as ca
import numpy as np

from symbolic import DnismcoGains, PlantParams, ScenarioParams, build_plant

from .checks import CheckResult
from .conditions import (ALTERNATIVE_READINGS, CONDITIONS, Condition, InertiaExtremes, condition_inputs,
                         plant_quantities, plant_symbols)
from .exact import rational_eval
from .lyapunov import _rhs26, _V2
from .lyapunov_steps import _v2_terms, _v_nn_terms, _vd_terms

__all__ = ["YoungStep", "step_28", "step_65", "step_71", "step_79", "check_step", "young_step_checks",
           "derived_conditions", "coefficient_checks", "young_checks", "COEFF_TOL", "COEFF_POINTS",
           "COEFF_SEED", "VERTEX_SAMPLES"]

#: Derived and coded coefficients are the same real numbers computed along different double
#: paths (a few operations each): equal to this relative distance; a wrong coefficient is off by
#: far more (a 1% change by 1e-2; 65.5's 1/(2 zeta1) for 1/(2 zeta2), small beside its
#: 1/(2 zeta1^2 zeta2) term, by 1.2e-8 measured).
COEFF_TOL = 1e-12
#: Seeded perturbations of the gain set at which the coefficients are compared besides the set
#: itself (a coincidence at one set, such as zeta1 = zeta2 in Section 4, must not pass).
COEFF_POINTS = 12
#: Seed of those perturbations (each gain field times exp(U(-1, 1)), every joint alike).
COEFF_SEED = 20261225
#: Seeded q of M(q) at which (71) is checked for n >= 3 (a search over q, not a proof).
VERTEX_SAMPLES = 16
#: The gain fields perturbed for the coefficient comparison.
_PERTURBED = ("K1", "K2", "k1", "k2", "Lambda", "Ko", "zeta1", "zeta2", "eta_C", "eta_G", "gamma_C", "gamma_G")


@dataclass(frozen=True)
class YoungStep:
    """One Young's step: ``exact`` <= ``bound`` for every value of ``z`` (m,).

    ``pieces`` are the bound's named terms (their sum is ``bound``); ``blocks`` name slices of
    ``z`` (the kept variables); ``cone`` (p,) are positive factors the gap is affine in;
    ``param`` takes the values ``vertices`` (their convex hull covers its range, ``over`` says
    how)."""

    name: str
    equation: str
    z: ca.SX
    exact: ca.SX
    pieces: Mapping[str, ca.SX]
    blocks: Mapping[str, slice]
    cone: ca.SX
    param: ca.SX
    vertices: tuple[np.ndarray, ...]
    over: str

    @property
    def bound(self) -> ca.SX:
        return sum(self.pieces.values())

    def with_piece_scaled(self, piece: str, factor: float) -> "YoungStep":
        """The same step with one bound term scaled (a test: a halved Young's remainder must fail)."""
        return dataclasses.replace(self, pieces={k: (factor * v if k == piece else v) for k, v in self.pieces.items()})


class _Vars:
    """Named vector symbols, stacked into z in creation order."""

    def __init__(self) -> None:
        self.syms: list[ca.SX] = []
        self.blocks: dict[str, slice] = {}
        self._at = 0

    def __call__(self, name: str, size: int) -> ca.SX:
        v = ca.SX.sym(name, size)
        self.syms.append(v)
        self.blocks[name] = slice(self._at, self._at + size)
        self._at += size
        return v

    @property
    def z(self) -> ca.SX:
        return ca.vertcat(*self.syms)


def _empty() -> ca.SX:
    return ca.SX(0, 1)


def step_28(g: DnismcoGains, plant: PlantParams) -> YoungStep:
    """(26) -> (28): the three integral cross terms of (26) by Young's inequality,
    -k2 e_i int e_i/(ka_i^2 - e_i^2) <= k2/2 (e_i^2 + (int e_i)^2)/(ka_i^2 - e_i^2),
    -k2 e_m^T int e_m <= k2/2 (|e_m|^2 + |int e_m|^2) and the same for (e - e_m)^T K k2 int (e - e_m);
    the bound as printed: -(k1 - k2/2)(sum e_i^2/(ka_i^2 - e_i^2) + |e_m|^2 + (e - e_m)^T K (e - e_m))
    - s^T K1 s - s_m^T K2 s_m + Q, Q of (30).  The left side is (26) (verification/lyapunov.py)."""
    n = g.n
    V = _Vars()
    e, ie, em, iem, s, sm = (V(nm, n) for nm in ("e", "int_e", "em", "int_em", "s", "sm"))
    v = ca.SX.sym("blf_factor", n)                   # 1/(ka_i^2 - e_i^2) > 0
    K = ca.DM(plant.stiffness)
    exact = sum(_rhs26(g, K, e, ie, em, iem, s, sm, inv_d=v))
    a = g.k1 - g.k2 / 2
    u, iu = e - em, ie - iem
    pieces = {"decay": -a * (ca.sum1(e ** 2 * v) + ca.dot(em, em) + ca.dot(u, K * u)),
              "s, s_m": -ca.dot(s, ca.DM(g.K1) * s) - ca.dot(sm, ca.DM(g.K2) * sm),
              "Q: BLF integral": g.k2 / 2 * ca.sum1(ie ** 2 * v),
              "Q: e_m integral": g.k2 / 2 * ca.dot(iem, iem),
              "Q: (e - e_m) integral": g.k2 / 2 * ca.dot(iu, K * iu)}
    return YoungStep(name="(26) -> (28) by Young's inequality", equation="(26), (28), (30)", z=V.z, exact=exact,
                     pieces=pieces, blocks=V.blocks, cone=v, param=_empty(), vertices=(np.zeros(0),),
                     over="the BLF factors 1/(ka^2 - e^2) any positive numbers")


def _filter_terms(g: DnismcoGains, qt, dqt, ddqt, d1, d2, d3) -> ca.SX:
    """(59) + (61) + (60) (hats restored, docs/verification.md): the filter part of dV2/dt of (55),
    with d1, d2, d3 standing for dq_md, ddq_md, dddq_md."""
    z1, z2 = g.zeta1, g.zeta2
    return (-ca.dot(qt, qt) / z1 - ca.dot(qt, d1) - ca.dot(dqt, dqt) / z1 - ca.dot(dqt, d2)
            - ca.dot(ddqt, ddqt) / z2 + ca.dot(ddqt, qt) / (z1 ** 2 * z2) + ca.dot(ddqt, d1) / (z1 * z2)
            - ca.dot(ddqt, d2) / z2 - ca.dot(ddqt, d3))


def step_65(g: DnismcoGains, plant: PlantParams, *, ddq_reading: str = "display") -> YoungStep:
    """(64) -> (65): every cross term of (64) and of the filter terms (59)-(61) by Young's
    inequality with weight 1.  The left side: (26) + s^T (b1 + b2 + b3 + b4 - tau~_D)
    + s_m^T ((K2 + Jm k1) dq~ + Jm ddq~) + (59) + (61) + (60), with b1 = Delta M (dde + k1 de + k2 e),
    b2 = sigma_C (de + k1 e + k2 int e), b3 = W~_C (x) h_C dq, b4 = W~_G (x) h_G.  The bound as
    printed, each filter coefficient on the error the derivation puts it on (the extraction lost
    the hats): -(k1 - k2/2)(...as (28)...) - s_m^T (K2 - Jm - Jm k1 - I)/2 s_m - s^T (K1 - 5/2 I) s
    - (1/zeta1 - 1/(2 zeta1^2 zeta2) - 1/2)|q~|^2 - dq~^T (I/zeta1 - I/2 - (Jm k1 + K2)/2) dq~
    - ddq~^T (c I - I/(2 zeta1^2 zeta2) - I/(2 zeta1 zeta2) - I/2 - Jm/2) ddq~ + B_2, with
    c = 1/(2 zeta2) as the display prints it (``ddq_reading="display"``) or 1/(2 zeta1) as
    condition 65.5 prints it (``"condition"``)."""
    n = g.n
    V = _Vars()
    e, ie, em, iem, s, sm = (V(nm, n) for nm in ("e", "int_e", "em", "int_em", "s", "sm"))
    b = [V(f"b{k}", n) for k in range(1, 5)]
    tt = V("tau_tilde", n)
    qt, dqt, ddqt = V("q_tilde", n), V("dq_tilde", n), V("ddq_tilde", n)
    d1, d2, d3 = V("dqmd", n), V("ddqmd", n), V("dddqmd", n)
    v = ca.SX.sym("blf_factor", n)
    K, Jm = ca.DM(plant.stiffness), ca.DM(plant.motor_inertias)
    K1, K2 = ca.DM(g.K1), ca.DM(g.K2)
    z1, z2 = g.zeta1, g.zeta2
    exact = (sum(_v2_terms(g, K, Jm, e, ie, em, iem, s, sm, dqt, ddqt, b=b, tt=tt, inv_d=v))
             + _filter_terms(g, qt, dqt, ddqt, d1, d2, d3))
    a = g.k1 - g.k2 / 2
    u, iu = e - em, ie - iem
    c = {"display": 1 / (2 * z2), "condition": 1 / (2 * z1)}[ddq_reading]
    pieces = {"decay": -a * (ca.sum1(e ** 2 * v) + ca.dot(em, em) + ca.dot(u, K * u)),
              "s": -ca.dot(s, (K1 - 2.5) * s),
              "s_m": -ca.dot(sm, (K2 - Jm - Jm * g.k1 - 1) / 2 * sm),
              "q~": -(1 / z1 - 1 / (2 * z1 ** 2 * z2) - 0.5) * ca.dot(qt, qt),
              "dq~": -ca.dot(dqt, (1 / z1 - 0.5 - (Jm * g.k1 + K2) / 2) * dqt),
              "ddq~": -ca.dot(ddqt, (c - 1 / (2 * z1 ** 2 * z2) - 1 / (2 * z1 * z2) - 0.5 - Jm / 2) * ddqt),
              "B2: integrals": g.k2 / 2 * (ca.sum1(ie ** 2 * v) + ca.dot(iem, iem) + ca.dot(iu, K * iu)),
              "B2: s remainders": 0.5 * (sum(ca.dot(bk, bk) for bk in b) + ca.dot(tt, tt)),
              "B2: filter drives": (0.5 * ca.dot(d1, d1) + 0.5 * ca.dot(d2, d2) + ca.dot(d1, d1) / (2 * z1 * z2)
                                    + ca.dot(d2, d2) / (2 * z2) + 0.5 * ca.dot(d3, d3))}
    label = "1/(2 zeta2), the display's" if ddq_reading == "display" else "1/(2 zeta1), condition 65.5's"
    return YoungStep(name=f"(64) -> (65) by Young's inequality (ddq~ coefficient {label})",
                     equation="(59)-(61), (64), (65)", z=V.z, exact=exact, pieces=pieces, blocks=V.blocks, cone=v,
                     param=_empty(), vertices=(np.zeros(0),), over="the BLF factors any positive numbers")


def _sym_matrix(n: int) -> tuple[ca.SX, ca.SX]:
    """A symmetric n x n matrix of symbols and the vector of its n(n+1)/2 free entries."""
    p = ca.SX.sym("M", n * (n + 1) // 2)
    M = ca.SX(n, n)
    k = 0
    for i in range(n):
        for j in range(i, n):
            M[i, j] = p[k]
            M[j, i] = p[k]
            k += 1
    return M, p


def _m_vertices(plant: PlantParams, seed: int) -> tuple[tuple[np.ndarray, ...], str]:
    """Values of M's free entries whose convex hull covers M(q) for every q (n = 2: q2 in {0, pi},
    M affine in cos q2) or, for n >= 3, at seeded q (a search)."""
    n = plant.n
    Mf = build_plant(plant).M
    if n == 2:
        qs = [np.array([0.0, 0.0]), np.array([0.0, np.pi])]
        over = ("M(q) for every q (M affine in cos q2: its values at q2 = 0, pi span them; those two evaluated in "
                "doubles, as a certificate covers the graph with its double constants)")
    else:
        rng = np.random.default_rng(seed)
        qs = [np.zeros(n)] + [np.concatenate([[0.0], rng.uniform(-np.pi, np.pi, n - 1)]) for _ in range(VERTEX_SAMPLES)]
        over = f"M(q) at q = 0 and {VERTEX_SAMPLES} seeded q (seed {seed}): a search over q, not a proof"
    out = []
    for q in qs:
        Mq = np.asarray(Mf(q))
        out.append(np.array([Mq[i, j] for i in range(n) for j in range(i, n)]))
    return tuple(out), over


def step_71(g: DnismcoGains, plant: PlantParams, *, seed: int = COEFF_SEED) -> YoungStep:
    """(70) -> (71): the cross terms of (70) by Young's inequality (the M-weighted ones as
    -r^T M k1 Lambda e <= k1 Lambda/2 (r^T M r + e^T M e) and r^T M (Lambda^2 + k2) e <=
    (Lambda^2 + k2)/2 (r^T M r + e^T M e)), the sigma-modification terms in the corrected form
    -eta W~^T W^ <= -eta/2 |W~|^2 + eta/2 |W*|^2 (the printed form is false:
    :func:`~verification.lyapunov_chain.sigma_modification_forms`).  The left side (70) as
    verification/lyapunov_steps.py checks it, with its vector factors free: b1 = Delta M (Lambda de
    - k1 de - k2 e), w = e_m - e, b2 = Delta M dde, b3 = (Delta M Lambda + eps_C) de, C v and
    sigma_C v with v = Lambda e - k1 e - k2 int e, b6 = eps_C Lambda e, Psi, tau~_D, one block of
    W~_C, W*_C, W~_G, W*_G each.  The bound as printed: -r^T (M (k1 I - Lambda - k1 Lambda/2 -
    (Lambda^2 + k2 I)/2) - 4 I - K/2 - K1/2) r + the remainders of (71), eps_G^T eps_G/2 included."""
    n = g.n
    l = g.nodes
    V = _Vars()
    r, e, w, s = (V(nm, n) for nm in ("r", "e", "em_minus_e", "s"))
    b1, b2, b3, cv, sv, b6, psi, tt, epsG = (V(nm, n) for nm in ("b1", "b2", "b3", "C_v", "sigma_C_v", "b6", "Psi",
                                                                   "tau_tilde", "eps_G"))
    WtC, WsC, WtG, WsG = (V(nm, l) for nm in ("Wt_C", "Ws_C", "Wt_G", "Ws_G"))
    M, p = _sym_matrix(n)
    Lam, K, K1 = ca.DM(g.Lambda), ca.DM(plant.stiffness), ca.DM(g.K1)
    exact = sum(_v_nn_terms(g, M, r, e, Lam, K, w, s, dM_mixed=b1, dM_dde=b2, dM_eps_de=b3, C_sigma_v=cv - sv,
                            eps_lam_e=b6, psi=psi, tt=tt, Wt_C=WtC, W_C=WtC + WsC, Wt_G=WtG, W_G=WtG + WsG))
    c = g.k1 - Lam - g.k1 * Lam / 2 - (Lam ** 2 + g.k2) / 2
    half = 0.5
    # E's three parts as three terms: 4 + K/2 + K1/2 summed in doubles rounds (K1 = 21.21 of the
    # Panda: one ulp short of the exact sum), and the r coefficient is tight in exact arithmetic
    pieces = {"r": -(ca.dot(r, ca.mtimes(M, c * r)) - 4 * ca.dot(r, r) - ca.dot(r, (K / 2) * r) - ca.dot(r, (K1 / 2) * r)),
              "W~ (sigma-modification, corrected)": (-g.eta_C / 2 * ca.dot(WtC, WtC) + g.eta_C / 2 * ca.dot(WsC, WsC)
                                                     - g.eta_G / 2 * ca.dot(WtG, WtG) + g.eta_G / 2 * ca.dot(WsG, WsG)),
              "B_N: remainders": half * (ca.dot(b2, b2) + ca.dot(b1, b1) + ca.dot(w, K * w) + ca.dot(s, K1 * s)
                                         + ca.dot(epsG, epsG) + ca.dot(psi, psi) + ca.dot(cv, cv) + ca.dot(sv, sv)
                                         + ca.dot(b6, b6) + ca.dot(tt, tt) + ca.dot(b3, b3)),
              "B_N: e^T M (Lambda^2 + k1 Lambda + k2)/2 e": ca.dot(e, ca.mtimes(M, (Lam ** 2 + g.k1 * Lam + g.k2) / 2 * e))}
    vertices, over = _m_vertices(plant, seed)
    return YoungStep(name="(70) -> (71) by Young's inequality", equation="(70), (71)", z=V.z, exact=exact,
                     pieces=pieces, blocks=V.blocks, cone=_empty(), param=p, vertices=vertices, over=over)


def step_79(g: DnismcoGains, plant: PlantParams, *, printed_sign: bool = False) -> YoungStep:
    """(78) -> (79): tau~^T b <= |tau~|^2/2 + |b|^2/2 for the four cross terms of (78),
    b = dM_no/dt Delta^, Ko W~_C (x) h_C dq, Ko W~_G (x) h_G, -dtau_D/dt; the bound as printed,
    -tau~^T (Ko/2 - I) tau~ + B_D.  The left side (78) with its derived -tau~^T Ko tau~, or with the
    printed +tau~^T Ko tau~ (``printed_sign``)."""
    n = g.n
    V = _Vars()
    tt, b1, b2, b3, b4 = (V(nm, n) for nm in ("tau_tilde", "dMno_Delta_hat", "Wt_C_h_dq", "Wt_G_h", "dtau_D"))
    Ko = ca.DM(g.Ko)
    sign = 1.0 if printed_sign else -1.0
    exact = sum(_vd_terms(Ko, tt, b1, b2 + b3, b4, sign))
    pieces = {"tau~": -ca.dot(tt, (Ko / 2 - 1) * tt),
              "B_D": 0.5 * (ca.dot(b1, b1) + ca.sumsqr(Ko * b2) + ca.sumsqr(Ko * b3) + ca.dot(b4, b4))}
    return YoungStep(name="(78) -> (79) by Young's inequality" + (", (78) with its printed +tau~^T Ko tau~"
                                                                  if printed_sign else ""),
                     equation="(78), (79)", z=V.z, exact=exact, pieces=pieces, blocks=V.blocks, cone=_empty(),
                     param=_empty(), vertices=(np.zeros(0),), over="")


# ---- exact rational replay and semidefiniteness ----------------------------------------------

def _psd_exact(A: list[list[Fraction]]) -> bool:
    """Whether the symmetric rational matrix ``A`` is positive semidefinite (exact LDL^T: a
    negative pivot, or a zero pivot with a nonzero entry beside it, says no)."""
    m = len(A)
    A = [[(A[i][j] + A[j][i]) / 2 for j in range(m)] for i in range(m)]
    for k in range(m):
        pk = A[k][k]
        if pk < 0:
            return False
        if pk == 0:
            if any(A[k][j] != 0 for j in range(k + 1, m)):
                return False
            continue
        row = A[k]
        nz = [j for j in range(k + 1, m) if row[j] != 0]
        for i in nz:
            f = A[i][k] / pk
            Ai = A[i]
            for j in nz:
                Ai[j] -= f * row[j]
    return True


def _matrix(flat: list[Fraction], m: int) -> list[list[Fraction]]:
    return [[flat[i + j * m] for j in range(m)] for i in range(m)]


def _for_every_psd_matrix(step: YoungStep, n: int) -> tuple[bool, str] | None:
    """Whether the gap is >= 0 for every z and every positive semidefinite M (``step.param`` the
    free entries of a symmetric n x n M, as :func:`_sym_matrix` orders them): a proof, or None
    when the argument does not apply.

    The gap is affine in M: gap = gap0(z) + tr(M Q(z)), Q(z) symmetric with quadratic entries.
    tr(M Q(z)) >= 0 for every PSD M iff Q(z) is PSD (the PSD cone is self-dual), i.e. iff the
    biquadratic form B(z, v) = v^T Q(z) v >= 0.  Where every monomial of Q_ij(z) is f_i g_j, the
    i-th entry of one kept vector f (r, e, ...) times the j-th of another (the M-weighted Young's
    steps of (71): x^T M y <= (x^T M x + y^T M y)/2), B(z, v) = y^T C y in the products
    y_(i,f) = v_i f_i, with a unique Gram matrix C: C PSD proves B >= 0.  With the Hessian of
    gap0 PSD as well, gap >= 0 everywhere.  Both decided by exact LDL^T (rationals)."""
    if step.cone.numel() or step.param.numel() != n * (n + 1) // 2:
        return None
    z, p = step.z, step.param
    m, P = z.numel(), p.numel()
    gap = step.bound - step.exact
    dp = ca.jacobian(gap, p)
    if ca.depends_on(dp, p):
        return None                                       # not affine in M
    H0 = ca.hessian(ca.substitute(gap, p, ca.DM.zeros(P)), z)[0]
    Hk = [ca.hessian(dp[k], z)[0] for k in range(P)]
    if any(ca.depends_on(h, z) for h in [H0, *Hk]):
        return None
    f = ca.Function("fjrm_young_psd", [step.cone], [ca.vec(H0), *[ca.vec(h) for h in Hk]])
    out = None
    for constants in ("double", "decimal"):
        out = _psd_split(step, n, rational_eval(f, [[]], constants=constants), m)
        if out is None or out[0]:
            break
    if out is None:
        return None
    ok, text = out
    how = ("" if constants == "double" else
           " (with the constants read as the decimals they round: CasADi folds a sum of gains such as "
           "4 + K/2 + K1/2 into one double, which can fall an ulp short of the exact sum where the step is tight)")
    return ok, text + how


def _psd_split(step: YoungStep, n: int, vals: list, m: int) -> tuple[bool, str] | None:
    """:func:`_for_every_psd_matrix` on the exact Hessians ``vals`` (gap0's, then each entry of M's)."""
    owner: list[tuple[str, int]] = [("", -1)] * m
    for name, sl in step.blocks.items():
        for c, a in enumerate(range(sl.start, sl.stop)):
            owner[a] = (name, c)
    entries = [(i, j) for i in range(n) for j in range(i, n)]   # _sym_matrix's order of p
    pairs: dict[tuple, Fraction] = {}
    for (i, j), flat in zip(entries, vals[1:]):
        H = _matrix(flat, m)
        for a in range(m):
            for b in range(a, m):
                coef = H[a][a] / 2 if a == b else H[a][b]     # of z_a z_b in g_k = z^T H z / 2
                if coef == 0:
                    continue
                (fa, ia), (fb, ib) = owner[a], owner[b]
                if (ia, ib) == (i, j):
                    ya, yb = (i, fa), (j, fb)
                elif (ia, ib) == (j, i):
                    ya, yb = (j, fa), (i, fb)
                else:
                    return None                           # a monomial that is not f_i g_j
                key = tuple(sorted((ya, yb)))
                pairs[key] = pairs.get(key, Fraction(0)) + coef
    ys = sorted({y for key in pairs for y in key})
    at = {y: k for k, y in enumerate(ys)}
    C = [[Fraction(0)] * len(ys) for _ in ys]
    for (ya, yb), coef in pairs.items():
        if ya == yb:
            C[at[ya]][at[ya]] += coef
        else:
            C[at[ya]][at[yb]] += coef / 2
            C[at[yb]][at[ya]] += coef / 2
    ok = _psd_exact(_matrix(vals[0], m)) and _psd_exact(C)
    feats = sorted({f for _, f in ys})
    return ok, (f"for every positive semidefinite M: gap = gap0(z) + tr(M Q(z)); the Gram matrix C of "
                f"v^T Q(z) v in the {len(ys)} products v_i f_i (f in {', '.join(feats)}) and the Hessian of gap0, "
                "both in rational arithmetic by LDL^T: " + ("both positive semidefinite, so the bound holds for "
                                                            "every z and every PSD M (every q of every arm)" if ok else
                                                            "not both PSD (no conclusion from this split)"))


def check_step(step: YoungStep) -> CheckResult:
    """Whether ``step.exact <= step.bound`` for every z: proven (exact) or refuted (module docstring).

    Returns
    -------
    CheckResult
        residual: the smallest eigenvalue of the gap's quadratic form z^T (H/2) z over the
        matrices decided (doubles; 0 up to rounding where Young's inequality is tight);
        passed: every matrix is positive semidefinite, by exact LDL^T.

    Raises
    ------
    ValueError
        The gap is not a quadratic form in z (the step is not of the kind this check decides).
    """
    z = step.z
    m = z.numel()
    gap = step.bound - step.exact
    n_m = int(round((math.sqrt(8 * step.param.numel() + 1) - 1) / 2))
    every = _for_every_psd_matrix(step, n_m) if step.param.numel() else None
    H = ca.hessian(gap, z)[0]
    if ca.depends_on(H, z):
        raise ValueError(f"{step.name}: the gap is not quadratic in its free variables")
    zero = ca.DM.zeros(m)
    low = ca.vertcat(ca.substitute(gap, z, zero), ca.substitute(ca.gradient(gap, z), z, zero))
    mats = [ca.substitute(H, step.cone, ca.DM.zeros(step.cone.numel()))]
    for i in range(step.cone.numel()):
        Hi = ca.jacobian(ca.vec(H), step.cone[i])
        if ca.depends_on(Hi, step.cone):
            raise ValueError(f"{step.name}: the Hessian is not affine in the cone factors")
        mats.append(ca.reshape(Hi, m, m))
    f = ca.Function("fjrm_young_gap", [step.cone, step.param], [low, *[ca.vec(Mk) for Mk in mats]])
    cone_points = [[Fraction(0)] * step.cone.numel()] + [[Fraction(int(i == j)) for j in range(step.cone.numel())]
                                                         for i in range(step.cone.numel())]
    proven, worst = True, math.inf
    for vert in step.vertices:
        pv = [Fraction(float(x)) for x in vert]
        for cp in cone_points:
            vals = rational_eval(f, [cp, pv])
            if any(x != 0 for x in vals[0]):
                raise ValueError(f"{step.name}: the gap has a constant or linear part")
        vals = rational_eval(f, [cone_points[0], pv])
        for flat in vals[1:]:
            A = _matrix(flat, m)
            proven &= _psd_exact(A)
            Af = np.array([[float(x) for x in row] for row in A])
            worst = min(worst, float(np.linalg.eigvalsh(0.25 * (Af + Af.T)).min()))
    cone = (f"affine in {step.cone.numel()} positive factors ({step.over}): H at zero factors and each dH/dv_i; "
            if step.cone.numel() else "")
    verts = f"at {len(step.vertices)} values of M ({step.over}); " if step.param.numel() else ""
    if every is not None and every[0]:       # the proof for every PSD M replaces the vertices
        return CheckResult(
            name=step.name, equation=step.equation,
            method=(f"exact: the gap bound - left side is a quadratic form in {m} free variables (constant and linear "
                    f"parts exactly 0); {every[1]}; also at {len(step.vertices)} values of M: "
                    + ("PSD" if proven else "NOT PSD (a contradiction: report it)")
                    + f"; residual = smallest eigenvalue of the gap's quadratic form at those (in doubles {worst:.2g})"),
            residual=max(worst, 0.0), tolerance=0.0, passed=bool(proven))
    if every is not None:
        verts += f"(the argument for every PSD M: {every[1]}); "
    return CheckResult(
        name=step.name, equation=step.equation,
        method=(f"exact: the gap bound - left side is a quadratic form in {m} free variables (Hessian free of "
                f"them, constant and linear parts exactly 0); {cone}{verts}its Hessian in rational arithmetic "
                "(the graph's double constants exact) by LDL^T: "
                + ("positive semidefinite, so the bound holds everywhere" if proven else
                   "NOT positive semidefinite, so the bound fails at some point")
                + f"; residual = smallest eigenvalue of the gap's quadratic form (in doubles {worst:.2g}; "
                  "where Young's inequality is tight it is 0, and a proven step reports max(it, 0))"),
        residual=max(worst, 0.0) if proven else worst, tolerance=0.0, passed=bool(proven))


def young_step_checks(scenario: ScenarioParams) -> list[CheckResult]:
    """The four steps on ``scenario`` (its first gain set, its actual plant), and (79) from (78) with
    its printed sign (a step that fails as printed)."""
    g, p = scenario.gains, scenario.actual
    return [check_step(step_28(g, p)), check_step(step_65(g, p)), check_step(step_71(g, p)),
            check_step(step_79(g, p)), check_step(step_79(g, p, printed_sign=True))]


# ---- the coefficients the conditions use -------------------------------------------------------

def _block_diag(H: ca.SX, blk: slice) -> ca.SX:
    return ca.diag(H[blk, blk])


def _coefficients(step: YoungStep, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """A = -diag(H_block)/2 of the bound for each named block (numeric; no M dependence)."""
    H = ca.hessian(step.bound, step.z)[0]
    out = {}
    for nm in names:
        d = _block_diag(H, step.blocks[nm])
        out[nm] = -0.5 * np.asarray(ca.evalf(ca.substitute(d, step.cone, ca.DM.zeros(step.cone.numel())))).ravel()
    return out


def _v2_weights(g: DnismcoGains, plant: PlantParams) -> dict[str, object]:
    """B = H/2 of V2 (18) for s (as a multiple beta of M: returns beta) and s_m (diag, numeric)."""
    n = g.n
    e, em, s, sm = (ca.SX.sym(nm, n) for nm in ("e", "em", "s", "sm"))
    M, p = _sym_matrix(n)
    V2 = _V2(g, M, ca.DM(plant.motor_inertias), ca.DM(plant.stiffness), e, em, s, sm)
    Hs = ca.hessian(V2, s)[0]
    Hsm = ca.hessian(V2, sm)[0]
    beta = float(ca.evalf(ca.jacobian(Hs[0, 0], p[0])))         # d(2 B_s)_11 / dM_11
    return {"beta_s": beta, "Jm": np.asarray(ca.evalf(ca.diag(Hsm))).ravel()}


#: The filter errors' weight in V2 (55): 1/2 (|q~|^2 + |dq~|^2 + |ddq~|^2), so B = 1/2.
_B_FILTER = 0.5
#: V_NN (56): B_r = M/2 (beta 1); B_W = 1/(2 Gamma).  V_D (57): B = 1/2.
_B_TAU = 0.5


def derived_conditions(g: DnismcoGains, plant: PlantParams, pl: Mapping[str, object]
                       ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The conditions the steps produce, in the form verification/conditions.py builds each (key ->
    (lhs, rhs), per joint or scalar), with A from the printed bounds' Hessians, B from the Lyapunov
    functions' and the rates of (29) rho = 2 k1 - k2, (66) rho = 2 k1 - k2, (72) rho = 1:

    28.2 K1/(k1 - k2/2) >= beta lambda_max(M); 28.3 K2/(k1 - k2/2) >= max Jm  (A_s, A_sm >= rho B);
    65.1 2 A_sm >= rho max(2 B_sm); 65.2 A_s >= (rho/2) beta lambda_max(M); 65.3, 65.5, 65.6
    A/(2 B) >= rho/2 for q~, ddq~, dq~; 71.1 min over q lambda_min(A_r) >= rho (beta/2) lambda_max(M),
    A_r = M c - E; 71.2, 71.3 A_W >= rho/(2 Gamma); 80 A_tau/B_tau > 0 (the rate of (80))."""
    rho = 2 * g.k1 - g.k2
    w2 = _v2_weights(g, plant)
    lmin, lmax = float(pl["lmin"]), float(pl["lmax"])
    A28 = _coefficients(step_28(g, plant), ("s", "sm"))
    A65 = _coefficients(step_65(g, plant), ("s", "sm", "q_tilde", "dq_tilde", "ddq_tilde"))
    s71 = step_71(g, plant)
    A71 = _coefficients(dataclasses.replace(s71, pieces={k: ca.substitute(v, s71.param, ca.DM.zeros(s71.param.numel()))
                                                         for k, v in s71.pieces.items()}), ("r", "Wt_C", "Wt_G"))
    H71 = ca.hessian(s71.bound, s71.z)[0]
    Ar = -0.5 * ca.diag(H71[s71.blocks["r"], s71.blocks["r"]])
    c71 = np.array([float(ca.evalf(ca.jacobian(Ar[i], s71.param[_diag_index(g.n, i)]))) for i in range(g.n)])
    E71 = -A71["r"]                                               # A_r at M = 0 is -E
    A79 = _coefficients(step_79(g, plant), ("tau_tilde",))
    beta_r = 1.0                                                  # V_NN = 1/2 r^T M r (56)
    rho72 = 1.0
    return {
        "28.2": (A28["s"] / (rho / 2), np.array([w2["beta_s"] * lmax])),
        "28.3": (A28["sm"] / (rho / 2), np.array([w2["Jm"].max()])),
        "65.1": (2 * A65["sm"], np.array([rho * w2["Jm"].max()])),
        "65.2": (A65["s"], np.array([rho / 2 * w2["beta_s"] * lmax])),
        "65.3": (A65["q_tilde"] / (2 * _B_FILTER), np.array([rho / 2])),
        "65.5": (A65["ddq_tilde"] / (2 * _B_FILTER), np.array([rho / 2])),
        "65.6": (A65["dq_tilde"] / (2 * _B_FILTER), np.array([rho / 2])),
        "71.1": (np.array([min(c71.min() * lmin, c71.min() * lmax) - E71.max()]), np.array([rho72 * beta_r / 2 * lmax])),
        "71.2": (A71["Wt_C"][:1], np.array([rho72 / (2 * g.gamma_C)])),
        "71.3": (A71["Wt_G"][:1], np.array([rho72 / (2 * g.gamma_G)])),
        "80": (A79["tau_tilde"] / _B_TAU, np.array([0.0])),
    }


def _diag_index(n: int, i: int) -> int:
    """The position of M_ii among the free entries of :func:`_sym_matrix`."""
    return sum(n - k for k in range(i))


def _condition_sides(c: Condition, g: DnismcoGains, pl: Mapping[str, object]) -> tuple[np.ndarray, np.ndarray]:
    n = g.n
    sym, psym = condition_inputs(type(g), n), plant_symbols(n)
    lhs, rhs = (ca.SX(v) for v in c.build(sym, psym))
    f = ca.Function("fjrm_condition_sides", list(sym.values()) + list(psym.values()), [lhs, rhs])
    num = [np.array(getattr(g, k), dtype=float) for k in sym] + [np.asarray(pl[k], dtype=float) for k in psym]
    lv, rv = (np.asarray(v, dtype=float).ravel() for v in f(*num))
    return lv, rv


def _perturbed(g: DnismcoGains, points: int, seed: int) -> list[DnismcoGains]:
    rng = np.random.default_rng(seed)
    out = [g]
    for _ in range(points):
        ch = {}
        for name in _PERTURBED:
            f = float(np.exp(rng.uniform(-1, 1)))
            v = getattr(g, name)
            ch[name] = tuple(x * f for x in v) if isinstance(v, tuple) else v * f
        out.append(dataclasses.replace(g, **ch))
    return out


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.broadcast_arrays(a, b)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(a) + np.abs(b), 1e-300))) if a.size else 0.0


def coefficient_checks(scenario: ScenarioParams, *, extremes: InertiaExtremes | None = None,
                       conditions: tuple[Condition, ...] = CONDITIONS, points: int = COEFF_POINTS,
                       seed: int = COEFF_SEED) -> list[CheckResult]:
    """For every condition the Young's steps produce (:func:`derived_conditions`), whether
    ``conditions`` builds it with the same coefficients: both sides compared at the gain set and
    at ``points`` seeded perturbations of it (every gain field times exp(U(-1, 1)), seed ``seed``),
    and ALTERNATIVE_READINGS["65.5"] (the display's reading) beside 65.5."""
    g, plant = scenario.gains, scenario.actual
    pl = plant_quantities(plant, extremes)
    sets = _perturbed(g, points, seed)
    derived = [derived_conditions(gs, plant, pl) for gs in sets]
    by_key = {c.key: c for c in conditions}
    rows = [(k, by_key[k], "") for k in derived[0] if k in by_key]
    if "65.5" in derived[0]:
        rows.append(("65.5", ALTERNATIVE_READINGS["65.5"], ", the display's reading"))
    out = []
    for key, cond, label in rows:
        worst, first = 0.0, None
        for gs, d in zip(sets, derived):
            lc, rc = _condition_sides(cond, gs, pl)
            ld, rd = d[key]
            worst = max(worst, _rel(ld, lc), _rel(rd, rc))
            if first is None:
                first = (ld, rd, lc, rc)
        ld, rd, lc, rc = first
        out.append(CheckResult(
            name=f"condition {key}{label}: the coefficients are the ones the step produces",
            equation=f"{cond.after}, {cond.printed}",
            method=(f"derived from the Hessians of the printed bound and of the Lyapunov function; at the gain set "
                    f"lhs {_fmt(ld)} and rhs {_fmt(rd)} derived, lhs {_fmt(lc)} and rhs {_fmt(rc)} as conditions.py "
                    f"builds it; compared there and at {points} seeded perturbations (seed {seed}); residual = "
                    "largest relative difference"),
            residual=worst, tolerance=COEFF_TOL, passed=bool(worst <= COEFF_TOL)))
    return out


def _fmt(v: np.ndarray) -> str:
    v = np.unique(np.asarray(v, dtype=float).ravel())
    return ", ".join(f"{x:.6g}" for x in v)


def young_checks(scenario: ScenarioParams, *, extremes: InertiaExtremes | None = None) -> list[CheckResult]:
    """The Young's steps (:func:`young_step_checks`) and the coefficient comparisons
    (:func:`coefficient_checks`) on ``scenario``: the rows of the verify report's table."""
    return young_step_checks(scenario) + coefficient_checks(scenario, extremes=extremes)
