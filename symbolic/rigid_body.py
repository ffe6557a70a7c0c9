"""The rigid-body link dynamics of eq. (1), M(q) ddq + C(q, dq) dq + G(q), behind one interface.

:class:`RigidBodyModel` is what the flexible-joint plant and the controllers' nominal models
ask of the links: M(q) (n, n), the bias h(q, dq) = C(q, dq) dq + G(q), G(q), the Christoffel
C(q, dq) (so that dM/dt - 2C is skew, the property the Lyapunov steps (19) and (58) use), the
joint names and the joint-limit box, all as CasADi SX expressions of the symbols it is given.
Two implementations:

- :class:`PlanarChain`: the paper's planar chain of tip point masses (a
  :class:`~symbolic.params.PlantParams`), whose formulas
  :func:`~symbolic.rigid_body.mass_matrix_expr`, :func:`~symbolic.rigid_body.coriolis_matrix_expr`
  and :func:`~symbolic.rigid_body.potential_expr` live here and are what ``symbolic.plant`` uses,
  expression for expression;
- :class:`UrdfModel`: a spatial arm or tree from a :class:`KinematicTree` record (what
  ``fjrm_cg.io.urdf`` reads from a URDF file): CRBA for M, RNEA for h and G, with revolute,
  continuous and prismatic joints, fixed joints (and joints not listed as active, locked at 0)
  merged into their parent body, per-body mass and inertia factors that may be symbols.

:func:`~symbolic.solve_spd` is the forward dynamics' linear solve, an unrolled L^T D L factorisation
(no pivoting, no branches).  Units are SI (m, kg, kg m^2, rad, N m, N).  Pure builders, no I/O.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from .declare import COUNT, REAL, TEXT, Kind, OptionalNameKind, Record, VectorKind, param
from .errors import ParameterError

__all__ = ["RigidBodyModel", "PlanarChain", "UrdfModel", "KinematicTree", "Body", "JointLimits",
           "MovingBody", "JOINT_TYPES", "STANDARD_GRAVITY", "solve_spd", "merged_bodies", "forward_dynamics", "mass_matrix_expr",
           "coriolis_matrix_expr", "potential_expr", "tip_positions"]

#: The joint types a :class:`Body` may hang from; "continuous" is a revolute joint without
#: position limits (it is kept apart so that the limit box says so).
JOINT_TYPES = ("fixed", "revolute", "continuous", "prismatic")
#: The default gravity vector of a URDF model, in the root link's frame [m/s^2] (z up).
STANDARD_GRAVITY = (0.0, 0.0, -9.81)
#: Entries of a joint origin's rotation this close to 0 or +-1 are made exact: a URDF's
#: rpy of 1.5707963267948966 leaves cos = 6e-17, a rounding of pi/2, not a geometry; snapping
#: changes M by ~1e-16 relative and drops the multiplications by it from the generated C.
ROTATION_SNAP = 1e-14
#: Room for the rounding of a URDF's printed inertias in the physical checks of a link's
#: inertia (:class:`Body`): relative to its trace, so that principal moments written to six
#: digits (a thin rod's 0 as -2e-22, Ixx + Iyy = Izz of a flat plate) pass, while the
#: inconsistent inertias of real files (the Allegro hand's -11%, a negative moment) do not.
INERTIA_RTOL = 1e-5


# ---- the planar chain's formulas (eq. (1) for PlantParams), used by symbolic.plant ------------

def tip_positions(p: "symbolic.params.PlantParams", q: ca.SX) -> list[ca.SX]:
    """Cartesian tip position [x_k; y_k] (2,) of each link of the planar chain [m].

    Angles are measured from the horizontal, each relative to the previous link; ``p`` may
    hold numbers or CasADi expressions (runtime parameters) for the lengths.
    """
    out = []
    x = ca.SX(0)
    yv = ca.SX(0)
    phi = ca.SX(0)
    for k in range(p.n):
        phi = phi + q[k]
        x = x + p.lengths[k] * ca.cos(phi)
        yv = yv + p.lengths[k] * ca.sin(phi)
        out.append(ca.vertcat(x, yv))
    return out


def mass_matrix_expr(p: "symbolic.params.PlantParams", q: ca.SX) -> ca.SX:
    """Inertia matrix M(q) (n, n) of eq. (1): sum_k m_k J_k^T J_k + diag(J) [kg m^2].

    ``p`` may hold numbers (a PlantParams) or CasADi expressions (runtime parameters).
    """
    M = ca.SX(ca.diag(ca.vertcat(*[p.link_inertias[k] for k in range(p.n)])))
    for k, pos in enumerate(tip_positions(p, q)):
        Jk = ca.jacobian(pos, q)
        M = M + p.masses[k] * ca.mtimes(Jk.T, Jk)
    return M


def coriolis_matrix_expr(M: ca.SX, q: ca.SX, dq: ca.SX) -> ca.SX:
    """C(q, dq) (n, n) of eq. (1) from the Christoffel symbols of the first kind of M [kg m^2/s].

    C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) dq_i, so that
    dM/dt - 2C is skew-symmetric (used by the Lyapunov steps (19) and (58)).
    """
    n = q.shape[0]
    dM = [ca.jacobian(M[:, :], q[i]) for i in range(n)]   # dM/dq_i as (n, n)
    dM = [ca.reshape(d, n, n) for d in dM]
    C = ca.SX(n, n)
    for k in range(n):
        for j in range(n):
            c = ca.SX(0)
            for i in range(n):
                c = c + 0.5 * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * dq[i]
            C[k, j] = c
    return C


def potential_expr(p: "symbolic.params.PlantParams", q: ca.SX) -> ca.SX:
    """Gravitational potential U(q) = sum_k m_k g y_k of the planar chain [J]; G(q) of eq. (1) is its gradient."""
    return sum(p.masses[k] * p.gravity * pos[1] for k, pos in enumerate(tip_positions(p, q)))


# ---- the interface ----------------------------------------------------------------------------

def _check_limit(owner: str, name: str, values: tuple[float, ...]) -> None:
    for i, v in enumerate(values):
        if math.isnan(v):
            raise ParameterError(f"{owner}.{name}[{i}] = nan: must be a number or +-inf")


@dataclass(frozen=True)
class JointLimits:
    """The joint-limit box of a rigid-body model, one entry per joint; infinite where the
    model has no limit (a continuous joint, the planar chain).

    Attributes
    ----------
    lower, upper : tuple of float (n,)
        Position limits [rad or m], lower <= upper.
    velocity : tuple of float (n,)
        Speed limits ``|dq| <= velocity`` [rad/s or m/s], > 0.
    effort : tuple of float (n,)
        Torque or force limits ``|tau| <= effort`` [N m or N], > 0.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.lower)
        for name in ("lower", "upper", "velocity", "effort"):
            values = tuple(float(v) for v in getattr(self, name))
            object.__setattr__(self, name, values)
            if len(values) != n:
                raise ParameterError(f"JointLimits.{name}: has {len(values)} entries, expected {n} (as lower)")
            _check_limit("JointLimits", name, values)
        for i in range(n):
            if not self.lower[i] <= self.upper[i]:
                raise ParameterError(f"JointLimits: joint {i}: lower {self.lower[i]} > upper {self.upper[i]}")
            for name in ("velocity", "effort"):
                if not getattr(self, name)[i] > 0:
                    raise ParameterError(f"JointLimits.{name}[{i}] = {getattr(self, name)[i]}: must be > 0")

    @classmethod
    def unbounded(cls, n: int) -> "JointLimits":
        """No limits on any of ``n`` joints."""
        inf = (math.inf,) * n
        return cls(lower=(-math.inf,) * n, upper=inf, velocity=inf, effort=inf)


