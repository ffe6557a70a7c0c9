"""Reading a URDF file into the kinematic tree record of the rigid-body model.

:func:`read_urdf` turns a URDF file into a :class:`symbolic.KinematicTree` (the links, their
inertials and the joints between them, as the file writes them) and checks the active joints
a scenario lists; :func:`urdf_model` builds the :class:`symbolic.UrdfModel` from it.  Bad
input raises :class:`symbolic.ParameterError` with one line that names the file and the link
or joint: a missing file, a file that does not parse or is not a ``<robot>``, a joint not in
it, a closed chain (a link with two parents, or links no root reaches), a mimic joint among
the active ones, a moving link with zero mass or no ``<inertial>`` (after its fixed children
are merged), a joint type other than fixed, revolute, continuous or prismatic (floating,
planar) on the chosen chain.

The file is read with the standard library's ``xml.etree``, not yourdfpy: yourdfpy turns
each origin's xyz/rpy into a 4x4 matrix on reading (the record keeps the file's numbers, and
a round trip through a matrix would be a rounding step pinocchio does not take), brings lxml
and trimesh for meshes this model never loads, and does not name the offending element in
its errors.  ``xml.etree`` reads only the elements the dynamics needs (``<link>`` with
``<inertial>``, ``<joint>`` with ``<origin>``, ``<axis>``, ``<limit>``, ``<mimic>``); meshes,
visuals, collisions, transmissions and ``package://`` paths are never opened.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from symbolic import Body, KinematicTree, ParameterError, UrdfModel
from symbolic.rigid_body import STANDARD_GRAVITY, merged_bodies

from .input_file import read_input_file

__all__ = ["read_urdf", "urdf_model", "SUPPORTED_JOINTS"]

#: The URDF joint types the rigid-body model takes (floating and planar joints are not).
SUPPORTED_JOINTS = ("fixed", "revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class _Joint:
    """A ``<joint>`` element as read, before its type is checked."""

    name: str
    type: str
    parent: str
    child: str
    element: ET.Element


def _numbers(where: str, text: str | None, count: int, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        values = tuple(float(t) for t in text.split())
    except ValueError:
        raise ParameterError(f"{where}: expected {count} numbers, got {text!r}") from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ParameterError(f"{where}: expected {count} finite numbers, got {text!r}")
    return values


def _number(where: str, element: ET.Element, attr: str, default: float | None) -> float:
    text = element.get(attr)
    if text is None:
        if default is None:
            raise ParameterError(f"{where}: <{element.tag}> has no {attr}")
        return default
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"{where}: <{element.tag} {attr}={text!r}> is not a number") from None
    if math.isnan(value):
        raise ParameterError(f"{where}: <{element.tag} {attr}> is nan")
    return value


def _origin(where: str, element: ET.Element) -> tuple[tuple[float, ...], tuple[float, ...]]:
    origin = element.find("origin")
    if origin is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return (_numbers(f"{where} <origin xyz>", origin.get("xyz"), 3, (0.0, 0.0, 0.0)),
            _numbers(f"{where} <origin rpy>", origin.get("rpy"), 3, (0.0, 0.0, 0.0)))


def _inertial(where: str, link: ET.Element) -> dict:
    """mass, com, inertial_rpy and inertia of a ``<link>`` (zeros when it has no ``<inertial>``)."""
    inertial = link.find("inertial")
    if inertial is None:
        return {}
    com, rpy = _origin(f"{where} <inertial>", inertial)
    mass = inertial.find("mass")
    if mass is None:
        raise ParameterError(f"{where}: <inertial> has no <mass>")
    inertia = inertial.find("inertia")
    if inertia is None:
        raise ParameterError(f"{where}: <inertial> has no <inertia>")
    m = _number(where, mass, "value", None)
    if not (math.isfinite(m) and m >= 0):
        raise ParameterError(f"{where}: <mass value=\"{m}\"> must be a finite number >= 0")
    six = tuple(_number(where, inertia, k, None) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    return {"mass": m, "com": com, "inertial_rpy": rpy, "inertia": six}


#: A URDF file is at most this large [bytes], checked before it is read: the largest of
#: example-robot-data's 70 files is about 1 MB (meshes are separate files, never read).
MAX_URDF_BYTES = 32 << 20
#: Links of a URDF at most: reading costs about 130 us per link (1e5 fixed links took 13 s);
#: a humanoid with its hands has a few hundred.
MAX_URDF_LINKS = 10_000


def _parse(path: Path) -> tuple[str, dict[str, ET.Element], list[_Joint]]:
    if not path.exists() and not path.is_symlink():
        raise ParameterError(f"{path}: no such URDF file")
    raw = read_input_file(path, what="a URDF file", max_bytes=MAX_URDF_BYTES)
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise ParameterError(f"{path}: not a URDF file, the XML does not parse ({exc})") from None
    if root.tag != "robot":
        raise ParameterError(f"{path}: not a URDF file (its root element is <{root.tag}>, not <robot>)")
    count = sum(1 for _ in root.iterfind("link"))
    if count > MAX_URDF_LINKS:
        raise ParameterError(f"{path}: {count:,} links, at most {MAX_URDF_LINKS:,} are read")
    links: dict[str, ET.Element] = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ParameterError(f"{path}: a <link> has no name")
        if name in links:
            raise ParameterError(f"{path}: link '{name}' is defined twice")
        links[name] = link
    joints: list[_Joint] = []
    seen: set[str] = set()
    for joint in root.findall("joint"):          # direct children only: a <transmission>'s <joint> is no joint
        name = joint.get("name")
        if not name:
            raise ParameterError(f"{path}: a <joint> has no name")
        if name in seen:
            raise ParameterError(f"{path}: joint '{name}' is defined twice")
        seen.add(name)
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise ParameterError(f"{path}: joint '{name}' lacks <parent link> or <child link>")
        for end in (parent.get("link"), child.get("link")):
            if end not in links:
                raise ParameterError(f"{path}: joint '{name}' names link '{end}', which is not in the file")
        joints.append(_Joint(name, joint.get("type", ""), parent.get("link"), child.get("link"), joint))
    return root.get("name") or path.stem, links, joints


def _tree_order(path: Path, links: dict[str, ET.Element], joints: list[_Joint]) -> tuple[str, list[_Joint]]:
    """The root link and the joints parents first (depth first, in the file's order), or a
    closed chain named."""
    parent_joint: dict[str, _Joint] = {}
    for j in joints:
        if j.child in parent_joint:
            raise ParameterError(f"{path}: closed chain: link '{j.child}' is the child of joints "
                                 f"'{parent_joint[j.child].name}' and '{j.name}'")
        parent_joint[j.child] = j
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        if not roots:
            raise ParameterError(f"{path}: closed chain: every link has a parent joint, so there is no root link")
        raise ParameterError(f"{path}: the links form {len(roots)} separate trees (roots: {', '.join(roots)})")
    children: dict[str, list[_Joint]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j)
    order: list[_Joint] = []
    _depth_first(roots[0], children, order)
    if len(order) != len(joints):
        lost = sorted(set(parent_joint) - {j.child for j in order})
        raise ParameterError(f"{path}: closed chain: link '{lost[0]}' is on a loop of joints that no root reaches")
    return roots[0], order


def _depth_first(link: str, children: dict[str, list[_Joint]], out: list[_Joint]) -> None:
    stack = [iter(children.get(link, []))]
    while stack:
        j = next(stack[-1], None)
        if j is None:
            stack.pop()
            continue
        out.append(j)
        stack.append(iter(children.get(j.child, [])))


def _body(path: Path, j: _Joint, parent: int, links: dict[str, ET.Element], joint_names: set[str]) -> Body:
    where = f"{path}: joint '{j.name}'"
    if j.type not in SUPPORTED_JOINTS:
        raise ParameterError(f"{where}: type '{j.type}' is not supported (supported: {', '.join(SUPPORTED_JOINTS)})")
    xyz, rpy = _origin(where, j.element)
    fields: dict = {"origin_xyz": xyz, "origin_rpy": rpy}
    axis = j.element.find("axis")
    if axis is not None:
        fields["axis"] = _numbers(f"{where} <axis xyz>", axis.get("xyz"), 3, (1.0, 0.0, 0.0))
    limit = j.element.find("limit")
    if j.type in ("revolute", "prismatic"):
        if limit is None:
            raise ParameterError(f"{where}: a {j.type} joint needs a <limit>")
        fields["lower"] = _number(where, limit, "lower", 0.0)
        fields["upper"] = _number(where, limit, "upper", 0.0)
    if limit is not None and j.type != "fixed":
        fields["velocity"] = _number(where, limit, "velocity", math.inf)
        fields["effort"] = _number(where, limit, "effort", math.inf)
    mimic = j.element.find("mimic")
    if mimic is not None:
        target = mimic.get("joint")
        if target not in joint_names:
            raise ParameterError(f"{where}: <mimic joint={target!r}> names no joint of the file")
        fields["mimic"] = target
    fields.update(_inertial(f"{path}: link '{j.child}'", links[j.child]))
    try:
        return Body(name=j.child, joint=j.name, joint_type=j.type, parent=parent, **fields)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None


def read_urdf(path: str | Path, joints: Sequence[str] | None = None, *, base_link: str | None = None,
              tip_link: str | None = None) -> KinematicTree:
    """The kinematic tree of a URDF file, checked for the active ``joints``.

    Parameters
    ----------
    path : the URDF file.
    joints : the active joints in the order of q (the others are locked at 0), checked against
        the file: each must be a movable joint between ``base_link`` and ``tip_link``, no mimic
        joint, and each moving link must have a mass.  None: no check of joints.
    base_link : the link fixed to the world (default the file's root link); links not below it
        are left out.
    tip_link : with it, only the chain of links from ``base_link`` to ``tip_link`` is kept.

    Returns
    -------
    KinematicTree
        The links below ``base_link`` (or on the chain to ``tip_link``), parents first.

    Raises
    ------
    ParameterError
        One line naming the file and the link or joint (see the module's docstring).
    """
    path = Path(path)
    name, links, raw = _parse(path)
    root, order = _tree_order(path, links, raw)
    # the whole tree's topology first (without checking each joint), so that the sub-chain is
    # chosen before a joint type or an inertial off that chain can fail the file
    index = {root: -1}
    for k, j in enumerate(order):
        index[j.child] = k
    for link, what in ((base_link, "base_link"), (tip_link, "tip_link")):
        if link is not None and link not in index:
            raise ParameterError(f"{path}: {what} '{link}' is not a link of the file")
    keep = _kept(path, order, index, root, base_link, tip_link)
    joint_names = {j.name for j in raw}
    new_index = {base_link or root: -1}
    bodies = []
    for j in order:
        if j.name not in keep:
            continue
        bodies.append(_body(path, j, new_index[j.parent], links, joint_names))
        new_index[j.child] = len(bodies) - 1
    try:
        tree = KinematicTree(name=name, root=base_link or root, bodies=tuple(bodies))
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None
    if joints is not None:
        for j in joints:
            if j in joint_names and j not in keep:
                raise ParameterError(f"{path}: joint '{j}' is not on the chain from base_link "
                                     f"'{base_link or root}'" + (f" to tip_link '{tip_link}'" if tip_link else ""))
            if j not in joint_names:
                movable = [b.joint for b in tree.bodies if b.joint_type != "fixed"]
                raise ParameterError(f"{path}: joint '{j}' is not in the file (its movable joints: "
                                     f"{', '.join(movable) or 'none'})")
        try:
            merged_bodies(tree, tuple(joints))
        except ParameterError as exc:
            raise ParameterError(f"{path}: {exc}") from None
    return tree


def _kept(path: Path, order: list[_Joint], index: dict[str, int], root: str, base_link: str | None,
          tip_link: str | None) -> set[str]:
    """The joints below ``base_link``, or on its chain to ``tip_link``."""
    base = base_link or root
    below = {base}
    keep = set()
    for j in order:
        if j.parent in below:
            below.add(j.child)
            keep.add(j.name)
    if tip_link is None:
        return keep
    if tip_link not in below or tip_link == base:
        raise ParameterError(f"{path}: tip_link '{tip_link}' is not below base_link '{base}'")
    by_child = {j.child: j for j in order}
    chain = set()
    link = tip_link
    while link != base:
        chain.add(by_child[link].name)
        link = by_child[link].parent
    return chain


def urdf_model(path: str | Path, joints: Sequence[str] | None = None, *, base_link: str | None = None,
               tip_link: str | None = None, gravity=STANDARD_GRAVITY, mass_factors=None,
               inertia_factors=None) -> UrdfModel:
    """The rigid-body model (1) of a URDF file: :func:`read_urdf` then :class:`symbolic.UrdfModel`.

    ``joints`` default to every movable joint of the chosen tree, parents first; ``gravity``,
    ``mass_factors`` and ``inertia_factors`` are those of :class:`~symbolic.UrdfModel`.
    Raises ParameterError naming the file and the link or joint.
    """
    tree = read_urdf(path, joints, base_link=base_link, tip_link=tip_link)
    active = tuple(tree.movable_joints if joints is None else joints)
    try:
        return UrdfModel(tree, active, gravity=gravity, mass_factors=mass_factors, inertia_factors=inertia_factors)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None
