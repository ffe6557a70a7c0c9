"""A scenario's actual plant as a MuJoCo model (docs/mujoco.md): the links, a world-fixed rotor
hinge per joint with the rotor inertia Jm, the spring K (q - qm) a fixed tendon (+1 on the
link joint, -1 on the rotor joint, stiffness K), a motor actuator per rotor with the torque
limit as its ctrlrange, gravity, RK4, no contacts.

A URDF arm goes through MuJoCo's own URDF importer (an independent reading of the file: the
joint order, frames and inertia rotations are MuJoCo's), with what the importer changes in the
plant undone and named (:attr:`MujocoModel.undone`): joint damping, joint limits made
constraints, effort limits copied onto the joints, armature, friction loss, the mimic
equalities and the joints that are not active (locked at 0, as eq. (1) has them).  The
planar chain of Section 4 is written as MJCF bodies: a point mass at each link's tip and the
link inertia J_k on the k-th diagonal of M(q) alone, which is MuJoCo's joint armature.

The MJCF is written here with every number in full precision (``repr``): MuJoCo's own
``MjSpec.to_xml`` rounds to six digits, 4.5e-6 kg on a Panda link.  mujoco is the optional
``mujoco`` extra, imported by the functions that need it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, fields

import numpy as np

from symbolic import ArmParams, ParameterError, PlantParams, ScenarioParams

__all__ = ["MUJOCO_EXTRA", "POINT_MASS_INERTIA", "PAYLOAD_INERTIA", "MujocoEffects", "MujocoModel", "require_mujoco",
           "mujoco_model"]

#: How to install the optional dependency, for the one line a run without it prints.
MUJOCO_EXTRA = "pip install 'fjrm-cg[mujoco]' (mujoco>=3,<4)"
#: The planar chain's point masses need an inertia MuJoCo accepts (each entry above its
#: mjMINVAL, 1e-15): about the joint axis z the smallest it takes, 2e-15 kg m^2 (M(q) moves by
#: at most n times that, below the rounding of its entries), about x and y 1e-3 kg m^2, which
#: no z-axis hinge feels.
POINT_MASS_INERTIA = (1e-3, 1e-3, 2e-15)


#: A payload is a point mass: the smallest inertia MuJoCo accepts about every axis (above its
#: mjMINVAL, 1e-15 kg m^2), whatever the arm's joint axes.
PAYLOAD_INERTIA = (2e-15, 2e-15, 2e-15)


def _effect(doc: str, unit: str, mujoco: str):
    return field(default=0.0, metadata={"doc": doc, "unit": unit, "mujoco": mujoco})


@dataclass(frozen=True)
class MujocoEffects:
    """Physics the project's plant (eq. (1)-(2)) does not have, added to the MuJoCo model only
    (issue 34 item 3; docs/mujoco.md "Unmodelled physics"); each >= 0, 0 leaving it out.  The
    same value on every link joint."""

    damping: float = _effect("viscous joint damping on each link joint", "N m s/rad", "joint damping")
    frictionloss: float = _effect("dry friction on each link joint, MuJoCo's soft friction-loss constraint (its "
                                  "default softness: solref 0.02 s, damping ratio 1; solimp 0.9 0.95 0.001)", "N m",
                                  "joint frictionloss")
    armature: float = _effect("rotor-like inertia added on each link joint's diagonal of M(q)", "kg m^2",
                              "joint armature")
    payload: float = _effect("a point mass at the tip: the planar chain's last link's tip, an arm's last moving "
                             "body's centre of mass (its fixed children fused in)", "kg", "a body")
    backlash: float = _effect("the play of each joint's transmission: the spring K exerts nothing while "
                              "|q - qm| < backlash / 2", "rad", "tendon springlength, a dead band")

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"MujocoEffects.{f.name} = {v!r}: must be a finite number >= 0 "
                                     f"[{f.metadata['unit']}]")
            object.__setattr__(self, f.name, float(v))

    @property
    def any(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self))

    def describe(self) -> list[str]:
        """One line per effect that is on: its value, unit and what it is."""
        return [f"{f.name} {getattr(self, f.name):g} {f.metadata['unit']}: {f.metadata['doc']}"
                for f in fields(self) if getattr(self, f.name)]

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class MujocoModel:
    """The MJCF of a scenario's actual plant and the names the loop reads it by.

    Attributes
    ----------
    xml : the model's MJCF text.
    links : the link joints, in the order of q.
    motors : the rotor joints, in the order of q; each has an actuator of its name.
    undone : what MuJoCo's URDF importer changed in the plant and this model reset, one line
        each (empty for a planar chain, written as MJCF).
    effects : the physics added beyond eq. (1)-(2) (none: the project's plant).
    """

    xml: str
    links: tuple[str, ...]
    motors: tuple[str, ...]
    undone: tuple[str, ...]
    effects: MujocoEffects = MujocoEffects()

    @property
    def n(self) -> int:
        return len(self.links)


def require_mujoco() -> None:
    """Raise one :class:`~symbolic.ParameterError` naming the extra unless mujoco 3.x imports."""
    try:
        import mujoco  # noqa: F401  (the optional mujoco extra)
    except ImportError:
        raise ParameterError(f"mujoco: the mujoco package is not installed: {MUJOCO_EXTRA}") from None
    major = int(str(mujoco.__version__).split(".")[0])
    if major != 3:
        raise ParameterError(f"mujoco: version {mujoco.__version__} installed, 3.x expected (its 4.x is a stub): "
                             f"{MUJOCO_EXTRA}")


def _f(v: float) -> str:
    return repr(float(v))


def _v(values) -> str:
    return " ".join(_f(x) for x in values)


def _name(text: str) -> str:
    """An MJCF name attribute: the text, with XML's special characters escaped."""
    return text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;")


def _stripped_urdf(urdf_text: str, where: str) -> str:
    """The URDF without its visual and collision elements (meshes MuJoCo would look for; the
    plant is the inertials)."""
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as exc:
        raise ParameterError(f"{where}: not well-formed XML ({exc})") from None
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    return ET.tostring(root, encoding="unicode")


def _body(spec, name: str, what: str, where: str):
    body = next((b for b in spec.bodies if b.name == name), None)
    if body is None:
        raise ParameterError(f"{where}: MuJoCo's import of the URDF has no link {name} ({what})")
    return body


def _sub_chain(spec, arm: ArmParams, where: str) -> list[str]:
    """The links eq. (1) leaves out with ``tip_link`` removed from ``spec`` (those off the chain
    from base_link to tip_link, and those below the tip), as the project's URDF reader does;
    the links above ``base_link`` stay, welded to the world by the inactive joints' deletion
    (they move nothing); what was done, one line each."""
    out = []
    if arm.base_link is not None:
        _body(spec, arm.base_link, "base_link", where)
        out.append(f"links above base_link {arm.base_link} welded to the world at q = 0 (eq. (1) leaves them out; "
                   "fixed, they move nothing)")
    if arm.tip_link is None:
        return out
    base = arm.base_link or spec.worldbody.first_body().name
    chain, body = set(), _body(spec, arm.tip_link, "tip_link", where)
    while body.name != base:
        chain.add(body.name)
        body = body.parent
        if body.name == "world":
            raise ParameterError(f"{where}: tip_link {arm.tip_link} is not below base_link {base} in MuJoCo's import")
    removed = []
    for name in [base, *chain]:
        for child in list(_body(spec, name, "the chain", where).bodies):
            if child.name not in chain:
                removed.append(child.name)
                spec.delete(child)
    if removed:
        out.append(f"links off the chain from {base} to tip_link {arm.tip_link} removed (eq. (1) has only the chain): "
                   f"{', '.join(removed)} and what is below them")
    return out


def _base_gravity(spec, arm: ArmParams, where: str) -> list[float]:
    """The scenario's gravity (in base_link's frame) in MuJoCo's world, the URDF root's frame:
    rotated by base_link's orientation at q = 0, the product of the body quaternions from the
    world down to it (the spec's, before any fusing: the compiler would fuse base_link away)."""
    if arm.base_link is None:
        return [float(g) for g in arm.gravity]
    import mujoco  # the optional mujoco extra
    chain, body = [], _body(spec, arm.base_link, "base_link", where)
    while body.name != "world":
        chain.append(body)
        body = body.parent
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for b in reversed(chain):
        out = np.zeros(4)
        quat = np.asarray(b.quat, dtype=float)
        mujoco.mju_mulQuat(out, q, quat / np.linalg.norm(quat))
        q = out
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return [float(v) for v in R.reshape(3, 3) @ np.asarray(arm.gravity, dtype=float)]


def _arm_spec(arm: ArmParams, urdf_text: str, where: str):
    """The MjSpec of a URDF arm after MuJoCo's importer, its changes undone; (spec, undone)."""
    import mujoco  # the optional mujoco extra
    try:
        spec = mujoco.MjSpec.from_string(_stripped_urdf(urdf_text, where))
    except ValueError as exc:
        raise ParameterError(f"{where}: MuJoCo cannot import the URDF: {str(exc).splitlines()[0]}") from None
    undone = ["visual and collision elements removed before the import (meshes; the plant is the inertials)"]
    if list(spec.equalities):
        undone.append(f"{len(list(spec.equalities))} mimic equality constraint(s) removed")
        for e in list(spec.equalities):
            spec.delete(e)
    names = [j.name for j in spec.joints]
    missing = [j for j in arm.joints if j not in names]
    if missing:
        raise ParameterError(f"{where}: MuJoCo's import of the URDF has no joint {', '.join(missing)}")
    undone += _sub_chain(spec, arm, where)
    inactive = [j for j in list(spec.joints) if j.name not in arm.joints]
    if inactive:
        undone.append(f"joints not in [robot] joints locked at 0 (deleted, their links welded): "
                      f"{', '.join(j.name for j in inactive)}")
        for j in inactive:
            spec.delete(j)
    gravity = _base_gravity(spec, arm, where)
    spec.fuse_static()
    damped = [j.name for j in spec.joints if any(float(v) != 0.0 for v in j.damping)]
    limited = [j.name for j in spec.joints if j.limited != mujoco.mjtLimited.mjLIMITED_FALSE
               and float(j.range[1]) > float(j.range[0])]
    effort = [j.name for j in spec.joints if j.actfrclimited != mujoco.mjtLimited.mjLIMITED_FALSE
              and float(j.actfrcrange[1]) > float(j.actfrcrange[0])]
    armature = [j.name for j in spec.joints if float(j.armature) != 0.0]
    friction = [j.name for j in spec.joints if float(j.frictionloss) != 0.0]
    for what, joints in (("joint damping (URDF <dynamics damping>) set to 0", damped),
                         ("position limits (URDF <limit lower upper>, constraints in MuJoCo) removed", limited),
                         ("effort limits copied onto the joints (URDF <limit effort>) removed: the motor "
                          "actuators hold the torque limit", effort),
                         ("armature set to 0 (the rotor inertia is the rotor joint's)", armature),
                         ("friction loss (URDF <dynamics friction>) set to 0", friction)):
        if joints:
            undone.append(f"{what}: {', '.join(joints)}")
    for j in spec.joints:
        j.damping = [0.0] * len(j.damping)
        j.frictionloss = 0.0
        j.armature = 0.0
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    by_name = {j.name: j for j in spec.joints}
    for k, name in enumerate(arm.joints):
        body = by_name[name].parent          # the link joint k moves, its fixed children fused in
        body.mass = float(body.mass) * arm.mass_factors[k]
        if math.isnan(float(body.fullinertia[0])):      # a fused body's inertia is principal
            body.inertia = [float(v) * arm.inertia_factors[k] for v in body.inertia]
        else:
            body.fullinertia = [float(v) * arm.inertia_factors[k] for v in body.fullinertia]
    spec.option.gravity = gravity
    if arm.base_link is not None:
        undone.append(f"gravity {list(arm.gravity)} of base_link {arm.base_link}'s frame given in the URDF root's "
                      f"frame, MuJoCo's world: {[float(f'{g:.12g}') for g in gravity]} m/s^2")
    return spec, tuple(undone)


def _planar_spec(p: PlantParams):
    """The MjSpec of the planar chain: x along the links at q = 0, gravity along -y."""
    import mujoco  # the optional mujoco extra
    spec = mujoco.MjSpec()
    parent = spec.worldbody
    for k in range(p.n):
        body = parent.add_body(name=f"link{k + 1}", pos=[0.0 if k == 0 else p.lengths[k - 1], 0.0, 0.0])
        body.add_joint(name=f"joint{k + 1}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0],
                       armature=p.link_inertias[k])
        body.mass = p.masses[k]
        body.ipos = [p.lengths[k], 0.0, 0.0]
        body.inertia = list(POINT_MASS_INERTIA)
        body.explicitinertial = True
        parent = body
    spec.option.gravity = [0.0, -p.gravity, 0.0]
    return spec


#: The look of the links in a viewer (docs/mujoco.md "Your own MuJoCo setup"): a capsule from
#: each link's frame to each child's, and a sphere at a tip, radius this fraction of the
#: arm's longest link; geoms with no mass and no contacts, so the plant is the inertials alone.
VISUAL_RADIUS = 0.08
_VISUAL = 'contype="0" conaffinity="0" group="1" mass="0" rgba="0.55 0.62 0.72 1"'


def _bodies_text(m, rotors: set[int]) -> list[str]:
    """The MJCF body tree of the compiled model ``m`` (its bodies and hinge or slide joints;
    visual geoms on the links, none on the ``rotors``' bodies)."""
    import mujoco  # the optional mujoco extra
    children: dict[int, list[int]] = {}
    for b in range(1, m.nbody):
        children.setdefault(int(m.body_parentid[b]), []).append(b)
    longest = max([float(np.linalg.norm(m.body_pos[c])) for c in range(1, m.nbody) if c not in rotors
                   and int(m.body_parentid[c]) != 0] + [float(np.linalg.norm(m.body_ipos[c])) for c in range(1, m.nbody)
                                                          if c not in rotors] + [1e-3])
    radius = _f(VISUAL_RADIUS * longest)
    kinds = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}
    lines: list[str] = []

    def body(b: int, indent: str) -> None:
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        lines.append(f'{indent}<body name="{_name(name)}" pos="{_v(m.body_pos[b])}" quat="{_v(m.body_quat[b])}">')
        lines.append(f'{indent}  <inertial pos="{_v(m.body_ipos[b])}" quat="{_v(m.body_iquat[b])}" '
                     f'mass="{_f(m.body_mass[b])}" diaginertia="{_v(m.body_inertia[b])}"/>')
        for j in range(m.njnt):
            if int(m.jnt_bodyid[j]) != b:
                continue
            kind = kinds.get(int(m.jnt_type[j]))
            if kind is None:
                raise ParameterError(f"mujoco: joint {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)} is neither "
                                     "a hinge nor a slide")
            lines.append(f'{indent}  <joint name="{_name(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j))}" '
                         f'type="{kind}" pos="{_v(m.jnt_pos[j])}" axis="{_v(m.jnt_axis[j])}" '
                         f'armature="{_f(m.dof_armature[m.jnt_dofadr[j]])}" '
                         f'damping="{_f(m.dof_damping[m.jnt_dofadr[j]])}" '
                         f'frictionloss="{_f(m.dof_frictionloss[m.jnt_dofadr[j]])}" '
                         'limited="false" actuatorfrclimited="false"/>')
        if b not in rotors:
            kids = [c for c in children.get(b, []) if c not in rotors]
            for c in kids:
                if float(np.linalg.norm(m.body_pos[c])) > 0:
                    lines.append(f'{indent}  <geom type="capsule" fromto="0 0 0 {_v(m.body_pos[c])}" size="{radius}" '
                                 f'{_VISUAL}/>')
            if not kids:        # a tip: to its centre of mass (the planar chain's point mass)
                if float(np.linalg.norm(m.body_ipos[b])) > 0:
                    lines.append(f'{indent}  <geom type="capsule" fromto="0 0 0 {_v(m.body_ipos[b])}" size="{radius}" '
                                 f'{_VISUAL}/>')
                lines.append(f'{indent}  <geom type="sphere" pos="{_v(m.body_ipos[b])}" size="{radius}" {_VISUAL}/>')
        for c in children.get(b, []):
            body(c, indent + "  ")
        lines.append(f"{indent}</body>")

    for c in children.get(0, []):
        if c not in rotors and float(np.linalg.norm(m.body_pos[c])) > 0:     # the base, to the first link
            lines.append(f'    <geom type="capsule" fromto="0 0 0 {_v(m.body_pos[c])}" size="{radius}" {_VISUAL}/>')
        body(c, "    ")
    return lines


