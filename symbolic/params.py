"""Frozen, self-validating parameter records.

Every record is a ``@dataclass(frozen=True, kw_only=True)`` whose ``__post_init__``
checks ranges and dimensions and raises :class:`ParameterError` naming the field
and the allowed range.  Per-joint quantities are tuples of length ``n`` (the
number of links); diagonal gain matrices are stored as their diagonals.

Units are SI (m, kg, kg m^2, N m/rad, s, rad) and given beside each field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Sequence

__all__ = [
    "ParameterError",
    "PlantParams",
    "SinusoidTerm",
    "ReferenceParams",
    "DisturbanceParams",
    "InitialState",
    "DnismcoGains",
    "DscGains",
    "ScenarioParams",
]


class ParameterError(ValueError):
    """A parameter is outside its allowed range or has the wrong dimension."""


def _as_float_tuple(owner: str, name: str, value: object) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)  # type: ignore[union-attr]
    except TypeError as exc:
        raise ParameterError(f"{owner}.{name}: expected a sequence of numbers, got {value!r}") from exc
    for i, v in enumerate(out):
        if not math.isfinite(v):
            raise ParameterError(f"{owner}.{name}[{i}] = {v}: must be finite")
    return out


def _check_positive(owner: str, name: str, values: Sequence[float]) -> None:
    for i, v in enumerate(values):
        if not v > 0.0:
            raise ParameterError(f"{owner}.{name}[{i}] = {v}: must be > 0")


def _check_scalar(owner: str, name: str, value: float, *, lower: float = 0.0,
                  strict: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{owner}.{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ParameterError(f"{owner}.{name} = {v}: must be finite")
    if strict and not v > lower:
        raise ParameterError(f"{owner}.{name} = {v}: must be > {lower:g}")
    if not strict and not v >= lower:
        raise ParameterError(f"{owner}.{name} = {v}: must be >= {lower:g}")
    return v


def _check_rbf_layout(owner: str, nodes: object, centre_span: object) -> tuple[float, float]:
    """RBF node count (integer >= 1) and centre span (low <= high); returns the span."""
    if isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 1:
        raise ParameterError(f"{owner}.nodes = {nodes!r}: must be an integer >= 1")
    span = _as_float_tuple(owner, "centre_span", centre_span)
    if len(span) != 2 or not span[0] <= span[1]:
        raise ParameterError(f"{owner}.centre_span = {span}: must be (low, high) with low <= high")
    return span[0], span[1]


def _check_len(owner: str, name: str, values: Sequence[float], n: int) -> None:
    if len(values) != n:
        raise ParameterError(
            f"{owner}.{name}: has {len(values)} entries, expected {n} (one per joint)")


@dataclass(frozen=True, kw_only=True)
class PlantParams:
    """Planar n-link flexible-joint robot of the reading notes (eq. (1)-(2)).

    Point masses at the link tips, link inertia ``J[k]`` added to the k-th
    diagonal entry of M, linear joint springs, diagonal motor inertias.
    """

    lengths: tuple[float, ...]          # l_k [m], > 0
    masses: tuple[float, ...]           # m_k [kg], > 0, point mass at the tip of link k
    link_inertias: tuple[float, ...]    # J_k [kg m^2], > 0
    stiffness: tuple[float, ...]        # diag(K) [N m/rad], > 0
    motor_inertias: tuple[float, ...]   # diag(Jm) [kg m^2], > 0
    gravity: float = 9.8                # g [m/s^2], >= 0
    friction: float = 0.2               # F = friction * sign(dq) [N m], >= 0

    def __post_init__(self) -> None:
        owner = "PlantParams"
        for name in ("lengths", "masses", "link_inertias", "stiffness", "motor_inertias"):
            object.__setattr__(self, name, _as_float_tuple(owner, name, getattr(self, name)))
        n = len(self.lengths)
        if n < 1:
            raise ParameterError(f"{owner}.lengths: need at least 1 link, got 0")
        for name in ("lengths", "masses", "link_inertias", "stiffness", "motor_inertias"):
            _check_len(owner, name, getattr(self, name), n)
            _check_positive(owner, name, getattr(self, name))
        object.__setattr__(self, "gravity", _check_scalar(owner, "gravity", self.gravity, strict=False))
        object.__setattr__(self, "friction", _check_scalar(owner, "friction", self.friction, strict=False))

    @property
    def n(self) -> int:
        """Number of links (and joints, and motors)."""
        return len(self.lengths)

    @classmethod
    def section4_nominal(cls) -> "PlantParams":
        """The nominal two-link plant of Section 4 (what the controller knows)."""
        return cls(lengths=(1.0, 0.8), masses=(0.5, 1.5), link_inertias=(5.0, 5.0),
                   stiffness=(400.0, 400.0), motor_inertias=(1.0, 1.0))

    @classmethod
    def three_link_nominal(cls) -> "PlantParams":
        """The project's 3-link instance (lengths 1, 0.8, 0.6 m; masses 0.5, 1.5, 1.0 kg)."""
        return cls(lengths=(1.0, 0.8, 0.6), masses=(0.5, 1.5, 1.0), link_inertias=(5.0, 5.0, 5.0),
                   stiffness=(400.0, 400.0, 400.0), motor_inertias=(1.0, 1.0, 1.0))

    def scaled(self, *, mass_factor: float, inertia_factor: float) -> "PlantParams":
        """Return a copy with masses and link inertias multiplied (the "actual" plant)."""
        _check_scalar("PlantParams.scaled", "mass_factor", mass_factor)
        _check_scalar("PlantParams.scaled", "inertia_factor", inertia_factor)
        return replace(self, masses=tuple(m * mass_factor for m in self.masses),
                       link_inertias=tuple(j * inertia_factor for j in self.link_inertias))

    def without_friction(self) -> "PlantParams":
        """Return a copy with F = 0."""
        return replace(self, friction=0.0)


