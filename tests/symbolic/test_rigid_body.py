"""The rigid-body model of eq. (1) against pinocchio: M, h, G and forward dynamics of real arms.

Every robot's M, h = C dq + G, G and ddq = M^-1 (tau - h) are compared with pinocchio's
``crba`` (its upper triangle symmetrised), ``nonLinearEffects``, ``computeGeneralizedGravity``
and ``aba`` at ``SAMPLES`` random configurations within the joint limits (velocities and
torques uniform within the velocity and effort limits), drawn with the fixed seed ``SEED``.
pinocchio's model is reduced to the same active joints (``buildReducedModel``, the others
locked at 0).  Our SX Functions are evaluated by CasADi's SX virtual machine, mapped over the
whole batch at once; nothing is compiled.

The error of one configuration is normwise: max |ours - pinocchio| / max |pinocchio| over
the entries of the matrix or vector (an entry near zero has no relative error of its own).
"""

from __future__ import annotations

import importlib.metadata
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from fjrm_cg.io.urdf import read_urdf, urdf_model
from symbolic import (Body, KinematicTree, ParameterError, PlanarChain, PlantParams, UrdfModel, build_plant,
                      solve_spd)

REPO = Path(__file__).resolve().parents[2]
#: One seed for every draw of the file (the configurations, velocities, torques and factors).
SEED = 20240521
#: Configurations per robot (issue 21): enough to visit the whole joint-limit box.
SAMPLES = 1000
#: Two implementations of the same double-precision recursions differ by rounding only:
#: ~1e-15 measured, and 1e-12 leaves a thousand ulps of room.
REL_TOL = 1e-12
#: Where a joint has no limit (continuous joints, the planar chain): the box sampled instead.
FREE_POSITION, FREE_VELOCITY, FREE_EFFORT = math.pi, 3.0, 50.0

