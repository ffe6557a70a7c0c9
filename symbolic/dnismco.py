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

The same construction gives the baselines that differ from DNISMCO in one ingredient
(:class:`Variant`, reading notes): LSS (no integral terms), NNC (no disturbance observer),
NN-TSMD (a terminal sliding-mode disturbance observer instead of the DO) and SNNC (one
lumped RBFNN per joint instead of the matrices C_NN, G_NN).  Their state blocks differ
accordingly: SNNC has ``W_S`` (n*l) instead of ``W_C``, ``W_G``; NNC has no ``p``; NN-TSMD
has ``zeta_o`` and ``int_sig`` (n each) instead of ``p``.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType, SimpleNamespace

import casadi as ca

from . import blocks as B
from .controller import Controller, ParametricController, VectorLayout, bake_parameters
from .params import DnismcoGains, ParameterError, PlantParams, ReferenceParams
from .plant import mass_matrix_expr, split_state
from .signals import build_reference

__all__ = ["build_dnismco", "dnismco_layout", "dnismco_history_layout", "dnismco_param_layout",
           "dnismco_param_defaults", "DNISMCO_SIGNALS", "DNISMCO_PARAM_DOCS", "DEFAULT_TS", "LawMutation",
           "Variant", "VARIANTS", "TsmdoGains"]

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
_TSMDO_BLOCKS = ("beta_o", "power_o", "switch_o")


@dataclass(frozen=True, kw_only=True)
class TsmdoGains:
    """Terminal sliding-mode disturbance observer of NN-TSMD (reading notes, ref [22])."""

    beta_o: float = 50.0      # beta [1/s^(2-p/q)], > 0
    power_o: float = 0.6      # p/q, in (0, 1)
    switch_o: float = 20.0    # l_d + eta_o [rad/s^2], > 0

    def __post_init__(self) -> None:
        for name in ("beta_o", "switch_o"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"TsmdoGains.{name} = {getattr(self, name)}: must be > 0")
        if not 0 < self.power_o < 1:
            raise ParameterError(f"TsmdoGains.power_o = {self.power_o}: must be in (0, 1)")


@dataclass(frozen=True, kw_only=True)
class Variant:
    """Which ingredients of DNISMCO a controller has (DNISMCO: all)."""

    name: str = "dnismco"
    integral: bool = True           # ISS (5)-(6); False: linear surfaces (LSS)
    observer: str = "do"            # "do" (46)-(48), "none" (NNC), "tsmdo" (NN-TSMD)
    approximator: str = "matrices"  # "matrices" (C_NN, G_NN) or "single" (SNNC)

    def __post_init__(self) -> None:
        if self.observer not in ("do", "none", "tsmdo"):
            raise ParameterError(f"Variant.observer = {self.observer!r}: must be 'do', 'none' or 'tsmdo'")
        if self.approximator not in ("matrices", "single"):
            raise ParameterError(f"Variant.approximator = {self.approximator!r}: must be 'matrices' or 'single'")


#: The DNISMCO family: the paper's controller and the baselines built from its blocks.
VARIANTS = MappingProxyType({
    "dnismco": Variant(),
    "lss": Variant(name="lss", integral=False),
    "nnc": Variant(name="nnc", observer="none"),
    "nn_tsmd": Variant(name="nn_tsmd", observer="tsmdo"),
    "snnc": Variant(name="snnc", approximator="single"),
})


#: One-line description and unit of each parameter block.
DNISMCO_PARAM_DOCS = MappingProxyType({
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
    "beta_o": "TSMDO gain beta [1/s^(2 - p/q)]",
    "power_o": "TSMDO fractional power p/q",
    "switch_o": "TSMDO switching gain l_d + eta_o [rad/s^2]",
})


def dnismco_layout(n: int, nodes: int, variant: Variant | None = None) -> VectorLayout:
    """State layout for n joints and l = ``nodes`` RBF nodes (DNISMCO by default)."""
    v = variant if variant is not None else Variant()
    nn = (("W_C", n * n * nodes), ("W_G", n * nodes)) if v.approximator == "matrices" else (("W_S", n * nodes),)
    obs = {"do": (("p", n),), "none": (), "tsmdo": (("zeta_o", n), ("int_sig", n))}[v.observer]
    return VectorLayout(blocks=(("int_e", n), ("int_em", n)) + nn + obs + (("a", n), ("b", n)))