@dataclass(frozen=True, kw_only=True)
class SinusoidTerm:
    """One term ``amplitude * sin(frequency * t + phase)``."""

    amplitude: float            # [rad] for references, [N m] for disturbances
    frequency: float            # omega [rad/s], >= 0
    phase: float = 0.0          # [rad]

    def __post_init__(self) -> None:
        owner = "SinusoidTerm"
        object.__setattr__(self, "amplitude", _check_scalar(owner, "amplitude", self.amplitude,
                                                            lower=-math.inf))
        object.__setattr__(self, "frequency", _check_scalar(owner, "frequency", self.frequency,
                                                            strict=False))
        object.__setattr__(self, "phase", _check_scalar(owner, "phase", self.phase, lower=-math.inf))


def _check_terms(owner: str, name: str, joints: object) -> tuple[tuple[SinusoidTerm, ...], ...]:
    try:
        out = tuple(tuple(terms) for terms in joints)  # type: ignore[union-attr]
    except TypeError as exc:
        raise ParameterError(f"{owner}.{name}: expected one sequence of SinusoidTerm per joint") from exc
    for i, terms in enumerate(out):
        for k, term in enumerate(terms):
            if not isinstance(term, SinusoidTerm):
                raise ParameterError(f"{owner}.{name}[{i}][{k}]: expected SinusoidTerm, got {term!r}")
    if len(out) < 1:
        raise ParameterError(f"{owner}.{name}: need at least one joint")
    return out


@dataclass(frozen=True, kw_only=True)
class ReferenceParams:
    """Desired link trajectory: q_d,i(t) = offset_i + sum of sinusoid terms (Assumption 1)."""

    terms: tuple[tuple[SinusoidTerm, ...], ...]   # per joint
    offsets: tuple[float, ...] | None = None       # [rad], default zeros

    def __post_init__(self) -> None:
        owner = "ReferenceParams"
        object.__setattr__(self, "terms", _check_terms(owner, "terms", self.terms))
        if self.offsets is None:
            object.__setattr__(self, "offsets", tuple(0.0 for _ in self.terms))
        object.__setattr__(self, "offsets", _as_float_tuple(owner, "offsets", self.offsets))
        _check_len(owner, "offsets", self.offsets, len(self.terms))

    @property
    def n(self) -> int:
        return len(self.terms)

    @classmethod
    def section4(cls, n: int = 2) -> "ReferenceParams":
        """q_d,i = 0.3 sin(2t) for every joint (Section 4)."""
        return cls(terms=tuple((SinusoidTerm(amplitude=0.3, frequency=2.0),) for _ in range(n)))


