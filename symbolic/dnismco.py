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
from .controller import Controller, ParametricController, ParamVector, VectorLayout, bake_parameters
from .declare import declarations, runtime_values
from .params import SAMPLE_TIME, DnismcoGains, ParameterError, PlantParams, ReferenceParams, TsmdoGains
from .plant import mass_matrix_expr, split_state
from .signals import build_reference

__all__ = ["build_dnismco", "dnismco_layout", "dnismco_history_layout", "dnismco_param_layout",
           "dnismco_param_vector", "dnismco_param_defaults", "DNISMCO_SIGNALS", "DEFAULT_TS", "LawMutation",
           "Variant", "VARIANTS", "Observer", "OBSERVERS", "Approximator", "APPROXIMATORS", "Hold", "HOLDS"]

#: Names of the outputs of ``fjrm_dnismco_signals``, in order.
DNISMCO_SIGNALS = ("qd", "dqd", "ddqd", "e", "de", "s", "Psi", "qmd", "dqmd_hat", "ddqmd_hat",
                   "em", "dem", "sm", "Delta_hat", "tauD_hat", "C_NN", "G_NN", "r", "dqr", "tau")

#: Default controller sample time of the discrete-time update [s] (the declared default of Ts).
DEFAULT_TS = 1e-4


# ---- the sampled-data input model of the DO and the filters ----------------------------------