def dnismco_history_layout(n: int, variant: Variant | None = None) -> VectorLayout:
    """What the sampled-data controller remembers of the previous sample (after xi)."""
    v = variant if variant is not None else Variant()
    extra = (("do_input_prev", n),) if v.observer == "do" else ()
    return VectorLayout(blocks=(("qmd_prev", n),) + extra)


def dnismco_param_layout(n: int, variant: Variant | None = None) -> VectorLayout:
    """Runtime parameter vector: the DnismcoGains fields, the sample time Ts, the nominal
    plant (lengths, masses, link inertias, stiffness, motor inertias, gravity), and for
    NN-TSMD the observer gains."""
    v = variant if variant is not None else Variant()
    names = _GAIN_BLOCKS + ("Ts",) + _PLANT_BLOCKS + (_TSMDO_BLOCKS if v.observer == "tsmdo" else ())
    return VectorLayout(blocks=tuple((name, n if name in _PER_JOINT else 1) for name in names))


def dnismco_param_defaults(nominal: PlantParams, gains: DnismcoGains, Ts: float = DEFAULT_TS,
                           tsmdo: TsmdoGains | None = None) -> tuple[float, ...]:
    """The parameter vector for ``nominal``, ``gains``, sample time ``Ts`` [s] (and ``tsmdo``)."""
    out: list[float] = []
    for name in _GAIN_BLOCKS:
        v = getattr(gains, name)
        out += list(v) if name in _PER_JOINT else [v]
    out.append(float(Ts))
    for name in _PLANT_BLOCKS:
        v = getattr(nominal, name)
        out += list(v) if name in _PER_JOINT else [v]
    if tsmdo is not None:
        out += [tsmdo.beta_o, tsmdo.power_o, tsmdo.switch_o]
    return tuple(float(v) for v in out)


def _check_dims(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams) -> None:
    n = nominal.n
    if gains.n != n:
        raise ParameterError(f"DnismcoGains: has {gains.n} joints, expected {n} (the plant's)")
    if reference.n != n:
        raise ParameterError(f"ReferenceParams: has {reference.n} joints, expected {n} (the plant's)")


def _unpack(P: ca.SX, n: int, gains: DnismcoGains, variant: Variant | None = None
            ) -> tuple[SimpleNamespace, SimpleNamespace, ca.SX]:
    """Gains-like and plant-like namespaces of expressions, and Ts, from the vector P."""
    v = variant if variant is not None else Variant()
    blocks = dnismco_param_layout(n, v).split(P)
    extra = {k: blocks[k] for k in _TSMDO_BLOCKS} if v.observer == "tsmdo" else {}
    g = SimpleNamespace(**{k: blocks[k] for k in _GAIN_BLOCKS}, **extra, nodes=gains.nodes,
                        centre_span=gains.centre_span, variant=v)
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
    drives: tuple      # (block, decay rate, input) of each weight update, (41)-(42)
    do_input: ca.SX    # -Ko (nominal accel + Ko dq), the input of (47) (zero without the DO)
    obs_dxi: tuple     # the observer states' derivatives


