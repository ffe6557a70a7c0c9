"""Reading URDF files (fjrm_cg/io/urdf.py): the tree record, the chosen sub-chain, and one line
naming the file and the link or joint for each kind of bad input."""

from __future__ import annotations

import importlib.metadata
import json
from pathlib import Path

import pytest

from fjrm_cg.io.urdf import read_urdf, urdf_model
from symbolic import ParameterError

PANDA = Path(importlib.metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"))

_INERTIAL = ('<inertial><origin xyz="0 0 0.1"/><mass value="1"/>'
             '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')


def _link(name: str, inertial: str = _INERTIAL) -> str:
    return f'<link name="{name}">{inertial}</link>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    limit = '<limit lower="-1" upper="1" effort="10" velocity="2"/>' if kind in ("revolute", "prismatic") else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/>{limit}{extra}</joint>')


def _robot(*parts: str) -> str:
    return '<?xml version="1.0"?>\n<robot name="arm">' + "".join(parts) + "</robot>"


#: A two-joint arm with a fixed tool: base -j1-> l1 -j2-> l2 -tool_joint-> tool.
ARM = (_link("base"), _link("l1"), _link("l2"), _link("tool"), _joint("j1", "base", "l1"),
       _joint("j2", "l1", "l2"), _joint("tool_joint", "l2", "tool", "fixed"))


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return path


def test_a_good_file_reads_into_the_tree(tmp_path):
    tree = read_urdf(_write(tmp_path, _robot(*ARM)), ["j1", "j2"])
    assert tree.root == "base" and [b.name for b in tree.bodies] == ["l1", "l2", "tool"]
    assert tree.movable_joints == ("j1", "j2")
    assert tree.bodies[0].origin_xyz == (0.0, 0.0, 0.2) and tree.bodies[0].upper == 1.0
    model = urdf_model(tmp_path / "robot.urdf")
    assert model.masses == (1.0, 2.0)          # the fixed tool merged into l2


def test_base_and_tip_choose_the_sub_chain():
    tree = read_urdf(PANDA, ["panda_joint3", "panda_joint4"], base_link="panda_link2", tip_link="panda_link4")
    assert tree.root == "panda_link2" and [b.name for b in tree.bodies] == ["panda_link3", "panda_link4"]
    whole = read_urdf(PANDA)
    assert len(whole.bodies) == 12 and whole.bodies[-1].mimic == "panda_finger_joint1"