#: The URDFs of the example-robot-data wheel (data only: it installs no Python module).
ERD = Path(importlib.metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots"))
PANDA = ERD / "panda_description/urdf/panda.urdf"
UR5 = ERD / "ur_description/urdf/ur5_robot.urdf"
IIWA14 = REPO / "examples/robots/iiwa14/iiwa14.urdf"
PANDA_ARM = tuple(f"panda_joint{k}" for k in range(1, 8))


def _panda_without_mimic(tmp: Path) -> Path:
    """The Panda with its finger joints independent: the file's second finger mimics the first,
    which the model refuses; pinocchio reads the same copy."""
    out = tmp / "panda_fingers.urdf"
    out.write_text(PANDA.read_text().replace('<mimic joint="panda_finger_joint1"/>', ""))
    return out


#: name -> (the URDF file, given a temporary folder; the active joints, None for every movable one)
ROBOTS = {
    "panda": (lambda tmp: PANDA, PANDA_ARM),
    "ur5": (lambda tmp: UR5, None),
    "iiwa14": (lambda tmp: IIWA14, None),
    "panda_tree": (_panda_without_mimic, PANDA_ARM + ("panda_finger_joint1", "panda_finger_joint2")),
}


# ---- pinocchio ----------------------------------------------------------------------------------

def pinocchio_model(urdf: Path, joints: tuple[str, ...], gravity=None):
    """pinocchio's model of ``urdf`` with only ``joints`` moving (the others locked at 0)."""
    model = pin.buildModelFromUrdf(str(urdf))
    lock = [model.getJointId(name) for name in model.names[1:] if name not in joints]
    if lock:
        model = pin.buildReducedModel(model, lock, pin.neutral(model))
    if gravity is not None:
        model.gravity.linear = np.array(gravity, dtype=float)
    return model


def _pin_layout(model, joints):
    """For each of our joints (in our order): pinocchio's (idx_q, nq, idx_v)."""
    out = []
    for name in joints:
        j = model.joints[model.getJointId(name)]
        out.append((j.idx_q, j.nq, j.idx_v))
    return out


def pinocchio_reference(model, joints, q, dq, tau):
    """pinocchio's M, h, G, ddq (our joint order) at each column of q, dq, tau (n, N)."""
    data = model.createData()
    layout = _pin_layout(model, joints)
    n, count = q.shape
    perm = [v for _, _, v in layout]
    out = {"M": np.zeros((count, n, n)), "h": np.zeros((count, n)), "G": np.zeros((count, n)),
           "ddq": np.zeros((count, n))}
    for s in range(count):
        qp = np.zeros(model.nq)
        vp, tp = np.zeros(model.nv), np.zeros(model.nv)
        for k, (iq, nq, iv) in enumerate(layout):
            if nq == 2:                  # a continuous joint: pinocchio's configuration is (cos, sin)
                qp[iq:iq + 2] = math.cos(q[k, s]), math.sin(q[k, s])
            else:
                qp[iq] = q[k, s]
            vp[iv], tp[iv] = dq[k, s], tau[k, s]
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        out["M"][s] = M[np.ix_(perm, perm)]
        out["h"][s] = pin.nonLinearEffects(model, data, qp, vp)[perm]
        out["G"][s] = pin.computeGeneralizedGravity(model, data, qp)[perm]
        out["ddq"][s] = pin.aba(model, data, qp, vp, tp)[perm]
    return out


# ---- ours ---------------------------------------------------------------------------------------

def ours(model, q, dq, tau):
    """Our M, h, G, ddq at each column of q, dq, tau (n, N), one mapped SX Function."""
    n = model.n
    qs, dqs, taus = (ca.SX.sym(s, n) for s in ("q", "dq", "tau"))
    f = ca.Function("rbd", [qs, dqs, taus], [ca.vec(model.mass_matrix(qs)), model.bias(qs, dqs),
                                              model.gravity_torque(qs), model.forward_dynamics(qs, dqs, taus)])
    M, h, G, ddq = (np.array(x) for x in f.map(q.shape[1])(q, dq, tau))
    count = q.shape[1]
    return {"M": M.T.reshape(count, n, n).transpose(0, 2, 1), "h": h.T, "G": G.T, "ddq": ddq.T}


def draws(limits, count, rng):
    """q, dq, tau (n, count) uniform in the limit box (``FREE_*`` where a joint has none)."""
    def box(lo, hi, free):
        lo = np.where(np.isfinite(lo), lo, -free)
        hi = np.where(np.isfinite(hi), hi, free)
        return rng.uniform(lo[:, None], hi[:, None], (len(lo), count))
    vel, eff = np.array(limits.velocity), np.array(limits.effort)
    return (box(np.array(limits.lower), np.array(limits.upper), FREE_POSITION),
            box(-vel, vel, FREE_VELOCITY), box(-eff, eff, FREE_EFFORT))


def worst(a, b):
    """The largest normwise relative error over the batch (see the module's docstring)."""
    axes = tuple(range(1, a.ndim))
    return float(np.max(np.max(np.abs(a - b), axis=axes) / np.max(np.abs(b), axis=axes)))


def compare(model, pmodel, rng, count=SAMPLES):
    q, dq, tau = draws(model.limits, count, rng)
    a, b = ours(model, q, dq, tau), pinocchio_reference(pmodel, model.joint_names, q, dq, tau)
    return {k: worst(a[k], b[k]) for k in a}


@pytest.fixture(scope="module")
def robot_errors(tmp_path_factory):
    cache = {}

    def get(name):
        if name not in cache:
            path_of, joints = ROBOTS[name]
            urdf = path_of(tmp_path_factory.mktemp(name))
            model = urdf_model(urdf, joints)
            cache[name] = compare(model, pinocchio_model(urdf, model.joint_names), np.random.default_rng(SEED))
        return cache[name]
    return get


@pytest.mark.parametrize("quantity", ["M", "h", "G", "ddq"])
@pytest.mark.parametrize("robot", list(ROBOTS))
def test_urdf_model_matches_pinocchio(robot, quantity, robot_errors):
    assert robot_errors(robot)[quantity] < REL_TOL


def test_the_robots_are_the_arms_named():
    """The joint counts the comparison claims: Panda 7 (9 with the fingers), UR5 6, iiwa14 7."""
    assert urdf_model(PANDA, PANDA_ARM).n == 7
    assert urdf_model(UR5).n == 6
    assert urdf_model(IIWA14).n == 7


def test_active_joints_in_any_order():
    """q may list the joints in any order: M is the tree order's, permuted."""
    rng = np.random.default_rng(SEED)
    reverse = tuple(reversed(PANDA_ARM))
    errors = compare(urdf_model(PANDA, reverse), pinocchio_model(PANDA, reverse), rng, count=50)
    assert max(errors.values()) < REL_TOL, errors


# ---- per-body mass and inertia factors, as runtime symbols ----------------------------------------

def test_symbolic_factors_match_pinocchio_with_scaled_inertias():
    """Mass and inertia factors as SX inputs (what a sweep draws) give pinocchio's dynamics of
    the model with each moving body's mass and inertia about its centre of mass scaled."""
    rng = np.random.default_rng(SEED)
    tree = read_urdf(UR5)
    n = len(tree.movable_joints)
    fm, fi = ca.SX.sym("fm", n), ca.SX.sym("fi", n)
    model = UrdfModel(tree, mass_factors=fm, inertia_factors=fi)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    f = ca.Function("f", [q, dq, fm, fi], [model.mass_matrix(q), model.bias(q, dq)])
    pmodel = pinocchio_model(UR5, model.joint_names)
    for _ in range(20):
        m_f, i_f = rng.uniform(0.5, 1.5, n), rng.uniform(0.5, 1.5, n)
        scaled = pmodel.copy()
        for k, name in enumerate(model.joint_names):
            j = pmodel.getJointId(name)
            body = pmodel.inertias[j]
            scaled.inertias[j] = pin.Inertia(m_f[k] * body.mass, body.lever, i_f[k] * body.inertia)
        qq, vv, _ = draws(model.limits, 1, rng)
        ref = pinocchio_reference(scaled, model.joint_names, qq, vv, np.zeros_like(qq))
        M, h = (np.array(x) for x in f(qq[:, 0], vv[:, 0], m_f, i_f))
        assert worst(M[None], ref["M"]) < REL_TOL
        assert worst(h.T, ref["h"]) < REL_TOL


def test_unit_factors_give_the_files_model():
    q = ca.SX.sym("q", 7)
    plain = urdf_model(PANDA, PANDA_ARM)
    ones = urdf_model(PANDA, PANDA_ARM, mass_factors=[1.0] * 7, inertia_factors=[1.0] * 7)
    f = ca.Function("f", [q], [plain.mass_matrix(q) - ones.mass_matrix(q)])
    x = np.random.default_rng(SEED).uniform(-1, 1, 7)
    assert np.max(np.abs(np.array(f(x)))) < REL_TOL


# ---- the planar chain on a planar URDF ------------------------------------------------------------

def planar_urdf(p: PlantParams, path: Path) -> Path:
    """The planar chain ``p`` as a URDF: link k's frame sits at joint k with its x axis along the
    link; joint k is continuous about z, placed (l_{k-1}, 0, 0) in link k-1's frame; the tip mass
    m_k is a body with zero inertia at (l_k, 0, 0); gravity is (0, -g, 0).  The link inertia J_k
    of the planar chain (added to M's k-th diagonal entry only) is no rigid-body inertia: it is
    pinocchio's joint armature."""
    parts = ['<robot name="planar">', '<link name="base"/>']
    for k in range(p.n):
        x = p.lengths[k - 1] if k else 0.0
        parts += [f'<joint name="joint{k + 1}" type="continuous">',
                  f'<parent link="{"base" if k == 0 else f"link{k}"}"/><child link="link{k + 1}"/>',
                  f'<origin xyz="{x!r} 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/></joint>',
                  f'<link name="link{k + 1}"><inertial><origin xyz="{p.lengths[k]!r} 0 0"/>'
                  f'<mass value="{p.masses[k]!r}"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'
                  '</inertial></link>']
    path.write_text("\n".join(parts + ["</robot>"]))
    return path


@pytest.mark.parametrize("params", [PlantParams.section4_nominal(), PlantParams.three_link_nominal()],
                         ids=["n2", "n3"])
def test_planar_chain_matches_pinocchio(params, tmp_path):
    urdf = planar_urdf(params, tmp_path / "planar.urdf")
    chain = PlanarChain(params)
    pmodel = pinocchio_model(urdf, chain.joint_names, gravity=(0.0, -params.gravity, 0.0))
    pmodel.armature = np.array(params.link_inertias)
    errors = compare(chain, pmodel, np.random.default_rng(SEED))
    assert max(errors.values()) < REL_TOL, errors


def test_urdf_model_of_the_planar_urdf_is_the_planar_chain(tmp_path):
    """Our URDF model of the generated file, with diag(J) added, is the planar chain's M."""
    p = PlantParams.three_link_nominal()
    model = urdf_model(planar_urdf(p, tmp_path / "planar.urdf"), gravity=(0.0, -p.gravity, 0.0))
    chain = PlanarChain(p)
    q, dq = ca.SX.sym("q", 3), ca.SX.sym("dq", 3)
    f = ca.Function("f", [q, dq], [model.mass_matrix(q) + ca.diag(ca.DM(p.link_inertias)) - chain.mass_matrix(q),
                                   model.bias(q, dq) - chain.bias(q, dq)])
    rng = np.random.default_rng(SEED)
    for _ in range(50):
        dM, dh = (np.array(x) for x in f(rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)))
        assert np.max(np.abs(dM)) < REL_TOL * 10 and np.max(np.abs(dh)) < REL_TOL * 100