class RigidBodyModel(ABC):
    """The link side of eq. (1), M(q) ddq + C(q, dq) dq + G(q) = tau, as SX expressions.

    Every method takes CasADi SX column vectors of length :attr:`n` (symbols or expressions)
    and returns expressions of them; joint coordinates are in the order of
    :attr:`joint_names` [rad for revolute, m for prismatic joints].
    """

    @property
    @abstractmethod
    def n(self) -> int:
        """The number of joints (generalized coordinates)."""

    @property
    @abstractmethod
    def joint_names(self) -> tuple[str, ...]:
        """The joints, in the order of q."""

    @property
    @abstractmethod
    def limits(self) -> JointLimits:
        """The joint-limit box (infinite where there is none)."""

    @abstractmethod
    def mass_matrix(self, q: ca.SX) -> ca.SX:
        """M(q) (n, n) of eq. (1), symmetric positive definite [kg m^2, kg m, kg]."""

    @abstractmethod
    def gravity_torque(self, q: ca.SX) -> ca.SX:
        """G(q) (n,) of eq. (1) [N m or N]."""

    def bias(self, q: ca.SX, dq: ca.SX) -> ca.SX:
        """h(q, dq) = C(q, dq) dq + G(q) (n,) of eq. (1) [N m or N]."""
        return ca.mtimes(self.coriolis_matrix(q, dq), dq) + self.gravity_torque(q)

    def coriolis_matrix(self, q: ca.SX, dq: ca.SX) -> ca.SX:
        """C(q, dq) (n, n) of eq. (1) by the Christoffel symbols of M
        (:func:`~symbolic.rigid_body.coriolis_matrix_expr`):
        dM/dt - 2C is skew, as the Lyapunov steps (19) and (58) need.

        ``q`` must be a symbol (M is differentiated with respect to it).
        """
        return coriolis_matrix_expr(self.mass_matrix(q), q, dq)

    def forward_dynamics(self, q: ca.SX, dq: ca.SX, tau: ca.SX) -> ca.SX:
        """ddq = M(q)^-1 (tau - h(q, dq)) (n,) of eq. (1) by :func:`solve_spd` [rad/s^2 or m/s^2]."""
        return solve_spd(self.mass_matrix(q), tau - self.bias(q, dq))


def forward_dynamics(model: RigidBodyModel, q: ca.SX, dq: ca.SX, tau: ca.SX) -> ca.SX:
    """ddq (n,) of eq. (1) for ``model``: ``model.forward_dynamics(q, dq, tau)``."""
    return model.forward_dynamics(q, dq, tau)


