"""Frozen, self-validating parameter records.

Every record is a ``@dataclass(frozen=True, kw_only=True)`` whose fields are declared once
with :func:`~symbolic.declare.param` (kind, doc, unit, equations, bounds, runtime entry).
Validation (by :class:`~symbolic.declare.Record`), the controllers' runtime parameter
vectors, the C header, the TOML reader and the docs all derive from these declarations;
a bad value raises :class:`ParameterError` naming the field and the allowed range.
Per-joint quantities are tuples of length ``n`` (the number of links); diagonal gain
matrices are stored as their diagonals.

Units are SI (m, kg, kg m^2, N m/rad, s, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Sequence

from .blocks import rbf_width_problem
from .anti_windup import ANTI_WINDUP_NAMES
from .declare import (COUNT, COUNTS, PER_JOINT, REAL, SPAN, TEXT, Alias, ChoiceKind, Kind, NamesKind, OptionalRealKind,
                      TrajectoryKind, OptionalNameKind, Record,
                      RecordKind, TermsKind, VectorKind, declarations, declared, param)
from .errors import ParameterError
from .rigid_body import STANDARD_GRAVITY, KinematicTree, PlanarChain, RigidBodyModel, UrdfModel, merged_bodies

__all__ = [
    "PlantParams",
    "ArmParams",
    "SinusoidTerm",
    "TERMS",
    "ReferenceParams",
    "DisturbanceParams",
    "InitialState",
    "DnismcoGains",
    "DscGains",
    "TsmdoGains",
    "ActuatorParams",
    "MotorPdGains",
    "StateFeedbackGains",
    "SensorParams",
    "SENSED_SIGNALS",
    "ScenarioParams",
    "GainSet",
    "paper_gain_sets",
]


#: RBF nodes per network at most: the controller state grows as n^2 l and its C code with it.
MAX_NODES = 1000
#: Joints of a scenario at most: the simulator's build grows as n^2.6 (fjrm_cg/run/compile_time.py's
#: law gives 4.5 min at n = 20 and 50 min at n = 50, where gcc also took over 1.86 GB); a
#: dual-arm robot has 14.
MAX_JOINTS = 20


def _check_joint_count(where: str, n: int) -> None:
    """At most :data:`MAX_JOINTS` joints, refused with the count and the reason."""
    if n > MAX_JOINTS:
        raise ParameterError(f"{where}: {n} joints, at most {MAX_JOINTS} (the simulator's C build grows as n^2.6: "
                             "docs/performance.md \"Scaling with the number of links\")")
#: Integration steps of one run at most (T/dt): beyond this a run is a mistake, not a study.
MAX_STEPS = 10**9
#: T/dt within this relative distance of a whole number counts as a whole number of steps.
_STEP_ROUNDING = 1e-9


def _positive_factor(owner: str, name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not value > 0:
        raise ParameterError(f"{owner}.{name} = {value!r}: must be a finite number > 0")


def _scaled(plant, mass_factor: float, inertia_factor: float):
    """A copy of ``plant`` with its two ``UNCERTAIN`` fields (masses and inertias, or their
    factors) multiplied by ``mass_factor`` and ``inertia_factor``."""
    owner = f"{type(plant).__name__}.scaled"
    _positive_factor(owner, "mass_factor", mass_factor)
    _positive_factor(owner, "inertia_factor", inertia_factor)
    first, second = plant.UNCERTAIN
    return replace(plant, **{first: tuple(v * mass_factor for v in getattr(plant, first)),
                             second: tuple(v * inertia_factor for v in getattr(plant, second))})


@dataclass(frozen=True, kw_only=True)
class PlantParams(Record):
    """Planar n-link flexible-joint robot of docs/readings.md "Readings of the paper" (eq. (1)-(2)).

    Point masses at the link tips, link inertia ``J[k]`` added to the k-th
    diagonal entry of M, linear joint springs, diagonal motor inertias.
    """

    lengths: tuple[float, ...] = param(PER_JOINT, doc="link lengths l_k", unit="m", eq="(1)", lower=0.0,
                                       runtime=True)
    masses: tuple[float, ...] = param(PER_JOINT, doc="tip masses m_k", unit="kg", eq="(1)", lower=0.0,
                                      runtime=True)
    link_inertias: tuple[float, ...] = param(PER_JOINT, doc="link inertias J_k", unit="kg m^2", eq="(1)",
                                             lower=0.0, runtime=True)
    stiffness: tuple[float, ...] = param(PER_JOINT, doc="joint stiffness diag(K)", unit="N m/rad",
                                         eq="(1), (2)", lower=0.0, runtime=True, exact=True)
    motor_inertias: tuple[float, ...] = param(PER_JOINT, doc="motor inertias diag(Jm)", unit="kg m^2",
                                              eq="(2)", lower=0.0, runtime=True, exact=True)
    gravity: float = param(REAL, 9.8, doc="gravitational acceleration g", unit="m/s^2", eq="(1)", lower=0.0,
                           lower_strict=False, runtime=True, exact=True)
    friction: float = param(REAL, 0.2, doc="Coulomb friction F = friction * sign(dq) (simulated plant only)",
                            unit="N m", eq="(1)", lower=0.0, lower_strict=False)

    #: The fields a sweep draws and a simulator takes as its runtime plant input theta.
    UNCERTAIN = ("masses", "link_inertias")

    def _check(self) -> None:
        _check_joint_count("PlantParams.lengths", self.n)

    @property
    def n(self) -> int:
        """Number of links (and joints, and motors)."""
        return len(self.lengths)

    def links(self, values: object | None = None) -> RigidBodyModel:
        """The link dynamics of eq. (1): the planar chain of these parameters, or of ``values``
        (their runtime symbols, a ``RecordSymbols``)."""
        return PlanarChain(self if values is None else values)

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
        return _scaled(self, mass_factor, inertia_factor)

    def without_friction(self) -> "PlantParams":
        """Return a copy with F = 0."""
        return replace(self, friction=0.0)


@dataclass(frozen=True, kw_only=True)
class ArmParams(Record):
    """A spatial arm with flexible joints (Spong's model) of docs/robot.md "From a URDF to a
    running controller": the links of a URDF (a :class:`~symbolic.rigid_body.KinematicTree`,
    which the application reads) moved by the joints ``joints``, eq. (1) by CRBA/RNEA
    (:class:`~symbolic.rigid_body.UrdfModel`), each joint a spring K between link and motor and
    a rotor inertia Jm on the motor side, eq. (2) (never a link armature).

    The actual plant of a study is the nominal one with per-link mass and inertia factors
    (:meth:`scaled`), or another URDF.
    """

    tree: KinematicTree = param(RecordKind(KinematicTree), doc="the links, joints and inertials of the URDF")
    urdf: str = param(TEXT, "-", doc="the URDF file the tree was read from, as the scenario names it")
    joints: tuple[str, ...] = param(NamesKind(), doc="the active joints, in the order of q (the others locked at 0)",
                                    eq="(1)")
    base_link: str | None = param(OptionalNameKind("a link's name"), None, doc="the link fixed to the world (default the URDF's root "
                                  "link; the tree was read below it)")
    tip_link: str | None = param(OptionalNameKind("a link's name"), None, doc="the last link kept (default none: the whole tree below "
                                 "base_link)")
    stiffness: tuple[float, ...] = param(PER_JOINT, doc="joint stiffness diag(K)", unit="N m/rad",
                                         eq="(1), (2)", lower=0.0, runtime=True, exact=True)
    motor_inertias: tuple[float, ...] = param(PER_JOINT, doc="rotor inertias diag(Jm), on the motor side",
                                              unit="kg m^2", eq="(2)", lower=0.0, runtime=True, exact=True)
    friction: tuple[float, ...] | None = param(PER_JOINT, None, doc="Coulomb friction F_i = friction_i * sign(dq_i) "
                                               "(simulated plant only; default 0)", unit="N m", eq="(1)", lower=0.0,
                                               lower_strict=False)
    gravity: tuple[float, float, float] = param(VectorKind(3), STANDARD_GRAVITY, doc="the gravity vector in the "
                                                "URDF's base frame", unit="m/s^2", eq="(1)")
    mass_factors: tuple[float, ...] | None = param(PER_JOINT, None, doc="per link, its mass relative to the URDF's "
                                                   "(the link joint i moves; default 1)", eq="(1)", lower=0.0,
                                                   runtime=True)
    inertia_factors: tuple[float, ...] | None = param(PER_JOINT, None, doc="per link, its inertia about its centre "
                                                      "of mass relative to the URDF's (default 1)", eq="(1)",
                                                      lower=0.0, runtime=True)
    position_lower: tuple[float, ...] | None = param(PER_JOINT, None, doc="lower position limits, replacing the "
                                                     "URDF's (default the URDF's)", unit="rad or m")
    position_upper: tuple[float, ...] | None = param(PER_JOINT, None, doc="upper position limits, replacing the "
                                                     "URDF's (default the URDF's)", unit="rad or m")
    velocity_limit: tuple[float, ...] | None = param(PER_JOINT, None, doc="speed limits, replacing the URDF's "
                                                     "(default the URDF's)", unit="rad/s or m/s", lower=0.0)
    effort_limit: tuple[float, ...] | None = param(PER_JOINT, None, doc="torque or force limits, replacing the "
                                                   "URDF's (default the URDF's)", unit="N m or N", lower=0.0)

    #: The fields a sweep draws and a simulator takes as its runtime plant input theta.
    UNCERTAIN = ("mass_factors", "inertia_factors")
    #: The limit overrides and the :class:`~symbolic.rigid_body.Body` field each one replaces.
    LIMITS = MappingProxyType({"position_lower": "lower", "position_upper": "upper", "velocity_limit": "velocity",
                               "effort_limit": "effort"})

    def _check(self) -> None:
        n = len(self.joints)
        _check_joint_count("ArmParams.joints", n)
        for name, default in (("friction", 0.0), ("mass_factors", 1.0), ("inertia_factors", 1.0)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, (default,) * n)
        for name in ("stiffness", "motor_inertias", "friction", "mass_factors", "inertia_factors"):
            got = len(getattr(self, name))
            if got != n:
                raise ParameterError(f"ArmParams.{name}: has {got} entries, expected {n} (one per joint of "
                                     f"joints = {list(self.joints)})")
        for name in self.LIMITS:
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ParameterError(f"ArmParams.{name}: has {len(value)} entries, expected {n} (one per joint of "
                                     f"joints = {list(self.joints)})")
        merged_bodies(self.tree, self.joints)       # every joint in the tree, movable, not a mimic; masses > 0
        self._override_limits()

    def _override_limits(self) -> None:
        """The tree's Body records of the active joints with the limit overrides in place (the
        rigid-body model's limits are the bodies'); applying them again changes nothing."""
        given = {name: value for name in self.LIMITS if (value := getattr(self, name)) is not None}
        if not given:
            return
        index = {joint: i for i, joint in enumerate(self.joints)}
        bodies = []
        for b in self.tree.bodies:
            i = index.get(b.joint)
            if i is None:
                bodies.append(b)
                continue
            try:
                bodies.append(replace(b, **{self.LIMITS[name]: value[i] for name, value in given.items()}))
            except ParameterError as exc:
                raise ParameterError(f"ArmParams.{', '.join(given)}: joint {i + 1} '{b.joint}': {exc}") from None
        object.__setattr__(self, "tree", replace(self.tree, bodies=tuple(bodies)))

    @property
    def n(self) -> int:
        """Number of active joints (and motors)."""
        return len(self.joints)

    def links(self, values: object | None = None) -> RigidBodyModel:
        """The link dynamics of eq. (1) of the tree, with the mass and inertia factors of
        ``values`` (their runtime symbols) or these."""
        v = self if values is None else values
        return UrdfModel(self.tree, self.joints, gravity=self.gravity, mass_factors=v.mass_factors,
                         inertia_factors=v.inertia_factors)

    def scaled(self, *, mass_factor: float, inertia_factor: float) -> "ArmParams":
        """Return a copy with every link's mass and inertia multiplied (the "actual" plant)."""
        return _scaled(self, mass_factor, inertia_factor)