@dataclass(frozen=True, kw_only=True)
class DisturbanceParams:
    """Time-varying external disturbance tau_d(t) on the link side, eq. (1)."""

    terms: tuple[tuple[SinusoidTerm, ...], ...]   # per joint, [N m]

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", _check_terms("DisturbanceParams", "terms", self.terms))

    @property
    def n(self) -> int:
        return len(self.terms)

    @classmethod
    def section4(cls, n: int = 2) -> "DisturbanceParams":
        """tau_d1 = 2 sin t + 0.5 sin 200t, tau_d2 = cos 2t + 0.5 sin 200t (Section 4).

        Joints beyond the second (the project's n-link extension) get joint 2's disturbance.
        """
        j1 = (SinusoidTerm(amplitude=2.0, frequency=1.0), SinusoidTerm(amplitude=0.5, frequency=200.0))
        j2 = (SinusoidTerm(amplitude=1.0, frequency=2.0, phase=math.pi / 2),
              SinusoidTerm(amplitude=0.5, frequency=200.0))
        return cls(terms=(j1,) + tuple(j2 for _ in range(n - 1)))

    @classmethod
    def zero(cls, n: int) -> "DisturbanceParams":
        return cls(terms=tuple(() for _ in range(n)))

    def scaled(self, factors: Sequence[float]) -> "DisturbanceParams":
        """Return a copy with joint i's amplitudes multiplied by factors[i]."""
        _check_len("DisturbanceParams.scaled", "factors", factors, self.n)
        return DisturbanceParams(terms=tuple(
            tuple(replace(t, amplitude=t.amplitude * f) for t in terms)
            for terms, f in zip(self.terms, factors)))


@dataclass(frozen=True, kw_only=True)
class InitialState:
    """Initial plant state y0 = [q, dq, qm, dqm] (Section 4)."""

    q: tuple[float, ...]      # [rad]
    dq: tuple[float, ...]     # [rad/s]
    qm: tuple[float, ...]     # [rad]
    dqm: tuple[float, ...]    # [rad/s]

    def __post_init__(self) -> None:
        owner = "InitialState"
        for name in ("q", "dq", "qm", "dqm"):
            object.__setattr__(self, name, _as_float_tuple(owner, name, getattr(self, name)))
        for name in ("dq", "qm", "dqm"):
            _check_len(owner, name, getattr(self, name), len(self.q))

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def vector(self) -> tuple[float, ...]:
        return self.q + self.dq + self.qm + self.dqm

    @classmethod
    def section4(cls, n: int = 2) -> "InitialState":
        return cls(q=(0.02,) * n, dq=(0.001,) * n, qm=(0.001,) * n, dqm=(0.001,) * n)


@dataclass(frozen=True, kw_only=True)
class DnismcoGains:
    """Gains of DNISMCO, Section 3 and Section 4 (diagonal matrices as diagonals)."""

    K1: tuple[float, ...]        # link-subsystem gain in (49) [N m / (rad/s)], > 0
    K2: tuple[float, ...]        # motor-subsystem gain in (25) [N m / (rad/s)], > 0
    k1: float                    # ISS proportional gain (5)-(6) [1/s], > 0
    k2: float                    # ISS integral gain (5)-(6) [1/s^2], > 0
    ka: tuple[float, ...]        # BLF bound on |e_i| (16), (21) [rad], > 0
    b: float                     # RBF width (8)-(9) [rad or rad/s], > 0
    nodes: int                   # RBF nodes per network l, >= 1
    centre_span: tuple[float, float] = (-0.3, 0.3)   # centres c_k = mu_k * ones over this span
    gamma_C: float               # update gain Gamma_C in (41), > 0
    gamma_G: float               # update gain Gamma_G in (42), > 0
    eta_C: float                 # sigma-modification eta_C in (41), > 0
    eta_G: float                 # sigma-modification eta_G in (42), > 0
    Lambda: tuple[float, ...]    # diag(Lambda) in (43)-(44) [1/s], > 0
    Ko: tuple[float, ...]        # DO gain diag(Ko) in (46)-(47) [1/s], > 0
    zeta1: float                 # FOF1 time constant (33) [s], > 0
    zeta2: float                 # FOF2 time constant (35) [s], > 0

    def __post_init__(self) -> None:
        owner = "DnismcoGains"
        for name in ("K1", "K2", "ka", "Lambda", "Ko"):
            object.__setattr__(self, name, _as_float_tuple(owner, name, getattr(self, name)))
        n = len(self.K1)
        if n < 1:
            raise ParameterError(f"{owner}.K1: need at least one joint")
        for name in ("K1", "K2", "ka", "Lambda", "Ko"):
            _check_len(owner, name, getattr(self, name), n)
            _check_positive(owner, name, getattr(self, name))
        for name in ("k1", "k2", "b", "gamma_C", "gamma_G", "eta_C", "eta_G", "zeta1", "zeta2"):
            object.__setattr__(self, name, _check_scalar(owner, name, getattr(self, name)))
        object.__setattr__(self, "centre_span", _check_rbf_layout(owner, self.nodes, self.centre_span))

    @property
    def n(self) -> int:
        return len(self.K1)

    @classmethod
    def section4(cls, n: int = 2) -> "DnismcoGains":
        """The gains of Section 4 ("original setting" of Tables 1 and 2)."""
        return cls(K1=(500.0,) * n, K2=(500.0,) * n, k1=35.0, k2=20.0, ka=(0.1,) * n,
                   b=10.0, nodes=11, gamma_C=100.0, gamma_G=100.0, eta_C=1e-4, eta_G=1e-4,
                   Lambda=(50.0,) * n, Ko=(500.0,) * n, zeta1=1e-4, zeta2=1e-4)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