def solve_spd(M: ca.SX, b: ca.SX) -> ca.SX:
    """x = M^-1 b for a symmetric positive definite M, by an unrolled L^T D L factorisation.

    M = L^T D L with L unit lower triangular, factored from the last row up (Featherstone's
    LTDL, the LDL^T of M with its rows reversed): for M of a kinematic tree in topological
    order it creates no fill-in, so the structural zeros between branches stay zeros.  No
    pivoting and no branches: exact (to rounding) for every SPD M, and the expression graph is
    the same at every q, ready for code generation.  Used for eq. (1)'s ddq.

    Parameters
    ----------
    M : SX (n, n), symmetric positive definite (only its lower triangle is read).
    b : SX (n,) or (n, m).

    Returns
    -------
    SX (n,) or (n, m), in the units of b over those of M.
    """
    n = M.shape[0]
    if M.shape != (n, n) or b.shape[0] != n:
        raise ParameterError(f"solve_spd: M is {M.shape} and b {b.shape}; expected (n, n) and (n, ...)")
    A = [[M[i, j] for j in range(i + 1)] for i in range(n)]      # the lower triangle, overwritten by L
    d_inv = [ca.SX(0)] * n
    for k in range(n - 1, -1, -1):
        # 2 / (2 D_k) is 1 / D_k exactly (scaling by 2 is exact); written so because CasADi folds
        # x * (1 / D_k) back into x / D_k, and a division costs 14 cycles on a Cortex-M4F against
        # 1 for a multiplication: one division per pivot instead of one per entry (issue 35)
        d_inv[k] = 2 / (2 * A[k][k])
        for i in range(k):
            A[k][i] = A[k][i] * d_inv[k]                           # L_ki = M_ki / D_k
        for i in range(k):
            for j in range(i + 1):
                A[i][j] = A[i][j] - A[k][i] * A[k][j] * A[k][k]    # the Schur complement of row k
    x = [b[i, :] for i in range(n)]
    for k in range(n - 1, -1, -1):          # solve L^T y = b: y_k = b_k - sum_{i>k} L_ik y_i
        for i in range(k):
            x[i] = x[i] - A[k][i] * x[k]
    for k in range(n):
        x[k] = x[k] * d_inv[k]              # D z = y
    for k in range(n):                      # solve L x = z: x_k = z_k - sum_{i<k} L_ki x_i
        for i in range(k):
            x[k] = x[k] - A[k][i] * x[i]
    return ca.vertcat(*x)


# ---- the planar chain -------------------------------------------------------------------------

class PlanarChain(RigidBodyModel):
    """The paper's planar n-link chain (point masses at the link tips, link inertias on the
    diagonal of M), eq. (1), for a :class:`~symbolic.params.PlantParams` or the symbols of
    one (``RecordSymbols``, runtime parameters).

    Its M, C and G are exactly those of ``symbolic.plant``
    (:func:`~symbolic.rigid_body.mass_matrix_expr`, :func:`~symbolic.rigid_body.coriolis_matrix_expr`,
    the gradient of :func:`~symbolic.rigid_body.potential_expr`).  Joints are named
    ``joint1`` ... ``jointn``; the chain has no joint limits.
    """

    def __init__(self, params: "symbolic.params.PlantParams") -> None:
        self.params = params

    @property
    def n(self) -> int:
        return self.params.n

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"joint{k + 1}" for k in range(self.n))

    @property
    def limits(self) -> JointLimits:
        return JointLimits.unbounded(self.n)

    def mass_matrix(self, q: ca.SX) -> ca.SX:
        """M(q) (n, n) of eq. (1), :func:`~symbolic.rigid_body.mass_matrix_expr` [kg m^2]."""
        return mass_matrix_expr(self.params, q)

    def gravity_torque(self, q: ca.SX) -> ca.SX:
        """G(q) (n,) of eq. (1), the gradient of :func:`~symbolic.rigid_body.potential_expr` [N m].
        ``q`` must be a symbol."""
        return ca.gradient(potential_expr(self.params, q), q)


# ---- the kinematic tree record ----------------------------------------------------------------

class _Bound(Kind):
    """A limit: a number, or +-inf where the file gives none."""

    name = "a number or +-inf"

    def coerce(self, owner, name, value, p):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise ParameterError(f"{owner}.{name}: expected a number or +-inf, got {value!r}")
        return float(value)


class _Bodies(Kind):
    """The bodies of a tree, each a :class:`Body`."""

    name = "a sequence of Body"

    def coerce(self, owner, name, value, p):
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
            raise ParameterError(f"{owner}.{name}: expected a sequence of Body, got {value!r}")
        out = tuple(value)
        for i, b in enumerate(out):
            if not isinstance(b, Body):
                raise ParameterError(f"{owner}.{name}[{i}]: expected a Body, got {b!r}")
        return out


_VEC3 = VectorKind(3)