class PlantKind(RecordKind):
    """A plant: a :class:`PlantParams` (a planar chain, the TOML table of its fields) or an
    :class:`ArmParams` (a URDF arm, which the application reads from a ``[robot]`` section)."""

    def __init__(self) -> None:
        super().__init__(PlantParams)

    def coerce(self, owner, name, value, p):
        if not isinstance(value, (PlantParams, ArmParams)):
            raise ParameterError(f"{owner}.{name}: expected a PlantParams or an ArmParams, got {value!r}")
        return value


#: The kind of a scenario's nominal and actual plants.
PLANT: Kind = PlantKind()


@dataclass(frozen=True, kw_only=True)
class SinusoidTerm(Record):
    """One term ``amplitude * sin(frequency * t + phase)``."""

    amplitude: float = param(REAL, doc="amplitude (rad for references, N m for disturbances)")
    frequency: float = param(REAL, doc="angular frequency omega", unit="rad/s", lower=0.0, lower_strict=False,
                             alias=Alias(key="frequency_hz", unit="Hz", factor=2 * math.pi))
    phase: float = param(REAL, 0.0, doc="phase", unit="rad")


#: The kind of per-joint sums of sinusoids (references, disturbances): lists of SinusoidTerm.
TERMS: Kind = TermsKind(SinusoidTerm)


