"""DNISMCO: the paper's controller, assembled from the blocks of :mod:`symbolic.blocks`.

Internal state xi (blocks in this order):

- ``int_e`` (n): int_0^t e, for the ISS (5);
- ``int_em`` (n): int_0^t e_m, for the ISS (6);
- ``W_C`` (n*n*l): RBFNN weights of C_NN, (38), updated by (41);
- ``W_G`` (n*l): RBFNN weights of G_NN, (39), updated by (42);
- ``p`` (n): DO state, (46)-(47);
- ``a`` (n): FOF1 state, (33)-(34), whose derivative estimates dq_md;
- ``b`` (n): FOF2 state, (35)-(36), whose derivative estimates ddq_md.

The laws are written once, over a runtime parameter vector P (gains, nominal model,
sample time; :func:`dnismco_param_layout`).  The simulation Functions are these laws
with the parameter values substituted (CasADi folds the constants).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca

from . import blocks as B
from .controller import Controller, ParametricController, VectorLayout
from .params import DnismcoGains, ParameterError, PlantParams, ReferenceParams
from .plant import mass_matrix_expr, split_state
from .signals import build_reference

__all__ = ["build_dnismco", "dnismco_layout", "dnismco_history_layout", "dnismco_param_layout", "dnismco_param_defaults",
           "DNISMCO_SIGNALS", "DNISMCO_PARAM_DOCS", "DEFAULT_TS", "LawMutation"]

#: Names of the outputs of ``fjrm_dnismco_signals``, in order.
DNISMCO_SIGNALS = ("qd", "dqd", "ddqd", "e", "de", "s", "Psi", "qmd", "dqmd_hat", "ddqmd_hat",
                   "em", "dem", "sm", "Delta_hat", "tauD_hat", "C_NN", "G_NN", "r", "dqr", "tau")

#: Default controller sample time of the discrete-time update [s].
DEFAULT_TS = 1e-4

_GAIN_BLOCKS = ("K1", "K2", "k1", "k2", "ka", "b", "gamma_C", "gamma_G", "eta_C", "eta_G",
                "Lambda", "Ko", "zeta1", "zeta2")
_PLANT_BLOCKS = ("lengths", "masses", "link_inertias", "stiffness", "motor_inertias", "gravity")
_PER_JOINT = {"K1", "K2", "ka", "Lambda", "Ko", "lengths", "masses", "link_inertias", "stiffness",
              "motor_inertias"}


#: One-line description and unit of each parameter block.
DNISMCO_PARAM_DOCS = {
    "K1": "link-subsystem gain diag(K1) in (49) [N m/(rad/s)]",
    "K2": "motor-subsystem gain diag(K2) in (25) [N m/(rad/s)]",
    "k1": "ISS proportional gain k1 in (5), (6) [1/s]",
    "k2": "ISS integral gain k2 in (5), (6) [1/s^2]",
    "ka": "BLF bound ka_i on |e_i| in (16), (21) [rad]",
    "b": "RBF width b in (8), (9)",
    "gamma_C": "update gain Gamma_C in (41)",
    "gamma_G": "update gain Gamma_G in (42)",
    "eta_C": "sigma-modification eta_C in (41)",
    "eta_G": "sigma-modification eta_G in (42)",
    "Lambda": "diag(Lambda) in (43), (44) [1/s]",
    "Ko": "DO gain diag(Ko) in (46), (47) [1/s]",
    "zeta1": "FOF1 time constant zeta1 in (33) [s]",
    "zeta2": "FOF2 time constant zeta2 in (35) [s]",
    "Ts": "controller sample time Ts [s]",
    "lengths": "nominal link lengths l_k [m]",
    "masses": "nominal tip masses m_k [kg]",
    "link_inertias": "nominal link inertias J_k [kg m^2]",
    "stiffness": "joint stiffness diag(K) [N m/rad]",
    "motor_inertias": "motor inertias diag(Jm) [kg m^2]",
    "gravity": "gravitational acceleration g [m/s^2]",
}


def dnismco_layout(n: int, nodes: int) -> VectorLayout:
    """State layout of DNISMCO for n joints and l = ``nodes`` RBF nodes."""
    return VectorLayout(blocks=(("int_e", n), ("int_em", n), ("W_C", n * n * nodes),
                                ("W_G", n * nodes), ("p", n), ("a", n), ("b", n)))


def dnismco_history_layout(n: int) -> VectorLayout:
    """What the sampled-data controller remembers of the previous sample (after xi)."""
    return VectorLayout(blocks=(("qmd_prev", n), ("do_input_prev", n)))


def dnismco_param_layout(n: int) -> VectorLayout:
    """Runtime parameter vector: the DnismcoGains fields, the sample time Ts, and the nominal
    plant (lengths, masses, link inertias, stiffness, motor inertias, gravity)."""
    names = _GAIN_BLOCKS + ("Ts",) + _PLANT_BLOCKS
    return VectorLayout(blocks=tuple((name, n if name in _PER_JOINT else 1) for name in names))


def dnismco_param_defaults(nominal: PlantParams, gains: DnismcoGains, Ts: float = DEFAULT_TS) -> tuple[float, ...]:
    """The parameter vector for ``nominal``, ``gains`` and sample time ``Ts`` [s]."""
    out: list[float] = []
    for name in _GAIN_BLOCKS:
        v = getattr(gains, name)
        out += list(v) if name in _PER_JOINT else [v]
    out.append(float(Ts))
    for name in _PLANT_BLOCKS:
        v = getattr(nominal, name)
        out += list(v) if name in _PER_JOINT else [v]
    return tuple(float(v) for v in out)


def _check_dims(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams) -> None:
    n = nominal.n
    if gains.n != n:
        raise ParameterError(f"DnismcoGains: has {gains.n} joints, expected {n} (the plant's)")
    if reference.n != n:
        raise ParameterError(f"ReferenceParams: has {reference.n} joints, expected {n} (the plant's)")


def _unpack(P: ca.SX, n: int, gains: DnismcoGains) -> tuple[SimpleNamespace, SimpleNamespace, ca.SX]:
    """Gains-like and plant-like namespaces of expressions, and Ts, from the vector P."""
    blocks = dnismco_param_layout(n).split(P)
    g = SimpleNamespace(**{k: blocks[k] for k in _GAIN_BLOCKS}, nodes=gains.nodes,
                        centre_span=gains.centre_span)
    plant = SimpleNamespace(**{k: blocks[k] for k in _PLANT_BLOCKS}, n=n)
    return g, plant, blocks["Ts"]


@dataclass(frozen=True, kw_only=True)
class LawMutation:
    """Deliberately wrong variants of the law, so that verification can show its checks fail.

    The default is the correct law.  Used only by the identity checks' tests and reports.
    """

    psi_scale: float = 1.0            # 0 drops the BLF term Psi from (49)
    K1_sign: float = 1.0              # -1 flips the sign of -K1 s in (49)
    integral_gain_scale: float = 1.0  # scales k2 in the M_no and C_NN terms of (49)
    drop_do_gnn: bool = False         # leaves G_NN out of the DO (47)

    @property
    def is_identity(self) -> bool:
        return self == LawMutation()


@dataclass(frozen=True)
class _Laws:
    """Every DNISMCO signal, the state derivative and the inputs of its linear blocks."""

    sig: dict[str, ca.SX]
    dxi: ca.SX
    guard: ca.SX
    drive_C: ca.SX     # Gamma_C h_C dqr_j r_i, the input of (41)
    drive_G: ca.SX     # Gamma_G h_G r_i, the input of (42)
    do_input: ca.SX    # -Ko (nominal accel + Ko dq), the input of (47)


def _laws(g: SimpleNamespace, nominal: SimpleNamespace, Ts: ca.SX, reference: ReferenceParams,
          t: ca.SX, y: ca.SX, xi: ca.SX, mutation: LawMutation | None = None) -> _Laws:
    n = nominal.n
    layout = dnismco_layout(n, g.nodes)
    x = layout.split(xi)
    q, dq, qm, dqm = split_state(y, n)
    qd, dqd, ddqd = build_reference(reference)(t)
    M_no = mass_matrix_expr(nominal, q)
    K = nominal.stiffness
    Jm = nominal.motor_inertias

    e = q - qd                                                      # (3)
    de = dq - dqd
    s = B.iss_surface(de, e, x["int_e"], g.k1, g.k2)                # (5)
    mu = mutation if mutation is not None else LawMutation()
    Psi = mu.psi_scale * B.blf_psi(e, g.ka)                         # (21)

    h_C = B.rbf_basis(ca.vertcat(q, dq), B.rbf_centres(2 * n, g.nodes, g.centre_span), g.b)
    h_G = B.rbf_basis(q, B.rbf_centres(n, g.nodes, g.centre_span), g.b)
    C_NN = B.rbfnn_C_matrix(x["W_C"], h_C, n)                       # (12), (38)
    G_NN = B.rbfnn_G_vector(x["W_G"], h_G, n)                       # (13), (39)

    Delta_hat = B.do_estimate(x["p"], dq, g.Ko)                     # (46)
    tauD_hat = B.do_torque(M_no, Delta_hat)                         # (48)

    k2_law = mu.integral_gain_scale * g.k2
    qmd = (mu.K1_sign * B.diag_times(g.K1, -s) - Psi                # (49)
           + ca.mtimes(M_no, ddqd - g.k1 * de - k2_law * e)
           + ca.mtimes(C_NN, dqd - g.k1 * e - k2_law * x["int_e"])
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
    drive_C = B.rbfnn_C_drive(h_C, dqr, r)
    drive_G = B.rbfnn_G_drive(h_G, r)
    dW_C = g.gamma_C * drive_C - g.gamma_C * g.eta_C * x["W_C"]     # (41)
    dW_G = g.gamma_G * drive_G - g.gamma_G * g.eta_G * x["W_G"]     # (42)
    nominal_accel = ca.solve(M_no, K * (qm - q) - ca.mtimes(C_NN, dq) - G_NN)   # (45)
    if mu.drop_do_gnn:      # a deliberately wrong observer: the G_NN term left out of (47)
        nominal_accel = nominal_accel + ca.solve(M_no, G_NN)
    dp = B.do_state_derivative(Delta_hat, nominal_accel, g.Ko)      # (47)

    Ko = B.column(g.Ko)
    do_input = -Ko * (nominal_accel + Ko * dq)                      # dp = -Ko p + do_input

    sig = dict(qd=qd, dqd=dqd, ddqd=ddqd, e=e, de=de, s=s, Psi=Psi, qmd=qmd, dqmd_hat=dqmd_hat,
               ddqmd_hat=ddqmd_hat, em=em, dem=dem, sm=sm, Delta_hat=Delta_hat, tauD_hat=tauD_hat,
               C_NN=ca.reshape(C_NN.T, n * n, 1), G_NN=G_NN, r=r, dqr=dqr, tau=tau)
    dxi = ca.vertcat(e, em, dW_C, dW_G, dp, dqmd_hat, ddqmd_hat)
    ka = B.column(g.ka)
    return _Laws(sig=sig, dxi=dxi, guard=ka ** 2 - e ** 2, drive_C=g.gamma_C * drive_C,
                 drive_G=g.gamma_G * drive_G, do_input=do_input)


def _sample_update(g: SimpleNamespace, Ts: ca.SX, xi: ca.SX, hist: ca.SX, laws: _Laws, hold: str,
                   n: int) -> ca.SX:
    """[xi; history] one controller sample Ts later, the measurement known only at samples.

    Integrals: rectangle rule.  RBFNN weights: exponential Euler (their sigma-modification
    decay exact).  ``hold="foh"`` (default): the DO (46)-(47) by ETD2 and the filter cascade
    (33)-(36) exactly, both for inputs extrapolated linearly from the last two samples (the
    history block keeps qmd and the DO input of the previous sample).  ``hold="zoh"``: the
    same blocks exactly for inputs held over the sample (exponential Euler); shown by the
    deployment study to lose stability at Ts = 1e-4 s.
    """
    x = dnismco_layout(n, g.nodes).split(xi)
    h = dnismco_history_layout(n).split(hist)
    sig = laws.sig
    Ko = B.column(g.Ko)
    if hold == "foh":
        p_next = B.exponential_ab2(x["p"], Ko, laws.do_input, h["do_input_prev"], Ts)
        a_next, b_next = B.filter_cascade_foh(x["a"], x["b"], sig["qmd"], h["qmd_prev"], g.zeta1, g.zeta2, Ts)
    elif hold == "zoh":
        p_next = B.exponential_euler(x["p"], Ko, laws.do_input, Ts)
        a_next, b_next = B.filter_cascade_zoh(x["a"], x["b"], sig["qmd"], g.zeta1, g.zeta2, Ts)
    else:
        raise ParameterError(f"build_dnismco: hold = {hold!r}: must be 'foh' or 'zoh'")
    return ca.vertcat(
        x["int_e"] + Ts * sig["e"],
        x["int_em"] + Ts * sig["em"],
        B.exponential_euler(x["W_C"], g.gamma_C * g.eta_C, laws.drive_C, Ts),
        B.exponential_euler(x["W_G"], g.gamma_G * g.eta_G, laws.drive_G, Ts),
        p_next, a_next, b_next,
        sig["qmd"], laws.do_input)


def _bake(f: ca.Function, name: str, p0: ca.DM) -> ca.Function:
    """``f`` with its last input (the parameter vector) replaced by the constant ``p0``."""
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in() - 1)]
    return ca.Function(name, ins, f(*ins, p0) if f.n_out() > 1 else [f(*ins, p0)],
                       [f.name_in(i) for i in range(f.n_in() - 1)],
                       [f.name_out(i) for i in range(f.n_out())], {"cse": True})


def build_dnismco(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams, *,
                  Ts: float = DEFAULT_TS, hold: str = "foh", mutation: LawMutation | None = None) -> Controller:
    """Build DNISMCO: virtual control (49), torque (25), updates (41)-(42), DO (46)-(48),
    filters (33)-(36), behind the :class:`~symbolic.controller.Controller` interface.

    Parameters
    ----------
    nominal : PlantParams
        The model the controller knows: M_no, K and Jm are taken from it.
    gains : DnismcoGains
    reference : ReferenceParams
        The desired trajectory q_d(t), known to the controller.
    Ts : float
        Default sample time [s] of the discrete-time update (a runtime parameter).
    hold : {"foh", "zoh"}
        Input model of the sampled-data update of the DO and the filters (see
        :func:`_sample_update`).
    mutation : LawMutation, optional
        A deliberately wrong law (for testing the verification); default the paper's.

    Returns
    -------
    Controller
        Functions ``fjrm_dnismco_init``, ``fjrm_dnismco_output``, ``fjrm_dnismco_dynamics``,
        ``fjrm_dnismco_signals`` (parameters substituted), and its ``parametric`` form with
        ``fjrm_dnismco_{init,output,dynamics,signals,guard,param_guard,init_sampled,update}_p``.
    """
    _check_dims(nominal, gains, reference)
    if hold not in ("foh", "zoh"):
        raise ParameterError(f"build_dnismco: hold = {hold!r}: must be 'foh' or 'zoh'")
    if not Ts > 0:
        raise ParameterError(f"build_dnismco: Ts = {Ts}: must be > 0")
    n = nominal.n
    layout = dnismco_layout(n, gains.nodes)
    playout = dnismco_param_layout(n)
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 4 * n)
    xi = ca.SX.sym("xi", layout.size)
    P = ca.SX.sym("p", playout.size)
    g, plant, Ts_sym = _unpack(P, n, gains)
    laws = _laws(g, plant, Ts_sym, reference, t, y, xi, mutation)
    history = dnismco_history_layout(n)
    xs = ca.SX.sym("xs", layout.size + history.size)     # sampled-data state [xi; history]
    laws_s = _laws(g, plant, Ts_sym, reference, t, y, xs[:layout.size], mutation)
    xs_next = _sample_update(g, Ts_sym, xs[:layout.size], xs[layout.size:], laws_s, hold, n)

    args, names = [t, y, xi, P], ["t", "y", "xi", "p"]
    opts = {"cse": True}
    output_p = ca.Function("fjrm_dnismco_output_p", args, [laws.sig["tau"]], names, ["tau"], opts)
    dynamics_p = ca.Function("fjrm_dnismco_dynamics_p", args, [laws.dxi], names, ["dxi"], opts)
    update_p = ca.Function("fjrm_dnismco_update_p", [t, y, xs, P], [xs_next], ["t", "y", "xs", "p"],
                           ["xs_next"], opts)
    guard_p = ca.Function("fjrm_dnismco_guard_p", args, [laws.guard], names, ["guard"], opts)
    signals_p = ca.Function("fjrm_dnismco_signals_p", args, [laws.sig[k] for k in DNISMCO_SIGNALS],
                            names, list(DNISMCO_SIGNALS), opts)
    positive = tuple(name for name in playout.names if name != "gravity")
    param_guard_p = ca.Function("fjrm_dnismco_param_guard_p", [P],
                                [ca.vertcat(*[P[playout.slice(k)] for k in positive])], ["p"], ["pg"])

    # Initial state: integrals and weights zero (Section 4), p(0) = -Ko dq(0), a(0) = qmd(0)
    # (34), b(0) = dqmd_hat(0) (36), which is then exactly 0.
    t0 = ca.SX.sym("t0")
    y0 = ca.SX.sym("y0", 4 * n)
    _, dq0, _, _ = split_state(y0, n)
    partial = ca.vertcat(ca.SX.zeros(2 * n + n * n * gains.nodes + n * gains.nodes),
                         B.do_initial_state(dq0, g.Ko), ca.SX.zeros(2 * n))
    qmd0 = signals_p(t0, y0, partial, P)[DNISMCO_SIGNALS.index("qmd")]
    with_a = ca.vertcat(partial[:layout.slice("a").start], qmd0, ca.SX.zeros(n))
    dqmd0 = signals_p(t0, y0, with_a, P)[DNISMCO_SIGNALS.index("dqmd_hat")]
    xi0 = ca.vertcat(with_a[:layout.slice("b").start], dqmd0)
    init_p = ca.Function("fjrm_dnismco_init_p", [t0, y0, P], [xi0], ["t0", "y0", "p"], ["xi0"], opts)
    # The history starts as if the previous sample equalled the first: no extrapolation at t0.
    do_input0 = _laws(g, plant, Ts_sym, reference, t0, y0, xi0, mutation).do_input
    init_sampled_p = ca.Function("fjrm_dnismco_init_sampled_p", [t0, y0, P],
                                 [ca.vertcat(xi0, xi0[layout.slice("a")], do_input0)],
                                 ["t0", "y0", "p"], ["xs0"], opts)

    defaults = dnismco_param_defaults(nominal, gains, Ts)
    parametric = ParametricController(
        params=playout, defaults=defaults, positive=positive, init=init_p, output=output_p,
        dynamics=dynamics_p, signals=signals_p, guard=guard_p, param_guard=param_guard_p,
        history=history, init_sampled=init_sampled_p, update=update_p, hold=hold)
    p0 = ca.DM(defaults)
    return Controller(name="dnismco" if mutation is None or mutation.is_identity else "dnismco_mutant",
                      n=n, layout=layout,
                      init=_bake(init_p, "fjrm_dnismco_init", p0),
                      output=_bake(output_p, "fjrm_dnismco_output", p0),
                      dynamics=_bake(dynamics_p, "fjrm_dnismco_dynamics", p0),
                      signals=_bake(signals_p, "fjrm_dnismco_signals", p0),
                      parametric=parametric)