@dataclass(frozen=True, kw_only=True)
class Body(Record):
    """One link of a :class:`KinematicTree` and the joint that attaches it to its parent (a URDF
    ``<link>`` with its ``<inertial>`` and its parent ``<joint>``, as the file writes them).

    The link's frame is its joint's frame; the joint's origin places it in the parent's frame
    at q = 0.
    """

    name: str = param(TEXT, doc="the link's name")
    joint: str = param(TEXT, doc="the name of the joint between the link and its parent")
    joint_type: str = param(TEXT, doc=f"the joint's type, one of {', '.join(JOINT_TYPES)}")
    parent: int = param(COUNT, doc="index of the parent in KinematicTree.bodies; -1 for the tree's root link",
                        lower=-1)
    origin_xyz: tuple[float, float, float] = param(_VEC3, (0.0, 0.0, 0.0), doc="the joint origin's position "
                                                   "in the parent's frame", unit="m")
    origin_rpy: tuple[float, float, float] = param(_VEC3, (0.0, 0.0, 0.0), doc="the joint origin's roll, pitch, "
                                                   "yaw about the parent's fixed x, y, z axes", unit="rad")
    axis: tuple[float, float, float] = param(_VEC3, (1.0, 0.0, 0.0), doc="the joint axis in the link's frame "
                                             "(normalised by the model)")
    mass: float = param(REAL, 0.0, doc="the link's mass", unit="kg", lower=0.0, lower_strict=False)
    com: tuple[float, float, float] = param(_VEC3, (0.0, 0.0, 0.0), doc="the centre of mass in the link's frame",
                                            unit="m")
    inertial_rpy: tuple[float, float, float] = param(_VEC3, (0.0, 0.0, 0.0), doc="the rotation of the inertia's "
                                                     "axes from the link's frame (roll, pitch, yaw)", unit="rad")
    inertia: tuple[float, ...] = param(VectorKind(6), (0.0,) * 6, doc="the inertia tensor about the centre of mass, "
                                       "(ixx, ixy, ixz, iyy, iyz, izz) in the inertial axes", unit="kg m^2")
    lower: float = param(_Bound(), -math.inf, doc="the lower position limit", unit="rad or m")
    upper: float = param(_Bound(), math.inf, doc="the upper position limit", unit="rad or m")
    velocity: float = param(_Bound(), math.inf, doc="the speed limit", unit="rad/s or m/s")
    effort: float = param(_Bound(), math.inf, doc="the torque or force limit", unit="N m or N")
    mimic: str | None = param(OptionalNameKind(), None, doc="the joint this joint mimics (a URDF <mimic>), if any; "
                              "it may lie outside the tree (a sub-chain of a file)")

    def _check(self) -> None:
        where = f"link '{self.name}' (joint '{self.joint}')"
        if self.joint_type not in JOINT_TYPES:
            raise ParameterError(f"{where}: joint type '{self.joint_type}' is not supported "
                                 f"(supported: {', '.join(JOINT_TYPES)})")
        if self.joint_type != "fixed" and math.hypot(*self.axis) == 0.0:
            raise ParameterError(f"{where}: the joint axis is zero")
        ixx, ixy, ixz, iyy, iyz, izz = self.inertia
        if min(ixx, iyy, izz) < 0:
            raise ParameterError(f"{where}: the inertia's diagonal ({ixx}, {iyy}, {izz}) must be >= 0")
        if self.mass > 0:
            self._check_inertia(where)
        if not self.lower <= self.upper:
            raise ParameterError(f"{where}: lower limit {self.lower} > upper limit {self.upper}")
        for name in ("velocity", "effort"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"{where}: {name} limit {getattr(self, name)} must be > 0")

    def _check_inertia(self, where: str) -> None:
        """A massive link's inertia is one a body can have: its principal moments (the
        eigenvalues of the tensor about the centre of mass) are >= 0 (positive semidefinite: a
        point mass and a thin rod are the limits) and each is at most the sum of the other two
        (the triangle inequality: I_k = integral of the squared distance from axis k), within
        :data:`INERTIA_RTOL` of the trace."""
        ixx, ixy, ixz, iyy, iyz, izz = self.inertia
        moments = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
        room = INERTIA_RTOL * float(moments.sum())
        shown = ", ".join(f"{v:.6g}" for v in moments)
        if moments[0] < -room:
            raise ParameterError(f"{where}: the inertia (ixx, ixy, ixz, iyy, iyz, izz) = {self.inertia} is not "
                                 f"positive semidefinite (principal moments {shown} kg m^2): no body has it")
        if moments[0] + moments[1] < moments[2] - room:
            raise ParameterError(f"{where}: the inertia's principal moments {shown} kg m^2 break the triangle "
                                 f"inequality ({moments[0]:.6g} + {moments[1]:.6g} < {moments[2]:.6g}): no body has it")