@dataclass(frozen=True)
class Hold:
    """How the sampled-data update models the DO input and q_md between samples."""

    name: str
    doc: str

    def filters(self, x: dict, sig: dict, h: dict, g: SimpleNamespace, Ts: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(a, b) one sample later: the filter cascade (33)-(36)."""
        raise NotImplementedError

    def do_state(self, p: ca.SX, Ko: ca.SX, do_input: ca.SX, do_input_prev: ca.SX, Ts: ca.SX) -> ca.SX:
        """The DO state p (46)-(47) one sample later."""
        raise NotImplementedError


class _FirstOrderHold(Hold):
    def filters(self, x, sig, h, g, Ts):
        return B.filter_cascade_foh(x["a"], x["b"], sig["qmd"], h["qmd_prev"], g.zeta1, g.zeta2, Ts)

    def do_state(self, p, Ko, do_input, do_input_prev, Ts):
        return B.exponential_ab2(p, Ko, do_input, do_input_prev, Ts)


class _ZeroOrderHold(Hold):
    def filters(self, x, sig, h, g, Ts):
        return B.filter_cascade_zoh(x["a"], x["b"], sig["qmd"], g.zeta1, g.zeta2, Ts)

    def do_state(self, p, Ko, do_input, do_input_prev, Ts):
        return B.exponential_euler(p, Ko, do_input, Ts)


#: Input models of the sampled-data update, by name.
HOLDS = MappingProxyType({
    "foh": _FirstOrderHold("foh", "inputs extrapolated linearly from the last two samples (ETD2, exact FOH "
                                  "filter cascade)"),
    "zoh": _ZeroOrderHold("zoh", "inputs held over the sample (exponential Euler, exact ZOH filter cascade)"),
})


def _hold(name: str) -> Hold:
    if name not in HOLDS:
        raise ParameterError(f"build_dnismco: hold = {name!r}: must be one of {', '.join(repr(k) for k in HOLDS)}")
    return HOLDS[name]


# ---- disturbance observers: (46)-(48), none, or the terminal sliding-mode observer ------------

@dataclass(frozen=True)
class ObserverOutput:
    """What an observer contributes to the laws."""

    Delta_hat: ca.SX        # disturbance estimate (n,), input of (48)
    dxi: tuple              # derivatives of its state blocks
    do_input: ca.SX         # the input c of its linear part dp = -Ko p + c (zeros if none)


class Observer:
    """A disturbance-estimation strategy of the DNISMCO family: it owns its state blocks,
    its runtime parameters, its estimate, its sample update and its initial state."""

    name = "observer"
    #: Record of its own runtime parameters (None: none beyond DnismcoGains).
    gains: type | None = None

    def state_blocks(self, n: int) -> tuple[tuple[str, int], ...]:
        return ()

    def history_blocks(self, n: int) -> tuple[tuple[str, int], ...]:
        """What the sampled-data update remembers of the previous sample."""
        return ()

    def estimate(self, x: dict, dq: ca.SX, g: SimpleNamespace, nominal_accel: ca.SX) -> ObserverOutput:
        raise NotImplementedError

    def sample_update(self, x: dict, h: dict, g: SimpleNamespace, obs: ObserverOutput, hold: Hold,
                      Ts: ca.SX) -> list:
        return []

    def history(self, obs: ObserverOutput) -> list:
        return []

    def initial_state(self, dq0: ca.SX, g: SimpleNamespace) -> list:
        return []


class _DisturbanceObserver(Observer):
    """The paper's DO (46)-(48)."""

    name = "do"

    def state_blocks(self, n):
        return (("p", n),)

    def history_blocks(self, n):
        return (("do_input_prev", n),)

    def estimate(self, x, dq, g, nominal_accel):
        Ko = B.column(g.Ko)
        Delta_hat = B.do_estimate(x["p"], dq, g.Ko)                 # (46)
        dp = B.do_state_derivative(Delta_hat, nominal_accel, g.Ko)  # (47)
        return ObserverOutput(Delta_hat=Delta_hat, dxi=(dp,),
                              do_input=-Ko * (nominal_accel + Ko * dq))   # dp = -Ko p + do_input

    def sample_update(self, x, h, g, obs, hold, Ts):
        return [hold.do_state(x["p"], B.column(g.Ko), obs.do_input, h["do_input_prev"], Ts)]

    def history(self, obs):
        return [obs.do_input]

    def initial_state(self, dq0, g):
        return [B.do_initial_state(dq0, g.Ko)]      # p(0) = -Ko dq(0): Delta_hat(0) = 0


class _NoObserver(Observer):
    """NNC: no disturbance estimate."""

    name = "none"

    def estimate(self, x, dq, g, nominal_accel):
        n = dq.numel()
        return ObserverOutput(Delta_hat=ca.SX.zeros(n), dxi=(), do_input=ca.SX.zeros(n))


class _TerminalSlidingModeObserver(Observer):
    """NN-TSMD's observer (reading notes, ref [22]):

        d zeta/dt = nominal accel + nu, z = dq - zeta, s_o = z + beta int sig^(p/q)(z),
        nu = beta sig^(p/q)(z) + (l_d + eta_o) sign(s_o), Delta_hat = nu.

    Not stiff but discontinuous: its sample update is explicit Euler."""

    name = "tsmdo"
    gains = TsmdoGains

    def state_blocks(self, n):
        return (("zeta_o", n), ("int_sig", n))

    def estimate(self, x, dq, g, nominal_accel):
        z = dq - x["zeta_o"]
        sig_z = ca.sign(z) * ca.fabs(z) ** g.power_o
        s_o = z + g.beta_o * x["int_sig"]
        Delta_hat = g.beta_o * sig_z + g.switch_o * ca.sign(s_o)
        return ObserverOutput(Delta_hat=Delta_hat, dxi=(nominal_accel + Delta_hat, sig_z),
                              do_input=ca.SX.zeros(dq.numel()))

    def sample_update(self, x, h, g, obs, hold, Ts):
        return [x["zeta_o"] + Ts * obs.dxi[0], x["int_sig"] + Ts * obs.dxi[1]]

    def initial_state(self, dq0, g):
        return [dq0, ca.SX.zeros(dq0.numel())]      # zeta(0) = dq(0), int sig(0) = 0


#: The observers of the family, by name.
OBSERVERS = MappingProxyType({o.name: o for o in (_DisturbanceObserver(), _NoObserver(),
                                                   _TerminalSlidingModeObserver())})


# ---- approximators of the unknown link terms: (38)-(42), or one lumped network ---------------

@dataclass(frozen=True)
class ApproximatorOutput:
    C_NN: ca.SX
    G_NN: ca.SX
    model_term: ca.SX       # the RBFNN term of (49)
    model_accel: ca.SX      # the RBFNN term of the nominal acceleration (45)
    drives: tuple           # (block, decay rate, input) of each weight update


class Approximator:
    """An RBFNN strategy of the DNISMCO family: its weight blocks and its terms of (49), (45)."""

    name = "approximator"

    def state_blocks(self, n: int, nodes: int) -> tuple[tuple[str, int], ...]:
        raise NotImplementedError

    def terms(self, x: dict, g: SimpleNamespace, q: ca.SX, dq: ca.SX, dqd: ca.SX, e: ca.SX, k2_law,
              r: ca.SX, dqr: ca.SX) -> ApproximatorOutput:
        raise NotImplementedError


class _MatrixNetworks(Approximator):
    """C_NN (38) and G_NN (39), updated by (41)-(42)."""

    name = "matrices"

    def state_blocks(self, n, nodes):
        return (("W_C", n * n * nodes), ("W_G", n * nodes))

    def terms(self, x, g, q, dq, dqd, e, k2_law, r, dqr):
        n = q.numel()
        h_C = B.rbf_basis(ca.vertcat(q, dq), B.rbf_centres(2 * n, g.nodes, g.centre_span), g.b)
        h_G = B.rbf_basis(q, B.rbf_centres(n, g.nodes, g.centre_span), g.b)
        C_NN = B.rbfnn_C_matrix(x["W_C"], h_C, n)                   # (12), (38)
        G_NN = B.rbfnn_G_vector(x["W_G"], h_G, n)                   # (13), (39)
        return ApproximatorOutput(
            C_NN=C_NN, G_NN=G_NN,
            model_term=ca.mtimes(C_NN, dqd - g.k1 * e - k2_law * x["int_e"]) + G_NN,
            model_accel=ca.mtimes(C_NN, dq) + G_NN,
            drives=(("W_C", g.gamma_C * g.eta_C, g.gamma_C * B.rbfnn_C_drive(h_C, dqr, r)),     # (41)
                    ("W_G", g.gamma_G * g.eta_G, g.gamma_G * B.rbfnn_G_drive(h_G, r))))        # (42)


class _SingleNetwork(Approximator):
    """SNNC: one network per joint for the lumped term, updated like (42)."""

    name = "single"

    def state_blocks(self, n, nodes):
        return (("W_S", n * nodes),)

    def terms(self, x, g, q, dq, dqd, e, k2_law, r, dqr):
        n = q.numel()
        h_S = B.rbf_basis(ca.vertcat(q, dq), B.rbf_centres(2 * n, g.nodes, g.centre_span), g.b)
        F_NN = B.rbfnn_G_vector(x["W_S"], h_S, n)
        return ApproximatorOutput(C_NN=ca.SX.zeros(n, n), G_NN=F_NN, model_term=F_NN, model_accel=F_NN,
                                  drives=(("W_S", g.gamma_G * g.eta_G, g.gamma_G * B.rbfnn_G_drive(h_S, r)),))


#: The approximators of the family, by name.
APPROXIMATORS = MappingProxyType({a.name: a for a in (_MatrixNetworks(), _SingleNetwork())})


@dataclass(frozen=True, kw_only=True)
class Variant:
    """Which ingredients of DNISMCO a controller has (DNISMCO: all)."""

    name: str = "dnismco"
    integral: bool = True                                   # ISS (5)-(6); False: linear surfaces (LSS)
    observer: Observer = OBSERVERS["do"]                    # (46)-(48), none (NNC), TSMDO (NN-TSMD)
    approximator: Approximator = APPROXIMATORS["matrices"]  # C_NN, G_NN; or one network (SNNC)

    def __post_init__(self) -> None:
        if not isinstance(self.observer, Observer):
            raise ParameterError(f"Variant.observer = {self.observer!r}: must be one of OBSERVERS "
                                 f"({', '.join(OBSERVERS)})")
        if not isinstance(self.approximator, Approximator):
            raise ParameterError(f"Variant.approximator = {self.approximator!r}: must be one of APPROXIMATORS "
                                 f"({', '.join(APPROXIMATORS)})")


#: The DNISMCO family: the paper's controller and the baselines built from its blocks.
VARIANTS = MappingProxyType({
    "dnismco": Variant(),
    "lss": Variant(name="lss", integral=False),
    "nnc": Variant(name="nnc", observer=OBSERVERS["none"]),
    "nn_tsmd": Variant(name="nn_tsmd", observer=OBSERVERS["tsmdo"]),
    "snnc": Variant(name="snnc", approximator=APPROXIMATORS["single"]),
})


def dnismco_layout(n: int, nodes: int, variant: Variant | None = None) -> VectorLayout:
    """State layout for n joints and l = ``nodes`` RBF nodes (DNISMCO by default)."""
    v = variant if variant is not None else Variant()
    return VectorLayout(blocks=(("int_e", n), ("int_em", n)) + v.approximator.state_blocks(n, nodes)
                        + v.observer.state_blocks(n) + (("a", n), ("b", n)))


def dnismco_history_layout(n: int, variant: Variant | None = None) -> VectorLayout:
    """What the sampled-data controller remembers of the previous sample (after xi)."""
    v = variant if variant is not None else Variant()
    return VectorLayout(blocks=(("qmd_prev", n),) + v.observer.history_blocks(n))


def dnismco_param_vector(n: int, variant: Variant | None = None,
                         gains_type: type = DnismcoGains) -> ParamVector:
    """Runtime parameter vector: the runtime fields of ``gains_type`` (DnismcoGains), the
    sample time Ts, the nominal plant's runtime fields, and the observer's own parameters."""
    v = variant if variant is not None else Variant()
    parts: list[tuple[object, bool]] = [(gains_type, False), (("Ts", SAMPLE_TIME), False), (PlantParams, True)]
    if v.observer.gains is not None:
        parts.append((v.observer.gains, False))
    return ParamVector.of(n, *parts)


def dnismco_param_layout(n: int, variant: Variant | None = None, gains_type: type = DnismcoGains) -> VectorLayout:
    """The blocks of :func:`dnismco_param_vector`."""
    return dnismco_param_vector(n, variant, gains_type).layout


def dnismco_param_defaults(nominal: PlantParams, gains: DnismcoGains, Ts: float = DEFAULT_TS,
                           observer_gains: object | None = None) -> tuple[float, ...]:
    """The parameter vector for ``nominal``, ``gains``, sample time ``Ts`` [s] and the
    observer's own parameter record (NN-TSMD), in :func:`dnismco_param_vector` order."""
    out = runtime_values(gains) + [float(Ts)] + runtime_values(nominal)
    if observer_gains is not None:
        out += runtime_values(observer_gains)
    return tuple(float(v) for v in out)


def _check_dims(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams) -> None:
    n = nominal.n
    if gains.n != n:
        raise ParameterError(f"DnismcoGains: has {gains.n} joints, expected {n} (the plant's)")
    if reference.n != n:
        raise ParameterError(f"ReferenceParams: has {reference.n} joints, expected {n} (the plant's)")


def _unpack(P: ca.SX, n: int, gains: DnismcoGains, variant: Variant) -> tuple[SimpleNamespace, SimpleNamespace, ca.SX]:
    """Gains-like and plant-like namespaces of expressions, and Ts, from the vector P."""
    blocks = dnismco_param_layout(n, variant, type(gains)).split(P)
    plant_names = {k for k, _ in declarations(PlantParams)}
    g = SimpleNamespace(**{k: v for k, v in blocks.items() if k not in plant_names and k != "Ts"},
                        nodes=gains.nodes, centre_span=gains.centre_span, variant=variant)
    plant = SimpleNamespace(**{k: v for k, v in blocks.items() if k in plant_names}, n=n)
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
    drives: tuple             # (block, decay rate, input) of each weight update, (41)-(42)
    observer: ObserverOutput


def _laws(g: SimpleNamespace, nominal: SimpleNamespace, reference: ReferenceParams,
          t: ca.SX, y: ca.SX, xi: ca.SX, mutation: LawMutation | None = None) -> _Laws:
    """The continuous-time laws: errors (3)-(4), ISS (5)-(6), BLF (21), RBFNN (38)-(44),
    nominal acceleration (45), DO (46)-(48), virtual control (49), filters (33)-(36) and the
    torque (25) with the filter estimates."""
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
    nn = v.approximator.terms(x, g, q, dq, dqd, e, k2_law, r, dqr)  # (38)-(42)

    nominal_accel = ca.solve(M_no, K * (qm - q) - nn.model_accel)   # (45)
    if mu.drop_do_gnn:      # a deliberately wrong observer: the G_NN term left out of (47)
        nominal_accel = nominal_accel + ca.solve(M_no, nn.G_NN)
    obs = v.observer.estimate(x, dq, g, nominal_accel)             # (46)-(47) or a baseline's
    tauD_hat = B.do_torque(M_no, obs.Delta_hat)                     # (48)

    qmd = (mu.K1_sign * B.diag_times(g.K1, -s) - Psi                # (49)
           + ca.mtimes(M_no, ddqd - g.k1 * de - k2_law * e)
           + nn.model_term - tauD_hat) / K + qd

    dqmd_hat = B.first_order_filter_derivative(x["a"], qmd, g.zeta1)        # (33)
    ddqmd_hat = B.first_order_filter_derivative(x["b"], dqmd_hat, g.zeta2)  # (35)

    em = qm - qmd                                                   # (4)
    dem = dqm - dqmd_hat
    sm = B.iss_surface(dem, em, x["int_em"], g.k1, k2)              # (6)
    tau = (B.diag_times(g.K2, -sm) - em                             # (25) with filter estimates
           + Jm * (ddqmd_hat - g.k1 * dem - k2 * em) + K * (qmd - qd))

    dW = [drive - lam * x[name] for name, lam, drive in nn.drives]
    sig = dict(qd=qd, dqd=dqd, ddqd=ddqd, e=e, de=de, s=s, Psi=Psi, qmd=qmd, dqmd_hat=dqmd_hat,
               ddqmd_hat=ddqmd_hat, em=em, dem=dem, sm=sm, Delta_hat=obs.Delta_hat, tauD_hat=tauD_hat,
               C_NN=ca.reshape(nn.C_NN.T, n * n, 1), G_NN=nn.G_NN, r=r, dqr=dqr, tau=tau)
    dxi = ca.vertcat(e, em, *dW, *obs.dxi, dqmd_hat, ddqmd_hat)
    ka = B.column(g.ka)
    return _Laws(sig=sig, dxi=dxi, guard=ka ** 2 - e ** 2, drives=nn.drives, observer=obs)


def _sample_update(g: SimpleNamespace, Ts: ca.SX, xi: ca.SX, hist: ca.SX, laws: _Laws, hold: Hold,
                   n: int) -> ca.SX:
    """[xi; history] one controller sample Ts later, the measurement known only at samples.

    Integrals: rectangle rule.  RBFNN weights: exponential Euler (their sigma-modification
    decay exact).  ``hold`` foh (default): the DO (46)-(47) by ETD2 and the filter cascade
    (33)-(36) exactly, both for inputs extrapolated linearly from the last two samples (the
    history block keeps qmd and the DO input of the previous sample).  zoh: the same blocks
    exactly for inputs held over the sample (exponential Euler); shown by the deployment
    study to lose stability at Ts = 1e-4 s.  Each observer advances by its own update.
    """
    v: Variant = g.variant
    x = dnismco_layout(n, g.nodes, v).split(xi)
    h = dnismco_history_layout(n, v).split(hist)
    sig = laws.sig
    a_next, b_next = hold.filters(x, sig, h, g, Ts)
    obs = v.observer.sample_update(x, h, g, laws.observer, hold, Ts)
    weights = [B.exponential_euler(x[name], lam, drive, Ts) for name, lam, drive in laws.drives]
    history = [sig["qmd"]] + v.observer.history(laws.observer)
    return ca.vertcat(x["int_e"] + Ts * sig["e"], x["int_em"] + Ts * sig["em"], *weights, *obs,
                      a_next, b_next, *history)


def build_dnismco(nominal: PlantParams, gains: DnismcoGains, reference: ReferenceParams, *,
                  Ts: float = DEFAULT_TS, hold: str = "foh", mutation: LawMutation | None = None,
                  variant: Variant | None = None, observer_gains: object | None = None) -> Controller:
    """Build DNISMCO: virtual control (49), torque (25), updates (41)-(42), DO (46)-(48),
    filters (33)-(36), behind the :class:`~symbolic.controller.Controller` interface.

    Parameters
    ----------
    nominal : PlantParams
        The model the controller knows: M_no, K and Jm are taken from it.
    gains : DnismcoGains
        Or a subclass: every runtime field it declares becomes a block of p.
    reference : ReferenceParams
        The desired trajectory q_d(t), known to the controller.
    Ts : float
        Default sample time [s] of the discrete-time update (a runtime parameter).
    hold : {"foh", "zoh"}
        Input model of the sampled-data update of the DO and the filters (:data:`HOLDS`).
    mutation : LawMutation, optional
        A deliberately wrong law (for testing the verification); default the paper's.
    variant : Variant, optional
        A baseline of the DNISMCO family (:data:`VARIANTS`); default DNISMCO itself.
    observer_gains : record, optional
        The parameters of the variant's observer when it has its own (NN-TSMD:
        :class:`~symbolic.params.TsmdoGains`, default its declared defaults).

    Returns
    -------
    Controller
        Functions ``fjrm_<name>_init``, ``_output``, ``_dynamics``, ``_signals`` (parameters
        substituted), and its ``parametric`` form with
        ``fjrm_<name>_{init,output,dynamics,signals,guard,param_guard,init_sampled,update}_p``.
    """
    _check_dims(nominal, gains, reference)
    v = variant if variant is not None else Variant()
    hold_model = _hold(hold)
    if not Ts > 0:
        raise ParameterError(f"build_dnismco: Ts = {Ts}: must be > 0")
    if v.observer.gains is not None:
        observer_gains = observer_gains if observer_gains is not None else v.observer.gains()
        if not isinstance(observer_gains, v.observer.gains):
            raise ParameterError(f"build_dnismco: observer_gains: expected {v.observer.gains.__name__}, "
                                 f"got {type(observer_gains).__name__}")
    else:
        observer_gains = None
    n = nominal.n
    name = v.name if mutation is None or mutation.is_identity else f"{v.name}_mutant"
    layout = dnismco_layout(n, gains.nodes, v)
    pvec = dnismco_param_vector(n, v, type(gains))
    playout = pvec.layout
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 4 * n)
    xi = ca.SX.sym("xi", layout.size)
    P = ca.SX.sym("p", playout.size)
    g, plant, Ts_sym = _unpack(P, n, gains, v)
    laws = _laws(g, plant, reference, t, y, xi, mutation)
    history = dnismco_history_layout(n, v)
    xs = ca.SX.sym("xs", layout.size + history.size)     # sampled-data state [xi; history]
    laws_s = _laws(g, plant, reference, t, y, xs[:layout.size], mutation)
    xs_next = _sample_update(g, Ts_sym, xs[:layout.size], xs[layout.size:], laws_s, hold_model, n)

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
    param_guard_p = ca.Function(f"{px}_param_guard_p", [P], [pvec.guard(P)], ["p"], ["pg"])

    # Initial state: integrals and weights zero (Section 4); the observer's own initial
    # state; a(0) = qmd(0) (34) and b(0) = dqmd_hat(0) (36), which is then exactly 0.
    t0 = ca.SX.sym("t0")
    y0 = ca.SX.sym("y0", 4 * n)
    _, dq0, _, _ = split_state(y0, n)
    obs0 = v.observer.initial_state(dq0, g)
    a_at = layout.slice("a").start
    partial = ca.vertcat(ca.SX.zeros(a_at - sum(o.numel() for o in obs0)), *obs0, ca.SX.zeros(2 * n))
    qmd0 = signals_p(t0, y0, partial, P)[DNISMCO_SIGNALS.index("qmd")]
    with_a = ca.vertcat(partial[:a_at], qmd0, ca.SX.zeros(n))
    dqmd0 = signals_p(t0, y0, with_a, P)[DNISMCO_SIGNALS.index("dqmd_hat")]
    xi0 = ca.vertcat(with_a[:layout.slice("b").start], dqmd0)
    init_p = ca.Function(f"{px}_init_p", [t0, y0, P], [xi0], ["t0", "y0", "p"], ["xi0"], opts)
    # The history starts as if the previous sample equalled the first: no extrapolation at t0.
    hist0 = [xi0[layout.slice("a")]]
    hist0 += v.observer.history(_laws(g, plant, reference, t0, y0, xi0, mutation).observer)
    init_sampled_p = ca.Function(f"{px}_init_sampled_p", [t0, y0, P], [ca.vertcat(xi0, *hist0)],
                                 ["t0", "y0", "p"], ["xs0"], opts)

    defaults = dnismco_param_defaults(nominal, gains, Ts, observer_gains)
    parametric = ParametricController(
        params=playout, defaults=defaults, positive=pvec.positive, init=init_p, output=output_p,
        dynamics=dynamics_p, signals=signals_p, guard=guard_p, param_guard=param_guard_p,
        history=history, init_sampled=init_sampled_p, update=update_p, hold=hold, param_docs=pvec.docs)
    p0 = ca.DM(defaults)
    return Controller(name=name, n=n, layout=layout,
                      init=bake_parameters(init_p, f"{px}_init", p0),
                      output=bake_parameters(output_p, f"{px}_output", p0),
                      dynamics=bake_parameters(dynamics_p, f"{px}_dynamics", p0),
                      signals=bake_parameters(signals_p, f"{px}_signals", p0),
                      parametric=parametric)