def _laws(g: SimpleNamespace, nominal: SimpleNamespace, Ts: ca.SX, reference: ReferenceParams,
          t: ca.SX, y: ca.SX, xi: ca.SX, mutation: LawMutation | None = None) -> _Laws:
    n = nominal.n
    v: Variant = g.variant
    layout = dnismco_layout(n, g.nodes, v)
    x = layout.split(xi)
    q, dq, qm, dqm = split_state(y, n)
    qd, dqd, ddqd = build_reference(reference)(t)
    M_no = mass_matrix_expr(nominal, q)
    K = nominal.stiffness
    Jm = nominal.motor_inertias
    k2 = g.k2 if v.integral else 0                                  # LSS: no integral terms

    e = q - qd                                                      # (3)
    de = dq - dqd
    s = B.iss_surface(de, e, x["int_e"], g.k1, k2)                  # (5)
    mu = mutation if mutation is not None else LawMutation()
    Psi = mu.psi_scale * B.blf_psi(e, g.ka)                         # (21)
    k2_law = mu.integral_gain_scale * k2

    r = B.nn_auxiliary_r(de, e, g.Lambda)                           # (43)
    dqr = B.nn_reference_velocity(dqd, e, g.Lambda)                 # (44)
    if v.approximator == "matrices":
        h_C = B.rbf_basis(ca.vertcat(q, dq), B.rbf_centres(2 * n, g.nodes, g.centre_span), g.b)
        h_G = B.rbf_basis(q, B.rbf_centres(n, g.nodes, g.centre_span), g.b)
        C_NN = B.rbfnn_C_matrix(x["W_C"], h_C, n)                   # (12), (38)
        G_NN = B.rbfnn_G_vector(x["W_G"], h_G, n)                   # (13), (39)
        model_term = ca.mtimes(C_NN, dqd - g.k1 * e - k2_law * x["int_e"]) + G_NN
        model_accel = ca.mtimes(C_NN, dq) + G_NN
        drives = [("W_C", g.gamma_C * g.eta_C, g.gamma_C * B.rbfnn_C_drive(h_C, dqr, r)),     # (41)
                  ("W_G", g.gamma_G * g.eta_G, g.gamma_G * B.rbfnn_G_drive(h_G, r))]         # (42)
    else:   # SNNC: one network per joint for the lumped term, updated like (42)
        h_S = B.rbf_basis(ca.vertcat(q, dq), B.rbf_centres(2 * n, g.nodes, g.centre_span), g.b)
        F_NN = B.rbfnn_G_vector(x["W_S"], h_S, n)
        C_NN = ca.SX.zeros(n, n)
        G_NN = F_NN
        model_term = F_NN
        model_accel = F_NN
        drives = [("W_S", g.gamma_G * g.eta_G, g.gamma_G * B.rbfnn_G_drive(h_S, r))]

    nominal_accel = ca.solve(M_no, K * (qm - q) - model_accel)      # (45)
    if mu.drop_do_gnn:      # a deliberately wrong observer: the G_NN term left out of (47)
        nominal_accel = nominal_accel + ca.solve(M_no, G_NN)
    Ko = B.column(g.Ko)
    obs_dxi: list[ca.SX] = []
    do_input = ca.SX.zeros(n)
    if v.observer == "do":
        Delta_hat = B.do_estimate(x["p"], dq, g.Ko)                 # (46)
        obs_dxi = [B.do_state_derivative(Delta_hat, nominal_accel, g.Ko)]   # (47)
        do_input = -Ko * (nominal_accel + Ko * dq)                  # dp = -Ko p + do_input
    elif v.observer == "tsmdo":
        # d zeta/dt = nominal accel + nu, z = dq - zeta, s_o = z + beta int sig^(p/q)(z),
        # nu = beta sig^(p/q)(z) + (l_d + eta_o) sign(s_o), Delta_hat = nu.
        z = dq - x["zeta_o"]
        sig_z = ca.sign(z) * ca.fabs(z) ** g.power_o
        s_o = z + g.beta_o * x["int_sig"]
        Delta_hat = g.beta_o * sig_z + g.switch_o * ca.sign(s_o)
        obs_dxi = [nominal_accel + Delta_hat, sig_z]
    else:   # NNC: no observer
        Delta_hat = ca.SX.zeros(n)
    tauD_hat = B.do_torque(M_no, Delta_hat)                         # (48)

    qmd = (mu.K1_sign * B.diag_times(g.K1, -s) - Psi                # (49)
           + ca.mtimes(M_no, ddqd - g.k1 * de - k2_law * e)
           + model_term - tauD_hat) / K + qd

    dqmd_hat = B.first_order_filter_derivative(x["a"], qmd, g.zeta1)        # (33)
    ddqmd_hat = B.first_order_filter_derivative(x["b"], dqmd_hat, g.zeta2)  # (35)

    em = qm - qmd                                                   # (4)
    dem = dqm - dqmd_hat
    sm = B.iss_surface(dem, em, x["int_em"], g.k1, k2)              # (6)
    tau = (B.diag_times(g.K2, -sm) - em                             # (25) with filter estimates
           + Jm * (ddqmd_hat - g.k1 * dem - k2 * em) + K * (qmd - qd))

    dW = [drive - lam * x[name] for name, lam, drive in drives]
    sig = dict(qd=qd, dqd=dqd, ddqd=ddqd, e=e, de=de, s=s, Psi=Psi, qmd=qmd, dqmd_hat=dqmd_hat,
               ddqmd_hat=ddqmd_hat, em=em, dem=dem, sm=sm, Delta_hat=Delta_hat, tauD_hat=tauD_hat,
               C_NN=ca.reshape(C_NN.T, n * n, 1), G_NN=G_NN, r=r, dqr=dqr, tau=tau)
    dxi = ca.vertcat(e, em, *dW, *obs_dxi, dqmd_hat, ddqmd_hat)
    ka = B.column(g.ka)
    return _Laws(sig=sig, dxi=dxi, guard=ka ** 2 - e ** 2, drives=tuple(drives), do_input=do_input,
                 obs_dxi=tuple(obs_dxi))