@dataclass(frozen=True, kw_only=True)
class KinematicTree(Record):
    """A robot's links as a tree fixed to the world at its root link (what a URDF describes).

    ``bodies`` lists every link but the root, parents before children; each one's
    :class:`Body` holds the joint to its parent.  The root link is fixed to the world, so its
    inertia plays no part and is not kept.
    """

    name: str = param(TEXT, doc="the robot's name")
    root: str = param(TEXT, doc="the root link's name (fixed to the world)")
    bodies: tuple[Body, ...] = param(_Bodies(), doc="every link but the root, parents first")

    def _check(self) -> None:
        links = {self.root}          # sets: a list made 1e5 fixed links quadratic (199 s)
        joints: set[str] = set()
        for i, b in enumerate(self.bodies):
            if b.name in links:
                raise ParameterError(f"KinematicTree '{self.name}': link '{b.name}' appears twice")
            if b.joint in joints:
                raise ParameterError(f"KinematicTree '{self.name}': joint '{b.joint}' appears twice")
            if not b.parent < i:
                raise ParameterError(f"KinematicTree '{self.name}': link '{b.name}' (bodies[{i}]) has parent "
                                     f"index {b.parent}; parents must come first")
            links.add(b.name)
            joints.add(b.joint)

    @property
    def movable_joints(self) -> tuple[str, ...]:
        """The joints that are not fixed, parents first."""
        return tuple(b.joint for b in self.bodies if b.joint_type != "fixed")


# ---- merging fixed and locked joints: numbers, before any symbol ------------------------------