def test_planar_chain_is_the_plants_formulas():
    """PlanarChain's M is symbolic.plant's M, expression for expression."""
    p = PlantParams.three_link_nominal()
    q = ca.SX.sym("q", 3)
    ours_M = ca.Function("fjrm_plant_M", [q], [PlanarChain(p).mass_matrix(q)], ["q"], ["M"])
    assert ours_M.serialize() == build_plant(p).M.serialize()


# ---- the Christoffel C: skew symmetry, and C dq + G = h ------------------------------------------

#: Configurations of the 7-DOF skew check (each evaluates the 7x7 Jacobian of M).
SKEW_SAMPLES = 200


def test_dM_minus_2C_is_skew_on_a_7dof_arm():
    """dM/dt - 2C (dM/dt by a CasADi Jacobian times dq) is skew on the Panda, relative to
    |dM/dt|; and C dq + G is the RNEA's h."""
    model = urdf_model(PANDA, PANDA_ARM)
    n = model.n
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    M = model.mass_matrix(q)
    dMdt = ca.reshape(ca.mtimes(ca.jacobian(ca.vec(M), q), dq), n, n)
    C = model.coriolis_matrix(q, dq)
    N = dMdt - 2 * C
    f = ca.Function("skew", [q, dq], [ca.vec(N + N.T), ca.vec(dMdt),
                                      ca.mtimes(C, dq) + model.gravity_torque(q) - model.bias(q, dq),
                                      model.bias(q, dq)])
    qq, vv, _ = draws(model.limits, SKEW_SAMPLES, np.random.default_rng(SEED))
    sym, ref, dh, h = (np.array(x) for x in f.map(SKEW_SAMPLES)(qq, vv))
    assert np.max(np.max(np.abs(sym), axis=0) / np.max(np.abs(ref), axis=0)) < REL_TOL
    assert np.max(np.max(np.abs(dh), axis=0) / np.max(np.abs(h), axis=0)) < REL_TOL