@dataclass(frozen=True, kw_only=True)
class ReferenceParams(Record):
    """Desired link trajectory (Assumption 1): q_d,i(t) = offset_i + sum of sinusoid terms, or a
    sampled trajectory (``samples``, from a CSV file ``csv``) through which a cubic spline runs
    (scipy's, not-a-knot; its derivatives are the spline's)."""

    terms: tuple[tuple[SinusoidTerm, ...], ...] | None = param(
        TERMS, None, doc="per joint, the sinusoid terms of q_d,i (or a csv)", unit="rad", eq="Assumption 1")
    offsets: tuple[float, ...] | None = param(PER_JOINT, None, doc="constant offsets of q_d (default 0)",
                                              unit="rad", eq="Assumption 1")
    csv: str | None = param(OptionalNameKind("a file name"), None,
                            doc="instead of terms: a CSV file of the trajectory, relative to the scenario file: a "
                                "header line, then rows t [s], q_d per joint [rad] (read into samples)")
    samples: tuple[tuple[float, ...], ...] | None = param(
        TrajectoryKind(), None, doc="the trajectory's rows [t, q_d,1, ..., q_d,n] (from csv, or given here); a "
        "cubic spline through them gives q_d, dq_d, ddq_d", unit="s, rad")

    def _check(self) -> None:
        if (self.terms is None) == (self.samples is None):
            raise ParameterError("ReferenceParams.terms: give either terms (sinusoids) or a sampled trajectory (csv "
                                 "or samples), not " + ("both" if self.terms is not None else "neither"))
        if self.csv is not None and self.samples is None:
            raise ParameterError(f"ReferenceParams.csv = {self.csv!r}: not read (the scenario reader reads it)")
        n = len(self.terms) if self.terms is not None else len(self.samples[0]) - 1
        if self.offsets is None:
            object.__setattr__(self, "offsets", tuple(0.0 for _ in range(n)))
        if len(self.offsets) != n:
            raise ParameterError(f"ReferenceParams.offsets: has {len(self.offsets)} entries, expected "
                                 f"{n} (one per joint)")
        if self.samples is not None and any(self.offsets):
            raise ParameterError("ReferenceParams.offsets: a sampled trajectory has none (put them in its rows)")

    @property
    def n(self) -> int:
        return len(self.terms) if self.terms is not None else len(self.samples[0]) - 1

    @property
    def sampled(self) -> bool:
        """Whether q_d is a sampled trajectory (given to a controller at run time) rather than sinusoids."""
        return self.samples is not None

    @property
    def span(self) -> tuple[float, float]:
        """The times q_d is defined on [s]: all of them for sinusoids, the rows' for samples."""
        if self.samples is None:
            return (-math.inf, math.inf)
        return (self.samples[0][0], self.samples[-1][0])

    def spline(self):
        """The cubic spline of a sampled trajectory (scipy ``make_interp_spline``, k = 3,
        not-a-knot): a BSpline of t [s] -> q_d (n,) [rad]."""
        from scipy.interpolate import make_interp_spline    # heavy: only a sampled reference needs it
        rows = self.samples
        return make_interp_spline([r[0] for r in rows], [r[1:] for r in rows], k=3)

    def at(self, t: float) -> tuple[float, ...]:
        """q_d(t) [rad] (n,), in floating point (for checks of initial states, test points)."""
        if self.samples is not None:
            return tuple(float(v) for v in self.spline()(t))
        return tuple(self.offsets[i] + sum(s.amplitude * math.sin(s.frequency * t + s.phase) for s in self.terms[i])
                     for i in range(self.n))

    @classmethod
    def section4(cls, n: int = 2) -> "ReferenceParams":
        """q_d,i = 0.3 sin(2t) for every joint (Section 4)."""
        return cls(terms=tuple((SinusoidTerm(amplitude=0.3, frequency=2.0),) for _ in range(n)))