def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """The URDF rotation of (roll, pitch, yaw): Rz(yaw) Ry(pitch) Rx(roll) (3, 3)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _snap(R: np.ndarray) -> np.ndarray:
    out = R.copy()
    out[np.abs(out) < ROTATION_SNAP] = 0.0
    ones = np.abs(np.abs(out) - 1.0) < ROTATION_SNAP
    out[ones] = np.sign(out[ones])
    return out


def _inertia_matrix(six: Sequence[float]) -> np.ndarray:
    ixx, ixy, ixz, iyy, iyz, izz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _steiner(c):
    """|c|^2 1 - c c^T (3, 3): the parallel-axis term per unit mass of a point at c."""
    if isinstance(c, np.ndarray):
        return float(c @ c) * np.eye(3) - np.outer(c, c)
    return ca.dot(c, c) * ca.SX.eye(3) - ca.mtimes(c, c.T)


@dataclass(frozen=True)
class MovingBody:
    """A moving body after merging (numbers, SI units): the link an active joint moves, with
    every link rigidly attached to it (by fixed joints, or joints locked at 0) merged in,
    expressed in its own frame (its joint's frame).

    Attributes
    ----------
    link, joint : the link's name and its active joint's.
    prismatic : whether the joint slides (else it turns).
    axis : (3,) the unit joint axis.
    parent : the index of the parent moving body, -1 for the world-fixed root.
    R0, p0 : (3, 3), (3,) the joint frame at q = 0 in the parent moving body's frame [m].
    mass : [kg]; first_moment : (3,) mass times centre of mass [kg m];
    inertia_origin : (3, 3) the rotational inertia about the body's origin [kg m^2].
    body : the active joint's :class:`Body` (its limits).
    """

    link: str
    joint: str
    prismatic: bool
    axis: np.ndarray          # unit joint axis in the body's frame
    parent: int               # index among the moving bodies, -1 for the world-fixed root
    R0: np.ndarray            # the joint frame at q = 0 in the parent moving body's frame
    p0: np.ndarray
    mass: float
    first_moment: np.ndarray  # mass * com
    inertia_origin: np.ndarray  # about the body's origin
    body: Body                # the active joint's record (its limits)

    @property
    def com(self) -> np.ndarray:
        """(3,) the centre of mass [m]."""
        return self.first_moment / self.mass

    @property
    def inertia_com(self) -> np.ndarray:
        """(3, 3) the rotational inertia about the centre of mass [kg m^2]."""
        return self.inertia_origin - self.mass * _steiner(self.com)


def _check_joints(tree: KinematicTree, joints: Sequence[str]) -> None:
    by_joint = {b.joint: b for b in tree.bodies}
    seen: set[str] = set()
    for j in joints:
        if j not in by_joint:
            raise ParameterError(f"joint '{j}' is not in the tree '{tree.name}' (its movable joints: "
                                 f"{', '.join(tree.movable_joints) or 'none'})")
        if j in seen:
            raise ParameterError(f"joint '{j}' is listed twice")
        seen.add(j)
        if by_joint[j].joint_type == "fixed":
            raise ParameterError(f"joint '{j}' is a fixed joint and cannot be active")
    for b in tree.bodies:
        if b.mimic is not None and (b.joint in seen or b.mimic in seen):
            raise ParameterError(f"joint '{b.joint}' mimics joint '{b.mimic}': mimic joints are not supported "
                                 f"(list neither of the two as active, or remove the <mimic>)")
    if not joints:
        raise ParameterError(f"the tree '{tree.name}' has no active joint")


def merged_bodies(tree: KinematicTree, joints: Sequence[str]) -> tuple[MovingBody, ...]:
    """The moving bodies of ``tree`` when only ``joints`` move: every fixed joint, and every joint
    not in ``joints`` locked at 0, merged into its parent body (mass, centre of mass and inertia
    added exactly; what is rigid with the root goes to the world and plays no part).

    Returns the moving bodies parents first (the tree's order, not that of ``joints``).
    ParameterError names the joint or link: a joint not in the tree, fixed, listed twice, a
    mimic joint or one that is mimicked, and a moving body with zero mass after the merge.
    """
    _check_joints(tree, joints)
    active = set(joints)
    anchor: list[int] = []          # per tree body: the index of its moving body (-1: the root)
    pose: list[tuple[np.ndarray, np.ndarray]] = []   # per tree body: (R, p) in its moving body's frame
    moving: list[dict] = []
    for b in tree.bodies:
        Ro, po = _snap(_rpy_matrix(b.origin_rpy)), np.array(b.origin_xyz)
        if b.parent < 0:
            up, Rp, pp = -1, np.eye(3), np.zeros(3)
        else:
            up, (Rp, pp) = anchor[b.parent], pose[b.parent]
        R, p = _snap(Rp @ Ro), Rp @ po + pp
        if b.joint in active:
            axis = np.array(b.axis) / math.hypot(*b.axis)
            moving.append({"link": b.name, "joint": b.joint, "prismatic": b.joint_type == "prismatic",
                           "axis": axis, "parent": up, "R0": R, "p0": p, "mass": 0.0, "first_moment": np.zeros(3),
                           "inertia_origin": np.zeros((3, 3)), "body": b})
            anchor.append(len(moving) - 1)
            pose.append((np.eye(3), np.zeros(3)))
        else:
            anchor.append(up)
            pose.append((R, p))
        k = anchor[-1]
        if k < 0 or b.mass == 0.0:
            continue
        Rb, pb = pose[-1]
        Ri = _snap(_rpy_matrix(b.inertial_rpy))
        Rc = Rb @ Ri
        c = Rb @ np.array(b.com) + pb
        m = moving[k]
        m["mass"] += b.mass
        m["first_moment"] = m["first_moment"] + b.mass * c
        m["inertia_origin"] = m["inertia_origin"] + Rc @ _inertia_matrix(b.inertia) @ Rc.T + b.mass * _steiner(c)
    for m in moving:
        if not m["mass"] > 0:
            raise ParameterError(f"link '{m['link']}' (moved by joint '{m['joint']}') has zero mass, its fixed "
                                 "children merged (no <inertial>, or a mass of 0)")
    return tuple(MovingBody(**m) for m in moving)


# ---- the URDF model: CRBA and RNEA in SX ------------------------------------------------------

def _as_entries(name: str, values, n: int, *, positive: bool) -> list:
    """``values`` (a sequence of numbers or expressions, or a CasADi vector) as n entries; the
    numbers among them must be finite (and > 0 when ``positive``)."""
    if isinstance(values, (ca.SX, ca.MX, ca.DM)):
        if values.numel() != n:
            raise ParameterError(f"UrdfModel.{name}: has {values.numel()} entries, expected {n}")
        return [values[k] for k in range(n)]
    values = list(values)
    if len(values) != n:
        raise ParameterError(f"UrdfModel.{name}: has {len(values)} entries, expected {n}")
    for k, v in enumerate(values):
        if isinstance(v, (int, float)) and not (math.isfinite(v) and (v > 0 or not positive)):
            raise ParameterError(f"UrdfModel.{name}[{k}] = {v}: must be finite" + (" and > 0" if positive else ""))
    return values


def _vec(x) -> ca.SX:
    return ca.SX(ca.DM(x)) if isinstance(x, np.ndarray) else x


def _principal_rotation(axis: np.ndarray, q: ca.SX) -> ca.SX:
    """The rotation by q about a unit ``axis`` (3, 3): written out for +-x, +-y, +-z (the usual
    case, four trigonometric entries), else by Rodrigues' formula."""
    c, s = ca.cos(q), ca.sin(q)
    for k in range(3):
        if abs(axis[k]) == 1.0:
            sk = s * float(axis[k])
            i, j = (k + 1) % 3, (k + 2) % 3
            R = ca.SX.zeros(3, 3)
            R[k, k] = 1
            R[i, i] = c
            R[j, j] = c
            R[j, i] = sk
            R[i, j] = -sk
            return R
    a = ca.DM(axis)
    K = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return c * ca.SX.eye(3) + s * ca.SX(K) + (1 - c) * ca.SX(ca.mtimes(a, a.T))


class UrdfModel(RigidBodyModel):
    """The URDF model: the rigid-body dynamics (1) of a :class:`KinematicTree` with the joints
    ``joints`` active (in that order; the others locked at 0), by the composite rigid body
    algorithm (M) and the recursive Newton-Euler algorithm (h, G) in CasADi SX.

    Parameters
    ----------
    tree : KinematicTree
    joints : sequence of str, optional
        The active joints, in the order of q; default every movable joint of the tree, parents first.
    gravity : 3 numbers or an SX (3,), optional
        The gravity vector in the root link's frame [m/s^2]; default (0, 0, -9.81).
    mass_factors, inertia_factors : n numbers or expressions, or an SX (n,), optional
        Per moving body (the link joint k moves, its fixed children merged in), in the order of
        ``joints``: its mass becomes f_m,k m_k (centre of mass kept) and its inertia about the
        centre of mass f_I,k I_k.  Symbols make them runtime parameters (a sweep's draws, a
        controller's nominal model).  Default 1 (the file's values, with no factor applied).

    Raises
    ------
    ParameterError
        An unknown, fixed, repeated or mimic joint; a moving body without mass; factors of the
        wrong length or not > 0.
    """

    def __init__(self, tree: KinematicTree, joints: Sequence[str] | None = None, *,
                 gravity=STANDARD_GRAVITY, mass_factors=None, inertia_factors=None) -> None:
        joints = tuple(tree.movable_joints if joints is None else joints)
        self.tree = tree
        self._bodies = merged_bodies(tree, joints)
        self._joints = joints
        order = {j: k for k, j in enumerate(joints)}
        self._pos = [order[b.joint] for b in self._bodies]       # tree body i -> its entry of q
        n = len(joints)
        self._gravity = _as_entries("gravity", gravity, 3, positive=False)
        fm = None if mass_factors is None else _as_entries("mass_factors", mass_factors, n, positive=True)
        fi = None if inertia_factors is None else _as_entries("inertia_factors", inertia_factors, n, positive=True)
        self._inertias = []
        for i, b in enumerate(self._bodies):
            if fm is None and fi is None:
                self._inertias.append((b.mass, _vec(b.first_moment), _vec(b.inertia_origin)))
                continue
            f_m = 1.0 if fm is None else fm[self._pos[i]]
            f_i = 1.0 if fi is None else fi[self._pos[i]]
            c = b.com
            self._inertias.append((f_m * b.mass, f_m * _vec(b.first_moment),
                                   f_i * _vec(b.inertia_com) + f_m * b.mass * _vec(_steiner(c))))

    @property
    def n(self) -> int:
        return len(self._joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._joints

    @property
    def link_names(self) -> tuple[str, ...]:
        """The link each joint moves (its moving body, fixed children merged in), in the order of q."""
        out = [""] * self.n
        for i, b in enumerate(self._bodies):
            out[self._pos[i]] = b.link
        return tuple(out)

    @property
    def masses(self) -> tuple[float, ...]:
        """The mass of each moving body, fixed children merged in, before factors [kg], in the order of q."""
        out = [0.0] * self.n
        for i, b in enumerate(self._bodies):
            out[self._pos[i]] = b.mass
        return tuple(out)

    @property
    def limits(self) -> JointLimits:
        rec = [None] * self.n
        for i, b in enumerate(self._bodies):
            rec[self._pos[i]] = b.body
        return JointLimits(lower=tuple(b.lower for b in rec), upper=tuple(b.upper for b in rec),
                           velocity=tuple(b.velocity for b in rec), effort=tuple(b.effort for b in rec))

    # -- the tree's kinematics ------------------------------------------------------------------

    def _tree_order(self, x: ca.SX | None) -> list | None:
        return None if x is None else [x[self._pos[i]] for i in range(len(self._bodies))]

    def _user_order(self, values: list) -> ca.SX:
        out = [None] * self.n
        for i, v in enumerate(values):
            out[self._pos[i]] = v
        return ca.vertcat(*out)

    def _joint(self, i: int, q) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """(R, p, s_w, s_v) of body i at q_i: its frame in its parent's (rotation R (3, 3), origin
        p (3,)) and its motion subspace S = (s_w; s_v) in its own frame."""
        b = self._bodies[i]
        R0 = ca.sparsify(ca.DM(b.R0))
        if b.prismatic:
            return ca.SX(R0), ca.SX(ca.DM(b.p0)) + ca.mtimes(R0, ca.DM(b.axis)) * q, ca.SX.zeros(3), ca.SX(ca.DM(b.axis))
        return ca.mtimes(R0, _principal_rotation(b.axis, q)), ca.SX(ca.DM(b.p0)), ca.SX(ca.DM(b.axis)), ca.SX.zeros(3)

    @staticmethod
    def _apply_inertia(inertia, w, v) -> tuple[ca.SX, ca.SX]:
        """The spatial inertia (m, h = m c, I_o about the origin) times the motion (w, v):
        (I_o w + h x v, m v - h x w)."""
        m, h, Io = inertia
        return ca.mtimes(Io, w) + ca.cross(h, v), m * v - ca.cross(h, w)

    def _rnea(self, q: ca.SX, dq: ca.SX | None, ddq: ca.SX | None, gravity: bool) -> ca.SX:
        """Inverse dynamics tau = M ddq + C dq + G of eq. (1) by the recursive Newton-Euler
        algorithm (spatial vectors (angular; linear) in each body's frame, gravity as the
        root's acceleration -g); ``None`` for dq or ddq means zero (dropped from the graph)."""
        nb = len(self._bodies)
        qt, dqt, ddqt = self._tree_order(q), self._tree_order(dq), self._tree_order(ddq)
        zero = ca.SX.zeros(3)
        g = ca.vertcat(*self._gravity)
        root = (zero, zero, zero, -g if gravity else zero)
        kin, force = [], []
        for i, b in enumerate(self._bodies):
            R, p, sw, sv = self._joint(i, qt[i])
            wp, vp, awp, avp = root if b.parent < 0 else kin[b.parent]
            Et = R.T
            w = ca.mtimes(Et, wp)
            v = ca.mtimes(Et, vp - ca.cross(p, wp))
            aw = ca.mtimes(Et, awp)
            av = ca.mtimes(Et, avp - ca.cross(p, awp))
            if dqt is not None:
                uw, uv = sw * dqt[i], sv * dqt[i]
                w, v = w + uw, v + uv
                aw = aw + ca.cross(w, uw)
                av = av + ca.cross(w, uv) + ca.cross(v, uw)
            if ddqt is not None:
                aw, av = aw + sw * ddqt[i], av + sv * ddqt[i]
            kin.append((w, v, aw, av))
            fn, ff = self._apply_inertia(self._inertias[i], aw, av)
            if dqt is not None:
                hn, hf = self._apply_inertia(self._inertias[i], w, v)
                fn, ff = fn + ca.cross(w, hn) + ca.cross(v, hf), ff + ca.cross(w, hf)
            force.append([fn, ff, R, p, sw, sv])
        tau = [None] * nb
        for i in range(nb - 1, -1, -1):
            fn, ff, R, p, sw, sv = force[i]
            tau[i] = ca.dot(sw, fn) + ca.dot(sv, ff)
            parent = self._bodies[i].parent
            if parent >= 0:
                Rf = ca.mtimes(R, ff)
                force[parent][0] = force[parent][0] + ca.mtimes(R, fn) + ca.cross(p, Rf)
                force[parent][1] = force[parent][1] + Rf
        return self._user_order(tau)

    def mass_matrix(self, q: ca.SX) -> ca.SX:
        """M(q) (n, n) of eq. (1) by the composite rigid body algorithm [kg m^2, kg m, kg]; the
        entries between joints on different branches are structural zeros."""
        nb = len(self._bodies)
        qt = self._tree_order(q)
        joints = [self._joint(i, qt[i]) for i in range(nb)]
        comp = [list(x) for x in self._inertias]                 # composite (m, h, I_o), children added
        for i in range(nb - 1, -1, -1):
            parent = self._bodies[i].parent
            if parent < 0:
                continue
            R, p = joints[i][0], joints[i][1]
            m, h, Io = comp[i]
            hr = ca.mtimes(R, h)
            Io_p = (ca.mtimes(ca.mtimes(R, Io), R.T) + m * _steiner(p) + 2 * ca.dot(p, hr) * ca.SX.eye(3)
                    - ca.mtimes(p, hr.T) - ca.mtimes(hr, p.T))
            comp[parent] = [comp[parent][0] + m, comp[parent][1] + hr + m * p, comp[parent][2] + Io_p]
        M = ca.SX(self.n, self.n)
        for i in range(nb):
            sw, sv = joints[i][2], joints[i][3]
            fn, ff = self._apply_inertia(comp[i], sw, sv)
            M[self._pos[i], self._pos[i]] = ca.dot(sw, fn) + ca.dot(sv, ff)
            j = i
            while self._bodies[j].parent >= 0:
                R, p = joints[j][0], joints[j][1]
                Rf = ca.mtimes(R, ff)
                fn, ff = ca.mtimes(R, fn) + ca.cross(p, Rf), Rf
                j = self._bodies[j].parent
                e = ca.dot(joints[j][2], fn) + ca.dot(joints[j][3], ff)
                M[self._pos[i], self._pos[j]] = e
                M[self._pos[j], self._pos[i]] = e
        return M

    def bias(self, q: ca.SX, dq: ca.SX) -> ca.SX:
        """h(q, dq) = C(q, dq) dq + G(q) (n,) of eq. (1) by RNEA with ddq = 0 [N m or N]."""
        return self._rnea(q, dq, None, True)

    def gravity_torque(self, q: ca.SX) -> ca.SX:
        """G(q) (n,) of eq. (1) by RNEA with dq = ddq = 0 [N m or N]."""
        return self._rnea(q, None, None, True)

    def potential_energy(self, q: ca.SX) -> ca.SX:
        """U(q) = -sum_k m_k g . c_k(q), the links' gravitational energy with c_k the centre of
        mass in the base frame [J]; its gradient is G of eq. (1) (used for the plant's energy)."""
        qt = self._tree_order(q)
        g = ca.vertcat(*self._gravity)
        frames: list[tuple[ca.SX, ca.SX]] = []
        U = ca.SX(0)
        for i, b in enumerate(self._bodies):
            R, p, _, _ = self._joint(i, qt[i])
            if b.parent >= 0:
                Rp, pp = frames[b.parent]
                R, p = ca.mtimes(Rp, R), pp + ca.mtimes(Rp, p)
            frames.append((R, p))
            m, h, _ = self._inertias[i]                  # h = m c in the body frame
            U = U - ca.dot(g, m * p + ca.mtimes(R, h))
        return U

    def inverse_dynamics(self, q: ca.SX, dq: ca.SX, ddq: ca.SX) -> ca.SX:
        """tau = M(q) ddq + h(q, dq) (n,) of eq. (1) by RNEA [N m or N]."""
        return self._rnea(q, dq, ddq, True)