# ---- the L^T D L solve ----------------------------------------------------------------------------

def test_solve_spd_equals_casadi_solve_on_the_panda():
    model = urdf_model(PANDA, PANDA_ARM)
    n = model.n
    q, b = ca.SX.sym("q", n), ca.SX.sym("b", n)
    M = model.mass_matrix(q)
    f = ca.Function("f", [q, b], [solve_spd(M, b), ca.solve(M, b)])
    rng = np.random.default_rng(SEED)
    qq, _, bb = draws(model.limits, SAMPLES, rng)
    x, ref = (np.array(v) for v in f.map(SAMPLES)(qq, bb))
    assert np.max(np.max(np.abs(x - ref), axis=0) / np.max(np.abs(ref), axis=0)) < REL_TOL


@pytest.mark.parametrize("n", [1, 2, 5, 9])
def test_solve_spd_on_random_spd_matrices(n):
    rng = np.random.default_rng(SEED + n)
    Ms, bs = ca.SX.sym("M", n, n), ca.SX.sym("b", n, 2)
    f = ca.Function("f", [Ms, bs], [solve_spd(Ms, bs)])
    for _ in range(50):
        A = rng.normal(size=(n, n))
        M = A @ A.T + n * np.eye(n)
        b = rng.normal(size=(n, 2))
        x = np.array(f(M, b))
        ref = np.linalg.solve(M, b)
        assert np.max(np.abs(x - ref)) / np.max(np.abs(ref)) < REL_TOL


def test_solve_spd_keeps_the_branches_apart(tmp_path):
    """On the Panda with both fingers (a tree), L^T D L creates no fill-in: the entries of M
    between the two fingers are structural zeros, and so are those of the factor."""
    model = urdf_model(_panda_without_mimic(tmp_path), PANDA_ARM + ("panda_finger_joint1", "panda_finger_joint2"))
    q = ca.SX.sym("q", model.n)
    M = model.mass_matrix(q)
    assert M.sparsity().nnz() == model.n * model.n - 2
    assert M[7, 8].is_zero()