def _sample_update(g: SimpleNamespace, Ts: ca.SX, xi: ca.SX, hist: ca.SX, laws: _Laws, hold: str,
                   n: int) -> ca.SX:
    """[xi; history] one controller sample Ts later, the measurement known only at samples.

    Integrals: rectangle rule.  RBFNN weights: exponential Euler (their sigma-modification
    decay exact).  ``hold="foh"`` (default): the DO (46)-(47) by ETD2 and the filter cascade
    (33)-(36) exactly, both for inputs extrapolated linearly from the last two samples (the
    history block keeps qmd and the DO input of the previous sample).  ``hold="zoh"``: the
    same blocks exactly for inputs held over the sample (exponential Euler); shown by the
    deployment study to lose stability at Ts = 1e-4 s.  The TSMDO of NN-TSMD (not stiff,
    but discontinuous) advances by explicit Euler.
    """
    v: Variant = g.variant
    x = dnismco_layout(n, g.nodes, v).split(xi)
    h = dnismco_history_layout(n, v).split(hist)
    sig = laws.sig
    Ko = B.column(g.Ko)
    if hold == "foh":
        a_next, b_next = B.filter_cascade_foh(x["a"], x["b"], sig["qmd"], h["qmd_prev"], g.zeta1, g.zeta2, Ts)
    elif hold == "zoh":
        a_next, b_next = B.filter_cascade_zoh(x["a"], x["b"], sig["qmd"], g.zeta1, g.zeta2, Ts)
    else:
        raise ParameterError(f"build_dnismco: hold = {hold!r}: must be 'foh' or 'zoh'")
    if v.observer == "do":
        obs = [B.exponential_ab2(x["p"], Ko, laws.do_input, h["do_input_prev"], Ts) if hold == "foh"
               else B.exponential_euler(x["p"], Ko, laws.do_input, Ts)]
    elif v.observer == "tsmdo":
        obs = [x["zeta_o"] + Ts * laws.obs_dxi[0], x["int_sig"] + Ts * laws.obs_dxi[1]]
    else:
        obs = []
    weights = [B.exponential_euler(x[name], lam, drive, Ts) for name, lam, drive in laws.drives]
    history = [sig["qmd"]] + ([laws.do_input] if v.observer == "do" else [])
    return ca.vertcat(x["int_e"] + Ts * sig["e"], x["int_em"] + Ts * sig["em"], *weights, *obs,
                      a_next, b_next, *history)