@dataclass(frozen=True, kw_only=True)
class DisturbanceParams(Record):
    """Time-varying external disturbance tau_d(t) on the link side, eq. (1)."""

    terms: tuple[tuple[SinusoidTerm, ...], ...] = param(
        TERMS, doc="per joint, the sinusoid terms of tau_d,i", unit="N m", eq="(1)")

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
        if len(factors) != self.n:
            raise ParameterError(f"DisturbanceParams.scaled.factors: has {len(factors)} entries, "
                                 f"expected {self.n} (one per joint)")
        return DisturbanceParams(terms=tuple(
            tuple(replace(t, amplitude=t.amplitude * f) for t in terms)
            for terms, f in zip(self.terms, factors)))


@dataclass(frozen=True, kw_only=True)
class InitialState(Record):
    """Initial plant state y0 = [q, dq, qm, dqm] (Section 4)."""

    q: tuple[float, ...] = param(PER_JOINT, doc="link angles q(0)", unit="rad")
    dq: tuple[float, ...] = param(PER_JOINT, doc="link velocities dq(0)", unit="rad/s")
    qm: tuple[float, ...] = param(PER_JOINT, doc="motor angles qm(0)", unit="rad")
    dqm: tuple[float, ...] = param(PER_JOINT, doc="motor velocities dqm(0)", unit="rad/s")

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def vector(self) -> tuple[float, ...]:
        return self.q + self.dq + self.qm + self.dqm

    @classmethod
    def section4(cls, n: int = 2) -> "InitialState":
        return cls(q=(0.02,) * n, dq=(0.001,) * n, qm=(0.001,) * n, dqm=(0.001,) * n)


def rbf_width_check(owner: str, b: float, dim: int, nodes: int, span: tuple[float, float]) -> None:
    """The RBF width's lower bound of :func:`symbolic.blocks.rbf_recurrence_bound` for networks
    of ``dim`` inputs, checked where the record is made: the controllers evaluate the basis by
    the shared-centre recurrence, so a width below it is refused when a scenario file is read
    (``fjrm-cg scenario --check`` included), not first when a controller is built.

    Raises
    ------
    ParameterError
        ``<owner>.b`` below the bound, with the bound and how it is computed.
    """
    problem = rbf_width_problem(owner, b, dim, nodes, span)
    if problem is not None:
        raise ParameterError(problem)