def _add_effects(spec, links: tuple[str, ...], effects: MujocoEffects) -> None:
    """The effects on the link joints of ``spec`` and the payload on its last link."""
    by_name = {j.name: j for j in spec.joints}
    for name in links:
        joint = by_name[name]
        joint.damping = [effects.damping] + [0.0] * (len(joint.damping) - 1)
        joint.frictionloss = effects.frictionloss
        joint.armature = float(joint.armature) + effects.armature
    if effects.payload:
        last = by_name[links[-1]].parent
        tip = last.add_body(name=f"{links[-1]}_payload", pos=[float(v) for v in last.ipos])
        tip.mass = effects.payload
        tip.ipos = [0.0, 0.0, 0.0]
        tip.inertia = list(PAYLOAD_INERTIA)
        tip.explicitinertial = True


def mujoco_model(scenario: ScenarioParams, urdf_text: str | None = None, *, where: str = "robot.urdf",
                 effects: MujocoEffects = MujocoEffects()) -> MujocoModel:
    """The MuJoCo model of ``scenario``'s actual plant.

    Parameters
    ----------
    scenario : its ``actual`` plant (with the uncertain plant's factors), its torque limit.
    urdf_text : the URDF file's text, for an arm (read by the caller, safely); unused for a
        planar chain.
    where : the file or option to name in a message.
    effects : physics added beyond eq. (1)-(2) (default none).
    """
    require_mujoco()
    import mujoco  # the optional mujoco extra
    p = scenario.actual
    if isinstance(p, ArmParams):
        if urdf_text is None:
            raise ParameterError(f"{where}: the arm's URDF text is needed for its MuJoCo model")
        spec, undone = _arm_spec(p, urdf_text, where)
        links = tuple(p.joints)
    else:
        spec, undone = _planar_spec(p), ()
        links = tuple(f"joint{k + 1}" for k in range(p.n))
    taken = {j.name for j in spec.joints} | {b.name for b in spec.bodies}
    motors = tuple(f"{name}_motor" for name in links)
    clash = [m for m in motors if m in taken or f"{m[:-6]}_rotor" in taken]
    if clash:
        raise ParameterError(f"{where}: the model already names {clash[0]}, the rotor joint of {clash[0][:-6]}")
    for k, motor in enumerate(motors):
        rotor = spec.worldbody.add_body(name=f"{links[k]}_rotor")
        rotor.add_joint(name=motor, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0])
        # the rotor's inertia about its axis is Jm; its mass sits on the axis (no gravity torque)
        rotor.mass = 1.0
        rotor.ipos = [0.0, 0.0, 0.0]
        rotor.inertia = [p.motor_inertias[k]] * 3
        rotor.explicitinertial = True
    _add_effects(spec, links, effects)
    try:
        compiled = spec.compile()
    except ValueError as exc:
        raise ParameterError(f"{where}: MuJoCo cannot compile the model: {str(exc).splitlines()[0]}") from None
    limit = scenario.torque_limit
    tendons = "\n".join(
        f'    <fixed name="{_name(link)}_spring" stiffness="{_f(p.stiffness[k])}" '
        f'springlength="{_f(-effects.backlash / 2) + " " + _f(effects.backlash / 2) if effects.backlash else "0"}">\n'
        f'      <joint joint="{_name(link)}" coef="1"/>\n      <joint joint="{_name(motors[k])}" coef="-1"/>\n'
        "    </fixed>" for k, link in enumerate(links))
    actuators = "\n".join(
        f'    <motor name="{_name(motor)}" joint="{_name(motor)}" gear="1" '
        + (f'ctrllimited="true" ctrlrange="{_f(-limit[k])} {_f(limit[k])}"/>' if limit is not None
           else 'ctrllimited="false"/>') for k, motor in enumerate(motors))
    rotor_ids = {mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_BODY, f"{link}_rotor") for link in links}
    body_lines = "\n".join(_bodies_text(compiled, rotor_ids))
    xml = (f'<mujoco model="{_name(scenario.name)}">\n'
           '  <!-- written by fjrm-cg mujoco: the scenario\'s actual plant, eq. (1)-(2); docs/mujoco.md -->\n'
           '  <compiler angle="radian" autolimits="false" inertiafromgeom="false"/>\n'
           f'  <option gravity="{_v(compiled.opt.gravity)}" integrator="RK4" timestep="{_f(scenario.dt)}">\n'
           '    <flag contact="disable"/>\n  </option>\n'
           f'  <worldbody>\n{body_lines}\n  </worldbody>\n'
           f'  <tendon>\n{tendons}\n  </tendon>\n'
           f'  <actuator>\n{actuators}\n  </actuator>\n</mujoco>\n')
    return MujocoModel(xml=xml, links=links, motors=motors, undone=undone, effects=effects)