def build_dnismco(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams, *,
                  Ts: float = DEFAULT_TS, hold: str = "foh", mutation: LawMutation | None = None,
                  variant: Variant | None = None, tsmdo: TsmdoGains | None = None) -> Controller:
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
    variant : Variant, optional
        A baseline of the DNISMCO family (:data:`VARIANTS`); default DNISMCO itself.
    tsmdo : TsmdoGains, optional
        Observer gains of NN-TSMD (default :class:`TsmdoGains`).

    Returns
    -------
    Controller
        Functions ``fjrm_<name>_init``, ``_output``, ``_dynamics``, ``_signals`` (parameters
        substituted), and its ``parametric`` form with
        ``fjrm_<name>_{init,output,dynamics,signals,guard,param_guard,init_sampled,update}_p``.
    """
    _check_dims(nominal, gains, reference)
    v = variant if variant is not None else Variant()
    if hold not in ("foh", "zoh"):
        raise ParameterError(f"build_dnismco: hold = {hold!r}: must be 'foh' or 'zoh'")
    if not Ts > 0:
        raise ParameterError(f"build_dnismco: Ts = {Ts}: must be > 0")
    n = nominal.n
    name = v.name if mutation is None or mutation.is_identity else f"{v.name}_mutant"
    layout = dnismco_layout(n, gains.nodes, v)
    playout = dnismco_param_layout(n, v)
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 4 * n)
    xi = ca.SX.sym("xi", layout.size)
    P = ca.SX.sym("p", playout.size)
    g, plant, Ts_sym = _unpack(P, n, gains, v)
    laws = _laws(g, plant, Ts_sym, reference, t, y, xi, mutation)
    history = dnismco_history_layout(n, v)
    xs = ca.SX.sym("xs", layout.size + history.size)     # sampled-data state [xi; history]
    laws_s = _laws(g, plant, Ts_sym, reference, t, y, xs[:layout.size], mutation)
    xs_next = _sample_update(g, Ts_sym, xs[:layout.size], xs[layout.size:], laws_s, hold, n)

    px = f"fjrm_{v.name}"
    args, names = [t, y, xi, P], ["t", "y", "xi", "p"]
    opts = {"cse": True}
    output_p = ca.Function(f"{px}_output_p", args, [laws.sig["tau"]], names, ["tau"], opts)
    dynamics_p = ca.Function(f"{px}_dynamics_p", args, [laws.dxi], names, ["dxi"], opts)
    update_p = ca.Function(f"{px}_update_p", [t, y, xs, P], [xs_next], ["t", "y", "xs", "p"],
                           ["xs_next"], opts)
    guard_p = ca.Function(f"{px}_guard_p", args, [laws.guard], names, ["guard"], opts)
    signals_p = ca.Function(f"{px}_signals_p", args, [laws.sig[k] for k in DNISMCO_SIGNALS],
                            names, list(DNISMCO_SIGNALS), opts)
    positive = tuple(b for b in playout.names if b != "gravity")
    pg = [P[playout.slice(k)] for k in positive]
    if v.observer == "tsmdo":       # p/q must also stay below 1
        pg.append(1 - P[playout.slice("power_o")])
    param_guard_p = ca.Function(f"{px}_param_guard_p", [P], [ca.vertcat(*pg)], ["p"], ["pg"])

    # Initial state: integrals and weights zero (Section 4); DO p(0) = -Ko dq(0) (so
    # Delta_hat(0) = 0); TSMDO zeta(0) = dq(0), int sig(0) = 0; a(0) = qmd(0) (34) and
    # b(0) = dqmd_hat(0) (36), which is then exactly 0.
    t0 = ca.SX.sym("t0")
    y0 = ca.SX.sym("y0", 4 * n)
    _, dq0, _, _ = split_state(y0, n)
    obs0 = {"do": [B.do_initial_state(dq0, g.Ko)], "none": [], "tsmdo": [dq0, ca.SX.zeros(n)]}[v.observer]
    a_at = layout.slice("a").start
    partial = ca.vertcat(ca.SX.zeros(a_at - sum(o.numel() for o in obs0)), *obs0, ca.SX.zeros(2 * n))
    qmd0 = signals_p(t0, y0, partial, P)[DNISMCO_SIGNALS.index("qmd")]
    with_a = ca.vertcat(partial[:a_at], qmd0, ca.SX.zeros(n))
    dqmd0 = signals_p(t0, y0, with_a, P)[DNISMCO_SIGNALS.index("dqmd_hat")]
    xi0 = ca.vertcat(with_a[:layout.slice("b").start], dqmd0)
    init_p = ca.Function(f"{px}_init_p", [t0, y0, P], [xi0], ["t0", "y0", "p"], ["xi0"], opts)
    # The history starts as if the previous sample equalled the first: no extrapolation at t0.
    hist0 = [xi0[layout.slice("a")]]
    if v.observer == "do":
        hist0.append(_laws(g, plant, Ts_sym, reference, t0, y0, xi0, mutation).do_input)
    init_sampled_p = ca.Function(f"{px}_init_sampled_p", [t0, y0, P], [ca.vertcat(xi0, *hist0)],
                                 ["t0", "y0", "p"], ["xs0"], opts)

    defaults = dnismco_param_defaults(nominal, gains, Ts,
                                      (tsmdo if tsmdo is not None else TsmdoGains()) if v.observer == "tsmdo"
                                      else None)
    parametric = ParametricController(
        params=playout, defaults=defaults, positive=positive, init=init_p, output=output_p,
        dynamics=dynamics_p, signals=signals_p, guard=guard_p, param_guard=param_guard_p,
        history=history, init_sampled=init_sampled_p, update=update_p, hold=hold)
    p0 = ca.DM(defaults)
    return Controller(name=name, n=n, layout=layout,
                      init=bake_parameters(init_p, f"{px}_init", p0),
                      output=bake_parameters(output_p, f"{px}_output", p0),
                      dynamics=bake_parameters(dynamics_p, f"{px}_dynamics", p0),
                      signals=bake_parameters(signals_p, f"{px}_signals", p0),
                      parametric=parametric)