@dataclass(frozen=True, kw_only=True)
class DnismcoGains(Record):
    """Gains of DNISMCO, Section 3 and Section 4 (diagonal matrices as diagonals).

    Shared by the DNISMCO family (LSS, NNC, NN-TSMD, SNNC); ``ka`` is also the output
    bound every controller of a scenario is judged against.
    """

    K1: tuple[float, ...] = param(PER_JOINT, doc="link-subsystem gain diag(K1) in (49)", unit="N m/(rad/s)",
                                  eq="(49)", lower=0.0, runtime=True, c_name="DIAG_K1")
    K2: tuple[float, ...] = param(PER_JOINT, doc="motor-subsystem gain diag(K2) in (25)", unit="N m/(rad/s)",
                                  eq="(25)", lower=0.0, runtime=True, c_name="DIAG_K2")
    k1: float = param(REAL, doc="ISS proportional gain k1 in (5), (6)", unit="1/s", eq="(5), (6)", lower=0.0,
                      runtime=True, c_name="ISS_K1")
    k2: float = param(REAL, doc="ISS integral gain k2 in (5), (6)", unit="1/s^2", eq="(5), (6)", lower=0.0,
                      runtime=True, c_name="ISS_K2")
    ka: tuple[float, ...] = param(PER_JOINT, doc="BLF bound ka_i on |e_i| in (16), (21)", unit="rad",
                                  eq="(16), (21)", lower=0.0, runtime=True)
    b: float = param(REAL, doc="RBF width b in (8), (9); also > sqrt(2n) max|mu_k - mu_mid| / 8 (the RBF "
                     "recurrence's domain)", eq="(8), (9)", lower=0.0, runtime=True)
    nodes: int = param(COUNT, doc="RBF nodes per network l (the state size depends on it)", eq="(8), (9)",
                       lower=1, lower_strict=False, upper=MAX_NODES, upper_strict=False)
    centre_span: tuple[float, float] = param(SPAN, (-0.3, 0.3),
                                             doc="RBF centres c_k = mu_k * ones, mu_k evenly over this span",
                                             eq="(8), (9)")
    gamma_C: float = param(REAL, doc="update gain Gamma_C in (41)", eq="(41)", lower=0.0, runtime=True)
    gamma_G: float = param(REAL, doc="update gain Gamma_G in (42)", eq="(42)", lower=0.0, runtime=True)
    eta_C: float = param(REAL, doc="sigma-modification eta_C in (41)", eq="(41)", lower=0.0, runtime=True)
    eta_G: float = param(REAL, doc="sigma-modification eta_G in (42)", eq="(42)", lower=0.0, runtime=True)
    Lambda: tuple[float, ...] = param(PER_JOINT, doc="diag(Lambda) in (43), (44)", unit="1/s", eq="(43), (44)",
                                      lower=0.0, runtime=True)
    Ko: tuple[float, ...] = param(PER_JOINT, doc="DO gain diag(Ko) in (46), (47)", unit="1/s", eq="(46), (47)",
                                  lower=0.0, runtime=True)
    zeta1: float = param(REAL, doc="FOF1 time constant zeta1 in (33)", unit="s", eq="(33)", lower=0.0,
                         runtime=True)
    zeta2: float = param(REAL, doc="FOF2 time constant zeta2 in (35)", unit="s", eq="(35)", lower=0.0,
                         runtime=True)

    @property
    def n(self) -> int:
        return len(self.K1)

    def _check(self) -> None:
        rbf_width_check("DnismcoGains", self.b, 2 * self.n, self.nodes, self.centre_span)

    @classmethod
    def section4(cls, n: int = 2) -> "DnismcoGains":
        """The gains of Section 4 ("original setting" of Tables 1 and 2)."""
        return cls(K1=(500.0,) * n, K2=(500.0,) * n, k1=35.0, k2=20.0, ka=(0.1,) * n,
                   b=10.0, nodes=11, gamma_C=100.0, gamma_G=100.0, eta_C=1e-4, eta_G=1e-4,
                   Lambda=(50.0,) * n, Ko=(500.0,) * n, zeta1=1e-4, zeta2=1e-4)


@dataclass(frozen=True, kw_only=True)
class TsmdoGains(Record):
    """Terminal sliding-mode disturbance observer of NN-TSMD (docs/study.md "The baselines", ref [22]); ours."""

    beta_o: float = param(REAL, 50.0, doc="TSMDO gain beta", unit="1/s^(2 - p/q)", lower=0.0, runtime=True)
    power_o: float = param(REAL, 0.6, doc="TSMDO fractional power p/q", lower=0.0, upper=1.0, runtime=True)
    switch_o: float = param(REAL, 20.0, doc="TSMDO switching gain l_d + eta_o", unit="rad/s^2", lower=0.0,
                            runtime=True)


@dataclass(frozen=True, kw_only=True)
class DscGains(Record):
    """Gains of the DSC baseline (fourth-order backstepping with dynamic-surface filters, [26]); ours."""

    c1: float = param(REAL, 35.0, doc="link position error gain c1", unit="1/s", lower=0.0, runtime=True)
    c2: float = param(REAL, 50.0, doc="link velocity error gain c2", unit="1/s", lower=0.0, runtime=True)
    c3: float = param(REAL, 100.0, doc="motor position error gain c3", unit="1/s", lower=0.0, runtime=True)
    c4: float = param(REAL, 100.0, doc="motor velocity error gain c4", unit="1/s", lower=0.0, runtime=True)
    tau_f: float = param(REAL, 1e-3, doc="dynamic-surface filter time constant", unit="s", lower=0.0,
                         runtime=True)
    gamma_S: float = param(REAL, 100.0, doc="RBFNN update gain", lower=0.0, runtime=True)
    eta_S: float = param(REAL, 1e-4, doc="RBFNN sigma-modification", lower=0.0, runtime=True)
    b: float = param(REAL, 10.0, doc="RBF width; also > sqrt(2n) max|mu_k - mu_mid| / 8 (the RBF recurrence's "
                     "domain)", lower=0.0, runtime=True)
    nodes: int = param(COUNT, 11, doc="RBF nodes per joint", lower=1, lower_strict=False, upper=MAX_NODES,
                       upper_strict=False)
    centre_span: tuple[float, float] = param(SPAN, (-0.3, 0.3), doc="RBF centres span")