@dataclass(frozen=True, kw_only=True)
class DscGains:
    """Gains of the DSC baseline (fourth-order backstepping with dynamic-surface filters, [26])."""

    c1: float = 35.0         # link position error gain [1/s], > 0 (DNISMCO's k1)
    c2: float = 50.0         # link velocity error gain [1/s], > 0
    c3: float = 100.0        # motor position error gain [1/s], > 0
    c4: float = 100.0        # motor velocity error gain [1/s], > 0
    tau_f: float = 1e-3      # dynamic-surface filter time constant [s], > 0
    gamma_S: float = 100.0   # RBFNN update gain, > 0
    eta_S: float = 1e-4      # sigma-modification, > 0
    b: float = 10.0          # RBF width, > 0
    nodes: int = 11          # RBF nodes per joint, >= 1
    centre_span: tuple[float, float] = (-0.3, 0.3)

    def __post_init__(self) -> None:
        owner = "DscGains"
        for name in ("c1", "c2", "c3", "c4", "tau_f", "gamma_S", "eta_S", "b"):
            object.__setattr__(self, name, _check_scalar(owner, name, getattr(self, name)))
        object.__setattr__(self, "centre_span", _check_rbf_layout(owner, self.nodes, self.centre_span))


@dataclass(frozen=True, kw_only=True)
class ScenarioParams:
    """One closed-loop simulation case: plants, reference, disturbance, initial state, gains."""

    nominal: PlantParams             # what the controller knows (M_no)
    actual: PlantParams              # what is simulated
    reference: ReferenceParams
    disturbance: DisturbanceParams
    initial: InitialState
    gains: DnismcoGains
    T: float = 10.0                  # horizon [s], > 0
    dt: float = 1e-4                 # integration step [s], > 0
    name: str = "section4"

    def __post_init__(self) -> None:
        owner = "ScenarioParams"
        n = self.nominal.n
        for name in ("actual", "reference", "disturbance", "initial", "gains"):
            got = getattr(self, name).n
            if got != n:
                raise ParameterError(
                    f"{owner}.{name}: has {got} joints, expected {n} (the nominal plant's)")
        object.__setattr__(self, "T", _check_scalar(owner, "T", self.T))
        object.__setattr__(self, "dt", _check_scalar(owner, "dt", self.dt))
        if self.dt > self.T:
            raise ParameterError(f"{owner}.dt = {self.dt}: must be <= T = {self.T}")
        # The BLF law is only defined for |e_i| < ka_i: check e(0) = q(0) - q_d(0).
        for i in range(n):
            qd0 = self.reference.offsets[i] + sum(
                t.amplitude * math.sin(t.phase) for t in self.reference.terms[i])
            e0 = self.initial.q[i] - qd0
            if not abs(e0) < self.gains.ka[i]:
                raise ParameterError(
                    f"{owner}.gains.ka[{i}] = {self.gains.ka[i]}: must be > |e_{i + 1}(0)| = {abs(e0)}"
                    " (the BLF (16) is only defined while |e_i| < ka_i)")

    @property
    def n(self) -> int:
        return self.nominal.n

    @property
    def steps(self) -> int:
        """Number of integration steps, round(T/dt)."""
        return int(round(self.T / self.dt))

    @classmethod
    def section4(cls, *, links: int = 2, T: float = 10.0, dt: float = 1e-4) -> "ScenarioParams":
        """The Section 4 case: actual masses and link inertias 1.2 x nominal.

        ``links=3`` gives the project's 3-link instance with the same gains.
        """
        if links == 2:
            nominal = PlantParams.section4_nominal()
        elif links == 3:
            nominal = PlantParams.three_link_nominal()
        else:
            raise ParameterError(f"ScenarioParams.section4: links = {links!r}: must be 2 or 3")
        return cls(nominal=nominal, actual=nominal.scaled(mass_factor=1.2, inertia_factor=1.2),
                   reference=ReferenceParams.section4(links),
                   disturbance=DisturbanceParams.section4(links),
                   initial=InitialState.section4(links), gains=DnismcoGains.section4(links),
                   T=T, dt=dt, name=f"section4-{links}link")