# (file text, active joints, read_urdf keywords, the words the one line must hold besides the file)
BAD = {
    "does not parse": ("<robot><link name='a'>", None, {}, ["does not parse"]),
    "not a robot": ("<sdf/>", None, {}, ["not a URDF file", "<sdf>"]),
    "unknown joint": (_robot(*ARM), ["j1", "j7"], {}, ["joint 'j7' is not in the file"]),
    "fixed joint listed": (_robot(*ARM), ["tool_joint"], {}, ["joint 'tool_joint' is a fixed joint"]),
    "closed chain": (_robot(*ARM, _joint("j3", "l1", "l2")), None, {},
                     ["closed chain", "link 'l2'", "'j2'", "'j3'"]),
    "loop without a root": (_robot(_link("a"), _link("b"), _joint("ab", "a", "b"), _joint("ba", "b", "a")), None,
                            {}, ["closed chain", "no root link"]),
    "mimic joint": (_robot(*ARM[:-1], _joint("j3", "l2", "tool", extra='<mimic joint="j2"/>')), ["j1", "j2"], {},
                    ["joint 'j3' mimics joint 'j2'"]),
    "zero mass": (_robot(_link("base"), _link("l1", _INERTIAL.replace('value="1"', 'value="0"')),
                         _joint("j1", "base", "l1")), ["j1"], {}, ["link 'l1'", "joint 'j1'", "zero mass"]),
    "no inertial": (_robot(_link("base"), _link("l1", ""), _joint("j1", "base", "l1")), ["j1"], {},
                    ["link 'l1'", "no <inertial>"]),
    "floating joint": (_robot(*ARM, _link("free"), _joint("float", "l2", "free", "floating")), None, {},
                       ["joint 'float'", "type 'floating' is not supported"]),
    "planar joint": (_robot(*ARM, _link("p"), _joint("slide", "l1", "p", "planar")), None, {},
                     ["joint 'slide'", "type 'planar' is not supported"]),
    "bad number": (_robot(*ARM).replace('xyz="0 0 0.2"', 'xyz="0 zero 0.2"', 1), None, {},
                   ["joint 'j1' <origin xyz>", "'0 zero 0.2'"]),
    "revolute without limit": (_robot(_link("base"), _link("l1"), _joint("j1", "base", "l1").replace(
        '<limit lower="-1" upper="1" effort="10" velocity="2"/>', "")), None, {}, ["joint 'j1'", "needs a <limit>"]),
    "unknown link in a joint": (_robot(_link("base"), _joint("j1", "base", "ghost")), None, {},
                                ["joint 'j1'", "link 'ghost'"]),
    "unknown base_link": (_robot(*ARM), None, {"base_link": "nowhere"}, ["base_link 'nowhere'"]),
    "tip not below base": (_robot(*ARM), None, {"base_link": "l2", "tip_link": "l1"}, ["tip_link 'l1'"]),
    "joint off the chain": (_robot(*ARM), ["j1", "j2"], {"tip_link": "l1"}, ["joint 'j2' is not on the chain"]),
    # issue 32 item 5: an inertia no body has (the run then failed with exit 3, blaming the gains)
    "inertia not positive semidefinite": (_robot(_link("base"), _link("l1", _INERTIAL.replace('ixy="0"', 'ixy="0.02"')),
                                                 _joint("j1", "base", "l1")), ["j1"], {},
                                          ["link 'l1'", "not positive semidefinite", "-0.01"]),
    "inertia breaks the triangle inequality": (
        _robot(_link("base"), _link("l1", _INERTIAL.replace('izz="0.01"', 'izz="0.05"')), _joint("j1", "base", "l1")),
        ["j1"], {}, ["link 'l1'", "triangle inequality", "0.01 + 0.01 < 0.05"]),
    "missing inertia": (_robot(_link("base"), _link("l1", '<inertial><mass value="1"/></inertial>'),
                               _joint("j1", "base", "l1")), None, {}, ["link 'l1'", "no <inertia>"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_line_naming_the_file_and_the_element(case, tmp_path):
    text, joints, kw, words = BAD[case]
    path = _write(tmp_path, text)
    with pytest.raises(ParameterError) as err:
        read_urdf(path, joints, **kw)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    for word in words:
        assert word in message, (word, message)


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(ParameterError, match=f"^{tmp_path / 'none.urdf'}: no such URDF file$"):
        read_urdf(tmp_path / "none.urdf")


def test_an_unsupported_joint_off_the_chosen_chain_does_not_fail_the_file(tmp_path):
    path = _write(tmp_path, _robot(*ARM, _link("free"), _joint("float", "l1", "free", "floating")))
    tree = read_urdf(path, ["j1", "j2"], tip_link="tool")
    assert [b.joint for b in tree.bodies] == ["j1", "j2", "tool_joint"]


def test_the_panda_with_its_mimic_finger_is_refused_when_the_fingers_move():
    arm = [f"panda_joint{k}" for k in range(1, 8)]
    assert urdf_model(PANDA, arm).n == 7         # the fingers locked at 0: the mimic plays no part
    with pytest.raises(ParameterError, match="joint 'panda_finger_joint2' mimics joint 'panda_finger_joint1'"):
        urdf_model(PANDA, arm + ["panda_finger_joint1"])


def test_transmissions_are_not_joints():
    """A <transmission>'s <joint> elements (the UR5 file has six) are not read as joints."""
    ur5 = PANDA.parents[2] / "ur_description/urdf/ur5_robot.urdf"
    assert len(read_urdf(ur5).movable_joints) == 6


def test_inertias_within_rounding_of_the_physical_limits_are_read(tmp_path):
    """A point mass, a thin rod along the x = y diagonal whose zero moment the printed products
    of inertia make -1e-10, and a flat plate with Ixx + Iyy = Izz to six printed digits are
    bodies (symbolic.rigid_body.INERTIA_RTOL)."""
    for inertia in ('ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"',
                    'ixx="0.005" ixy="0.0050000001" ixz="0" iyy="0.005" iyz="0" izz="0.01"',
                    'ixx="0.004" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.0100001"'):
        text = _robot(_link("base"), _link("l1", f'<inertial><mass value="1"/><inertia {inertia}/></inertial>'),
                      _joint("j1", "base", "l1"))
        assert read_urdf(_write(tmp_path, text), ["j1"]).bodies[0].mass == 1.0


def test_scenario_check_refuses_a_link_no_body_has(tmp_path, capsys, arm_scenario_text):
    """issue 32 item 5 through the command: exit 2, one line naming the file and the link."""
    from fjrm_cg.cli import EXIT_BAD_INPUT, main
    urdf = _write(tmp_path, _robot(_link("base"), _link("l1"), _link("l2", _INERTIAL.replace('ixy="0"', 'ixy="0.02"')),
                                   _joint("j1", "base", "l1"), _joint("j2", "l1", "l2")))
    scenario = tmp_path / "arm.toml"
    scenario.write_text(arm_scenario_text.format(urdf=urdf.name))
    assert main(["scenario", "--check", str(scenario)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(urdf) in err and "link 'l2'" in err and "positive semidefinite" in err, err


def test_a_50_joint_chain_is_refused_at_the_check_and_the_build_time_shown(tmp_path, capsys, arm_scenario_text):
    """issue 32 item 5: a 50-joint chain passed --check in 34 s, then gcc took 600 s and 1.86 GB:
    now exit 2 naming the count and the cap (symbolic.params.MAX_JOINTS), at once; a valid
    arm's check prints the expected first build and where its torque limits come from."""
    import time

    from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, main
    names = [f"j{k}" for k in range(1, 51)]
    parts = [_link("base")] + [_link(f"l{k}") for k in range(1, 51)]
    parts += [_joint(name, "base" if k == 1 else f"l{k - 1}", f"l{k}") for k, name in enumerate(names, start=1)]
    _write(tmp_path, _robot(*parts))
    scenario = tmp_path / "long.toml"
    scenario.write_text(arm_scenario_text.format(urdf="robot.urdf").replace('joints = ["j1", "j2"]', f"joints = {names!r}")
                        .replace("[100.0, 100.0]", "100.0").replace("[0.1, 0.1]", "0.1"))
    start = time.perf_counter()
    assert main(["scenario", "--check", str(scenario)]) == EXIT_BAD_INPUT
    assert time.perf_counter() - start < 10.0        # it took 34 s; a loose bound: no timing in tests
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "50 joints, at most 20" in err, err
    _write(tmp_path, _robot(*ARM))
    two = tmp_path / "two.toml"
    two.write_text(arm_scenario_text.format(urdf="robot.urdf"))
    assert main(["scenario", "--check", str(two)]) == EXIT_OK
    out = capsys.readouterr().out
    assert "torque limits: 10, 10 N m (the URDF's effort limits" in out and "first build" in out, out


@pytest.mark.parametrize("first, second, words", [
    ("j'1", "j2", "holds \"'\""), ("j*/1", "j2", "holds '*/'"), ("j\u00e91", "j2", "outside printable ASCII"),
    ("j,1", "j2", "holds ','"), ("j 1", "j2", "or a space"), ("arm-1", "arm_1", "C macro suffix ARM_1"),
], ids=["quote", "comment-end", "non-ascii", "comma", "space", "macro-clash"])
def test_joint_names_the_writers_cannot_carry_are_refused_at_the_check(first, second, words, tmp_path, capsys,
                                                                         arm_scenario_text):
    """issue 32 item 6: joint names scenario --check accepted made codegen exit 1 ("code generation
    failed"); now the check refuses them, exit 2, one line naming the joint."""
    from fjrm_cg.cli import EXIT_BAD_INPUT, main
    text = _robot(_link("base"), _link("l1"), _link("l2"), _joint("A", "base", "l1"), _joint("B", "l1", "l2"))
    text = text.replace('name="A"', f'name="{first.replace(chr(39), "&apos;")}"').replace('name="B"', f'name="{second}"')
    _write(tmp_path, text)
    scenario = tmp_path / "arm.toml"
    # JSON strings are TOML basic strings (\u escapes included)
    scenario.write_text(arm_scenario_text.format(urdf="robot.urdf").replace('joints = ["j1", "j2"]',
                                                                           f"joints = {json.dumps([first, second])}"))
    assert main(["scenario", "--check", str(scenario)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "robot.joints[" in err and words in err, err