@dataclass(frozen=True, kw_only=True)
class MotorPdGains(Record):
    """Gains of the motor-side PD with gravity compensation (Tomei, IEEE TAC 36(10), 1991), the
    controller a real-arm user would pick instead (docs/robot.md "What you would pick instead"),
    scaled by each joint's rotor: kp_i = Jm_i wn^2, kd_i = 2 zeta Jm_i wn, and an optional
    integral at the rate wi (ki = kp wi; 0: Tomei's PD)."""

    wn: float = param(REAL, 50.0, doc="motor-side closed-loop natural frequency wn (kp = Jm wn^2)", unit="rad/s",
                      lower=0.0, runtime=True)
    zeta: float = param(REAL, 1.0, doc="motor-side damping ratio (kd = 2 zeta Jm wn)", lower=0.0, runtime=True)
    wi: float = param(REAL, 0.0, doc="integral rate (ki = kp wi; 0: Tomei's PD)", unit="1/s", lower=0.0,
                      lower_strict=False, runtime=True)


@dataclass(frozen=True, kw_only=True)
class StateFeedbackGains(Record):
    """Gains of the full-state feedback around the inverse-dynamics feedforward (De Luca and
    Spong's flexible-joint tracking: docs/robot.md "What you would pick instead"), the second
    controller a real-arm user would pick instead: each joint's four error gains place the poles
    of its linearised two-mass loop (link inertia M_ii(q_d), K, Jm) at the roots of
    (s^2 + 2 zeta wn_i s + wn_i^2)^2, wn_i = wn_ratio Omega_i, with Omega_i = sqrt(K_i (1/Jm_i +
    1/M_ii)) the joint's own resonance (one ratio fits every joint of an arm whose resonances
    differ tenfold), and an optional integral of the link error at the rate wi."""

    wn_ratio: float = param(REAL, 0.5, doc="each joint's closed-loop natural frequency over its two-mass resonance "
                            "sqrt(K (1/Jm + 1/M_ii)) (1/sqrt(2 + 4 zeta^2): no motor position gain)",
                            lower=0.0, runtime=True)
    zeta: float = param(REAL, 1.0, doc="closed-loop damping ratio (both pole pairs)", lower=0.0, runtime=True)
    wi: float = param(REAL, 0.0, doc="integral rate of the link error (its gain wi times the loop's static gain; "
                      "0: none)", unit="1/s", lower=0.0, lower_strict=False, runtime=True)


@dataclass(frozen=True, kw_only=True)
class ActuatorParams(Record):
    """The motors' limits (docs/robot.md "Actuator limits"): what the simulated plant's input,
    the controller's output, the generated C step and the FMU respect.

    Without a ``torque_limit`` an arm's URDF effort limits apply (:attr:`ScenarioParams.torque_limit`);
    a planar chain without one is unlimited, as in the paper.
    """

    torque_limit: tuple[float, ...] | None = param(
        PER_JOINT, None, doc="|tau_i| <= torque_limit_i: the controller's output saturates there, and so does "
        "the simulated plant's input (default: a URDF's effort limits, else none)", unit="N m", lower=0.0,
        runtime=True, c_name="TAU_MAX")
    torque_rate_limit: tuple[float, ...] | None = param(
        PER_JOINT, None, doc="|tau_i(k) - tau_i(k-1)| <= torque_rate_limit_i Ts: the slew limit of the sampled "
        "step (C, FMU, sampled-data runs; the continuous-time run reports the peak rate; default none)",
        unit="N m/s", lower=0.0, runtime=True, c_name="TAU_RATE_MAX")
    anti_windup: str = param(
        ChoiceKind(ANTI_WINDUP_NAMES), "clamping", doc="how the motor-side ISS integral of (6) moves while "
        "the torque is limited (docs/robot.md \"Actuator limits\")", eq="(6)")
    aw_time: float | None = param(
        OptionalRealKind(), None, doc="tracking time T_t of the back-calculation (default 1/sqrt(k2), "
        "sqrt(T_i T_d) of the ISS surface (6): T_i = k1/k2, T_d = 1/k1)", unit="s", lower=0.0, runtime=True,
        c_name="AW_TIME")

    @property
    def n(self) -> int | None:
        """Joints of the limits given (None when neither is)."""
        for value in (self.torque_limit, self.torque_rate_limit):
            if value is not None:
                return len(value)
        return None


#: How a position is sensed: an encoder, or not at all.
POSITION_SENSING = ("encoder", "none")
#: How the velocities are obtained: measured (a tachometer, a drive's estimate) or differenced positions.
VELOCITY_SENSING = ("measured", "differenced")
#: What a drive takes: a torque command (what every controller here gives), or a position set-point only.
DRIVES = ("torque", "position")
#: The signals a controller may need, by the measurement blocks that carry them.
SENSED_SIGNALS = ("q", "dq", "qm", "dqm")