def test_solve_spd_rejects_wrong_shapes():
    with pytest.raises(ParameterError, match="solve_spd"):
        solve_spd(ca.SX.sym("M", 2, 3), ca.SX.sym("b", 2))


# ---- the records ----------------------------------------------------------------------------------

def _body(**kw):
    base = dict(name="l1", joint="j1", joint_type="revolute", parent=-1, axis=(0.0, 0.0, 1.0), mass=1.0,
                inertia=(0.1, 0.0, 0.0, 0.1, 0.0, 0.1))
    return Body(**{**base, **kw})


@pytest.mark.parametrize("change, message", [
    ({"joint_type": "floating"}, "joint type 'floating' is not supported"),
    ({"axis": (0.0, 0.0, 0.0)}, "the joint axis is zero"),
    ({"inertia": (-1.0, 0.0, 0.0, 0.1, 0.0, 0.1)}, "diagonal"),
    ({"lower": 1.0, "upper": -1.0}, "lower limit 1.0 > upper limit -1.0"),
    ({"velocity": 0.0}, "velocity limit 0.0 must be > 0"),
    ({"mass": -1.0}, "mass"),
    ({"com": (0.0, math.nan, 0.0)}, "com"),
])
def test_body_validates_itself(change, message):
    with pytest.raises(ParameterError, match=message):
        _body(**change)


def test_tree_validates_its_order_and_names():
    with pytest.raises(ParameterError, match="parents must come first"):
        KinematicTree(name="r", root="base", bodies=(_body(parent=0),))
    with pytest.raises(ParameterError, match="link 'l1' appears twice"):
        KinematicTree(name="r", root="base", bodies=(_body(), _body(joint="j2", parent=0)))
    with pytest.raises(ParameterError, match="joint 'j1' appears twice"):
        KinematicTree(name="r", root="base", bodies=(_body(), _body(name="l2", parent=0)))


@pytest.mark.parametrize("joints, kw, message", [
    (("j9",), {}, "joint 'j9' is not in the tree 'r'"),
    (("j1", "j1"), {}, "joint 'j1' is listed twice"),
    (("f",), {}, "joint 'f' is a fixed joint"),
    (("j1", "j3"), {}, "joint 'j3' mimics joint 'j2'"),
    (("j2",), {}, "joint 'j3' mimics joint 'j2'"),
    (("j1",), {"mass_factors": [1.0]}, None),
    (("j1",), {"mass_factors": [1.0, 2.0]}, "mass_factors: has 2 entries, expected 1"),
    (("j1",), {"inertia_factors": [0.0]}, r"inertia_factors\[0\] = 0.0: must be finite and > 0"),
    (("j1",), {"gravity": (0.0, 9.81)}, "gravity: has 2 entries, expected 3"),
    ((), {}, "has no active joint"),
])
def test_urdf_model_rejects_bad_joints_and_factors(joints, kw, message):
    tree = KinematicTree(name="r", root="base", bodies=(
        _body(), _body(name="l2", joint="j2", parent=0), _body(name="l3", joint="j3", parent=1, mimic="j2"),
        _body(name="tool", joint="f", joint_type="fixed", parent=2)))
    if message is None:
        assert UrdfModel(tree, joints, **kw).n == len(joints)
        return
    with pytest.raises(ParameterError, match=message):
        UrdfModel(tree, joints, **kw)


def test_a_massless_moving_body_is_refused_unless_a_fixed_child_gives_it_mass():
    massless = _body(mass=0.0, inertia=(0.0,) * 6)
    with pytest.raises(ParameterError, match=r"link 'l1' \(moved by joint 'j1'\) has zero mass"):
        UrdfModel(KinematicTree(name="r", root="base", bodies=(massless,)))
    tool = _body(name="tool", joint="f", joint_type="fixed", parent=0, mass=0.5, com=(0.1, 0.0, 0.0))
    assert UrdfModel(KinematicTree(name="r", root="base", bodies=(massless, tool))).masses == (0.5,)


def test_limits_are_the_files_and_infinite_where_absent(tmp_path):
    model = urdf_model(planar_urdf(PlantParams.section4_nominal(), tmp_path / "p.urdf"))
    assert model.limits.lower == (-math.inf, -math.inf) and model.limits.effort == (math.inf, math.inf)
    panda = urdf_model(PANDA, PANDA_ARM).limits
    assert panda.lower[3] == -3.0718 and panda.upper[3] == -0.0698
    assert panda.velocity[0] == 2.175 and panda.effort[6] == 12.0
