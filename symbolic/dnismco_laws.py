"""The continuous-time DNISMCO laws, one block function per equation (:mod:`symbolic.blocks`),
assembled over the runtime parameters for any variant of the family."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca

from . import blocks as B
from .family import Variant, dnismco_layout
from .observers import ObserverOutput
from .params import ReferenceParams
from .plant import split_state
from .rigid_body import solve_spd
from .signals import CompiledReference, ReferenceSource

__all__ = ["DNISMCO_SIGNALS", "LawMutation", "PsiGuard", "PsiClip", "PsiDeadband", "DnismcoLaws", "dnismco_laws"]

#: The additive terms of the commanded torque (25) with q_md of (49) in it, in order: their sum
#: is tau (before a torque limit), so a user sees which term asks for the excess
#: (docs/robot.md "Where the torque goes").  feedback: the PD parts of both ISS surfaces and
#: of (49)'s M_no (k1 de + k2 e) and (25)'s Jm (k1 de_m + k2 e_m) and e_m; integral: their k2
#: integral parts; barrier: -Psi of (21); feedforward: M_no ddq_d; nn: the RBFNN model term;
#: do: -tauD_hat of (48); filters: Jm ddqmd_hat of (35).
TORQUE_TERMS = ("feedback", "integral", "barrier", "feedforward", "nn", "do", "filters")

#: Names of the outputs of ``fjrm_dnismco_signals``, in order.
DNISMCO_SIGNALS = ("qd", "dqd", "ddqd", "e", "de", "s", "Psi", "qmd", "dqmd_hat", "ddqmd_hat",
                   "em", "dem", "sm", "Delta_hat", "tauD_hat", "C_NN", "G_NN", "r", "dqr", "tau")


@dataclass(frozen=True)
class PsiGuard:
    """A wrong (21): Psi_i = e_i / max(ka_i^2 - e_i^2, (1 - f^2) ka_i^2), the barrier removed
    above abs(e_i) = f ka_i (a guard an implementation adds against the singularity)."""

    fraction: float = 0.95

    def psi(self, e: ca.SX, ka) -> ca.SX:
        ka = B.column(ka)
        return e / ca.fmax(ka ** 2 - e ** 2, (1.0 - self.fraction ** 2) * ka ** 2)


@dataclass(frozen=True)
class PsiClip:
    """A wrong (21): Psi clipped to its value at abs(e_i) = f ka_i (a saturated barrier term)."""

    fraction: float = 0.95

    def psi(self, e: ca.SX, ka) -> ca.SX:
        ka = B.column(ka)
        cap = self.fraction * ka / ((1.0 - self.fraction ** 2) * ka ** 2)
        return ca.fmin(ca.fmax(B.blf_psi(e, ka), -cap), cap)


@dataclass(frozen=True)
class PsiDeadband:
    """A wrong (21): the error in a deadband of half-width w ka_i counts as zero in Psi's
    numerator, e_i - clip(e_i, -w ka_i, w ka_i)."""

    width: float = 0.01

    def psi(self, e: ca.SX, ka) -> ca.SX:
        ka = B.column(ka)
        band = self.width * ka
        return (e - ca.fmin(ca.fmax(e, -band), band)) / (ka ** 2 - e ** 2)


@dataclass(frozen=True, kw_only=True)
class LawMutation:
    """Deliberately wrong variants of the law, so that verification can show its checks fail.

    The default is the correct law.  Used only by the identity checks' tests and reports.
    """

    psi_scale: float = 1.0            # 0 drops the BLF term Psi from (49)
    K1_sign: float = 1.0              # -1 flips the sign of -K1 s in (49)
    integral_gain_scale: float = 1.0  # scales k2 in the M_no and C_NN terms of (49)
    drop_do_gnn: bool = False         # leaves G_NN out of the DO (47)
    nn_drive_scale: float = 1.0       # scales the learning signals of (41)-(42) (-1: the wrong sign)
    zeta1_scale: float = 1.0          # FOF1 (33) with zeta1 scaled (2: the filter twice as slow)
    transpose_C_NN: bool = False      # C_NN (38) transposed where (49) and the DO (45)-(47) use it
    transpose_C_NN_law: bool = False  # C_NN (38) transposed in (49) only (the DO's (45) right)
    transpose_C_drive: bool = False   # the learning signal of (41) assembled transposed: W_Cij driven by h_C dq_ri r_j
    drop_do_M_no: bool = False        # tau^_D = Delta^ instead of M_no Delta^ in (48)
    psi_form: PsiGuard | PsiClip | PsiDeadband | None = None   # a guarded, clipped or deadbanded Psi (21)

    @property
    def is_identity(self) -> bool:
        return self == LawMutation()


@dataclass(frozen=True)
class DnismcoLaws:
    """Every DNISMCO signal, the state derivative and the inputs of its linear blocks."""

    sig: dict[str, ca.SX]
    dxi: ca.SX
    guard: ca.SX
    drives: tuple             # (block, decay rate, blocks.WeightDrive) of each weight update, (41)-(42)
    observer: ObserverOutput
    split: dict[str, ca.SX] = dataclasses.field(default_factory=dict)   # tau's terms, TORQUE_TERMS
    # the step's work by term, in the order its cost is attributed (COST_TERMS; issue 35 item 3)
    terms: dict[str, ca.SX] = dataclasses.field(default_factory=dict)


def dnismco_laws(g, nominal, reference: ReferenceParams | ReferenceSource,
          t: ca.SX, y: ca.SX, xi: ca.SX, mutation: LawMutation | None = None) -> DnismcoLaws:
    """The continuous-time laws: errors (3)-(4), ISS (5)-(6), BLF (21), RBFNN (38)-(44),
    nominal acceleration (45), DO (46)-(48), virtual control (49), filters (33)-(36) and the
    torque (25) with the filter estimates."""
    n = nominal.n
    v: Variant = g.variant
    layout = dnismco_layout(n, g.nodes, v)
    x = layout.split(xi)
    q, dq, qm, dqm = split_state(y, n)
    source = reference if isinstance(reference, ReferenceSource) else CompiledReference(reference)
    qd, dqd, ddqd = source.at(t, y, n)
    M_no = nominal.link_model.mass_matrix(q)                        # (1), the nominal model
    K = nominal.stiffness
    Jm = nominal.motor_inertias
    k2 = g.k2 if v.integral else 0                                  # LSS: no integral terms

    e = q - qd                                                      # (3)
    de = dq - dqd
    s = B.iss_surface(de, e, x["int_e"], g.k1, k2)                  # (5)
    mu = mutation if mutation is not None else LawMutation()
    Psi = mu.psi_scale * (B.blf_psi(e, g.ka) if mu.psi_form is None else mu.psi_form.psi(e, g.ka))   # (21)
    k2_law = mu.integral_gain_scale * k2

    r = B.nn_auxiliary_r(de, e, g.Lambda)                           # (43)
    dqr = B.nn_reference_velocity(dqd, e, g.Lambda)                 # (44)
    nn = v.approximator.terms(x, g, q, dq, dqd, e, k2_law, r, dqr)  # (38)-(42)
    if mu.transpose_C_NN:   # a deliberately wrong assembly: C_NN^T in (49) and in the DO's (45)
        C_T = nn.C_NN.T
        nn = dataclasses.replace(nn, C_NN=C_T, model_term=ca.mtimes(C_T, dqd - g.k1 * e - k2_law * x["int_e"]) + nn.G_NN,
                                 model_accel=ca.mtimes(C_T, dq) + nn.G_NN)

    if mu.transpose_C_NN_law:   # a deliberately wrong (49): C_NN^T there, the DO's (45) right
        nn = dataclasses.replace(nn, model_term=ca.mtimes(nn.C_NN.T, dqd - g.k1 * e - k2_law * x["int_e"]) + nn.G_NN)
    if mu.transpose_C_drive:    # a deliberately wrong (41): block (i, j) learns from the signal of (j, i)
        nn = dataclasses.replace(nn, drives=tuple((name, lam, drive.blocks_transposed(n) if name == "W_C" else drive)
                                                  for name, lam, drive in nn.drives))
    # (45); M_no is SPD: the unrolled L^T D L (no square roots) instead of CasADi's QR
    nominal_accel = solve_spd(M_no, K * (qm - q) - nn.model_accel)
    if mu.drop_do_gnn:      # a deliberately wrong observer: the G_NN term left out of (47)
        nominal_accel = nominal_accel + solve_spd(M_no, nn.G_NN)
    obs = v.observer.estimate(x, dq, g, nominal_accel)             # (46)-(47) or a baseline's
    tauD_hat = obs.Delta_hat if mu.drop_do_M_no else B.do_torque(M_no, obs.Delta_hat)   # (48)

    qmd = B.virtual_control(mu.K1_sign * B.diag_times(g.K1, -s), Psi, M_no, ddqd, de, e, g.k1, k2_law,  # (49)
                            nn.model_term, tauD_hat, K, qd)

    dqmd_hat = B.first_order_filter_derivative(x["a"], qmd, mu.zeta1_scale * g.zeta1)   # (33)
    ddqmd_hat = B.first_order_filter_derivative(x["b"], dqmd_hat, g.zeta2)  # (35)

    em = qm - qmd                                                   # (4)
    dem = dqm - dqmd_hat
    sm = B.iss_surface(dem, em, x["int_em"], g.k1, k2)              # (6)
    tau = B.motor_torque(g.K2, sm, em, Jm, ddqmd_hat, dem, g.k1, k2, K, qmd, qd)   # (25)
    # (25) with (49) in it, term by term (TORQUE_TERMS): K (q_md - q_d) is (49)'s bracket
    K1, K2 = B.column(g.K1), B.column(g.K2)
    split = dict(
        feedback=(-K1 * (de + g.k1 * e) - ca.mtimes(M_no, g.k1 * de + k2_law * e) - K2 * (dem + g.k1 * em) - em
                  - Jm * (g.k1 * dem + k2 * em)),
        integral=-K1 * (k2 * x["int_e"]) - K2 * (k2 * x["int_em"]),
        barrier=-Psi, feedforward=ca.mtimes(M_no, ddqd), nn=nn.model_term, do=-tauD_hat, filters=Jm * ddqmd_hat)

    dW = [mu.nn_drive_scale * drive.vector - lam * x[name] for name, lam, drive in nn.drives]
    sig = dict(qd=qd, dqd=dqd, ddqd=ddqd, e=e, de=de, s=s, Psi=Psi, qmd=qmd, dqmd_hat=dqmd_hat,
               ddqmd_hat=ddqmd_hat, em=em, dem=dem, sm=sm, Delta_hat=obs.Delta_hat, tauD_hat=tauD_hat,
               C_NN=ca.reshape(nn.C_NN.T, n * n, 1), G_NN=nn.G_NN, r=r, dqr=dqr, tau=tau)
    dxi = ca.vertcat(e, em, *dW, *obs.dxi, dqmd_hat, ddqmd_hat)
    ka = B.column(g.ka)
    terms = {"reference and errors": ca.vertcat(qd, dqd, ddqd, s, Psi, r, dqr),
             "nominal model": ca.vec(ca.densify(M_no)),
             "RBF networks": ca.vertcat(sig["C_NN"], nn.G_NN, nn.model_term, nn.model_accel),
             "observer": ca.vertcat(tauD_hat, *obs.dxi),
             "virtual control and filters": ca.vertcat(qmd, dqmd_hat, ddqmd_hat),
             "torque": tau}
    return DnismcoLaws(sig=sig, dxi=dxi, guard=ka ** 2 - e ** 2, drives=nn.drives, observer=obs, split=split,
                       terms=terms)