@dataclass(frozen=True, kw_only=True)
class SensorParams(Record):
    """What the arm senses and what its drives take (docs/robot.md "Does your arm fit?"):
    checked against what the controller needs before any run (``scenario --check``).  The
    defaults are the paper's: both sides' positions and velocities, a torque-commanded drive.
    Simulation does not read it (``deploy-study`` and ``tune --sampled`` model the sensors by
    their own options)."""

    link_position: str = param(ChoiceKind(POSITION_SENSING), "encoder",
                               doc="the link-side position q (after the spring): an encoder, or none")
    motor_position: str = param(ChoiceKind(POSITION_SENSING), "encoder",
                                doc="the motor-side position qm (before the spring, on the link's scale): an encoder, "
                                    "or none")
    velocity: str = param(ChoiceKind(VELOCITY_SENSING), "measured",
                          doc="the velocities dq, dqm: measured, or differenced from the positions")
    counts_link: tuple[int, ...] | None = param(COUNTS, None, doc="link-side encoder counts per revolution (default: "
                                                "not stated)", unit="1/rev")
    counts_motor: tuple[int, ...] | None = param(COUNTS, None, doc="motor-side encoder counts per revolution, on the "
                                                 "link's scale (default: not stated)", unit="1/rev")
    drive: str = param(ChoiceKind(DRIVES), "torque",
                       doc="what the drive takes: a torque command, or a position set-point only (a hobby servo)")

    @property
    def n(self) -> int | None:
        """Joints of the counts given (None when neither is)."""
        for value in (self.counts_link, self.counts_motor):
            if value is not None:
                return len(value)
        return None

    def has(self, signal: str) -> bool:
        """Whether the arm gives ``signal`` (one of ``SENSED_SIGNALS``): a velocity is there
        when its position is (measured or differenced)."""
        side = self.link_position if signal in ("q", "dq") else self.motor_position
        return side == "encoder"


@dataclass(frozen=True, kw_only=True)
class ScenarioParams(Record):
    """One study: plants, reference, disturbance, initial state, controller and gains, horizon.

    The file form is a TOML file with the same keys (``fjrm-cg scenario --show section4``).
    ``controller`` is any non-empty name here: the registry is built from these records, so
    the application checks it (``fjrm_cg.controllers.known_controller``, run on every
    scenario file read).
    """

    name: str = param(TEXT, "unnamed", doc="name of the scenario (recorded in the outputs)")
    controller: str = param(TEXT, "dnismco", doc="controller the commands run unless --controller is given")
    T: float = param(REAL, 10.0, doc="horizon", unit="s", lower=0.0)
    dt: float = param(REAL, 1e-4, doc="RK4 integration step of the simulation", unit="s", lower=0.0)
    Ts: float = param(REAL, 1e-4, doc="controller sample time Ts", unit="s", lower=0.0, runtime=True)
    nominal: PlantParams | ArmParams = param(PLANT, doc="the plant model the controller knows (M_no, K, Jm)")
    actual: PlantParams | ArmParams = param(PLANT, doc="the plant that is simulated")
    reference: ReferenceParams = param(RecordKind(ReferenceParams), doc="desired link trajectory q_d(t)")
    disturbance: DisturbanceParams = param(RecordKind(DisturbanceParams), doc="external disturbance tau_d(t)")
    initial: InitialState = param(RecordKind(InitialState), doc="initial plant state y0")
    gains: DnismcoGains = param(RecordKind(DnismcoGains, optional=True), None,
                                doc="gains of the DNISMCO family (ka: output bound); default the paper's Section 4 "
                                    "gains, for any number of joints (fjrm-cg tune finds gains for a plant)")
    tsmdo: TsmdoGains = param(RecordKind(TsmdoGains), TsmdoGains(), doc="observer gains of NN-TSMD")
    dsc: DscGains = param(RecordKind(DscGains), DscGains(), doc="gains of the DSC baseline")
    motor_pd: MotorPdGains = param(RecordKind(MotorPdGains), MotorPdGains(),
                                   doc="gains of the motor-side PD with gravity compensation (a real arm's baseline)")
    fsf: StateFeedbackGains = param(RecordKind(StateFeedbackGains), StateFeedbackGains(),
                                    doc="gains of the full-state feedback around the inverse-dynamics feedforward "
                                        "(a real arm's baseline)")
    actuators: ActuatorParams = param(RecordKind(ActuatorParams), ActuatorParams(),
                                      doc="actuator limits: torque, torque rate, anti-windup")
    sensors: SensorParams = param(RecordKind(SensorParams), SensorParams(),
                                  doc="what the arm senses and what its drives take (checked against the controller)")

    @classmethod
    def section_of(cls, record_type: type) -> str:
        """The scenario field that holds a record of ``record_type`` (e.g. ``fsf`` for
        StateFeedbackGains, ``tsmdo`` for NN-TSMD's observer gains); KeyError for none."""
        for name, p in declarations(cls):
            if isinstance(p.kind, RecordKind) and p.kind.cls is record_type:
                return name
        raise KeyError(f"ScenarioParams has no section of type {record_type.__name__}")

    def _check(self) -> None:
        owner = "ScenarioParams"
        n = self.nominal.n
        if self.gains is None:
            object.__setattr__(self, "gains", DnismcoGains.section4(n))
        if type(self.actual) is not type(self.nominal):
            raise ParameterError(f"{owner}.actual: a {type(self.actual).__name__}, the nominal plant a "
                                 f"{type(self.nominal).__name__}: both planar chains or both URDF arms")
        for name in ("actual", "reference", "disturbance", "initial", "gains"):
            got = getattr(self, name).n
            if got != n:
                raise ParameterError(
                    f"{owner}.{name}: has {got} joints, expected {n} (the nominal plant's)")
        got = self.actuators.n
        if got is not None and got != n:
            raise ParameterError(f"{owner}.actuators: has {got} joints, expected {n} (the nominal plant's)")
        got = self.sensors.n
        if got is not None and got != n:
            raise ParameterError(f"{owner}.sensors: has {got} joints, expected {n} (the nominal plant's)")
        if self.actuators.torque_rate_limit is not None and self.torque_limit is None:
            raise ParameterError(f"{owner}.actuators.torque_rate_limit: needs a torque limit as well "
                                 "(actuators.torque_limit, or a URDF with effort limits)")
        if self.dt > self.T:
            raise ParameterError(f"{owner}.dt = {self.dt}: must be <= T = {self.T}")
        ratio = self.T / self.dt
        if not ratio <= MAX_STEPS:
            raise ParameterError(f"{owner}.dt = {self.dt}: T/dt = {ratio:.3g} steps, at most {MAX_STEPS:.0e} "
                                 "allowed (raise dt or lower T)")
        if abs(ratio - round(ratio)) > _STEP_ROUNDING * ratio:
            raise ParameterError(f"{owner}.T = {self.T}: must be a whole number of steps dt = {self.dt} "
                                 f"(T/dt = {ratio:.6g})")
        lo, hi = self.reference.span
        if not (lo <= 0.0 and self.T <= hi):
            source = f"csv {self.reference.csv!r}" if self.reference.csv else "samples"
            raise ParameterError(f"{owner}.reference: its {source} spans t = {lo:g} to {hi:g} s: it must cover 0 to "
                                 f"T = {self.T:g} s")
        # The BLF law is only defined for |e_i| < ka_i: check e(0) = q(0) - q_d(0).
        qd_start = self.reference.at(0.0)
        for i in range(n):
            e0 = self.initial.q[i] - qd_start[i]
            if not abs(e0) < self.gains.ka[i]:
                raise ParameterError(
                    f"{owner}.gains.ka[{i}] (joint {i + 1}) = {self.gains.ka[i]}: must be > |e_{i + 1}(0)| = {abs(e0)}, with "
                    f"e(0) = initial.q - q_d(0) (the BLF (16) is only defined while |e_i| < ka_i)")
        # DSC's network takes (q, dq): its width bound depends on the scenario's n
        rbf_width_check(f"{owner}.dsc", self.dsc.b, 2 * n, self.dsc.nodes, self.dsc.centre_span)

    @property
    def n(self) -> int:
        return self.nominal.n

    @property
    def torque_limit(self) -> tuple[float, ...] | None:
        """The torque limits in force [N m] (n,): ``actuators.torque_limit``, else an arm's
        URDF effort limits when every active joint has a finite one, else None (unlimited)."""
        if self.actuators.torque_limit is not None:
            return self.actuators.torque_limit
        if isinstance(self.nominal, ArmParams):
            effort = self.nominal.links().limits.effort
            if all(math.isfinite(v) for v in effort):
                return tuple(effort)
        return None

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


@dataclass(frozen=True)
class GainSet:
    """One of the paper's gain settings (Section 4 and the resettings of Tables 1 and 2)."""

    key: str            # run key, e.g. "dnismco" (the original setting), "table1-first"
    table: str          # "Section 4", "Table 1" or "Table 2"
    setting: str        # "original setting", "first resetting", "second resetting"
    gains: DnismcoGains

    @property
    def label(self) -> str:
        """The report label, e.g. "Table 1, first resetting", "original (Section 4)"."""
        return "original (Section 4)" if self.table == "Section 4" else f"{self.table}, {self.setting}"


def paper_gain_sets(n: int = 2) -> tuple[GainSet, ...]:
    """Section 4 (original setting) and the two resettings of Tables 1 and 2."""
    g0 = DnismcoGains.section4(n)
    v = lambda x: (float(x),) * n  # noqa: E731
    return (
        GainSet("dnismco", "Section 4", "original setting", g0),
        GainSet("table1-first", "Table 1", "first resetting",
                replace(g0, K1=v(450), K2=v(450), k1=30.0, k2=15.0, Ko=v(450))),
        GainSet("table1-second", "Table 1", "second resetting",
                replace(g0, K1=v(400), K2=v(400), k1=25.0, k2=10.0, Ko=v(400))),
        GainSet("table2-first", "Table 2", "first resetting",
                replace(g0, b=5.0, gamma_C=75.0, gamma_G=75.0, eta_C=5e-4, eta_G=5e-4, Lambda=v(40))),
        GainSet("table2-second", "Table 2", "second resetting",
                replace(g0, b=1.0, gamma_C=50.0, gamma_G=50.0, eta_C=1e-3, eta_G=1e-3, Lambda=v(30))),
    )


#: The declaration of the sample time block Ts of every controller's runtime vector.
SAMPLE_TIME = declared(ScenarioParams, "Ts")
