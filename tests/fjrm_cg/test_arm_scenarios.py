"""Scenario files of URDF arms: the [robot] section, its [actual], the examples (Panda, UR5,
iiwa14), round trips, and one exit-2 line per kind of bad URDF naming the scenario file, the
URDF and the link or joint."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import re
from pathlib import Path

import pytest

from fjrm_cg.io import scenario_file
from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, main
from fjrm_cg.io.scenario_file import (read_scenario, resolve_urdf, scenario_parameter_table, scenario_summary,
                                   scenario_text)
from symbolic import ArmParams, ParameterError, declarations

REPO = Path(__file__).resolve().parents[2]
ARMS = {"panda": 7, "ur5": 6, "iiwa14": 7}

_INERTIAL = ('<inertial><origin xyz="0 0 0.1"/><mass value="{m}"/>'
             '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')


def _link(name: str, mass: float | None = 1.0) -> str:
    return f'<link name="{name}">{"" if mass is None else _INERTIAL.format(m=mass)}</link>'


def _joint(name: str, parent: str, child: str, extra: str = "") -> str:
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="2"/>'
            f'{extra}</joint>')


def _urdf(*parts: str) -> str:
    return '<?xml version="1.0"?>\n<robot name="arm">' + "".join(parts) + "</robot>"


#: A two-joint arm: base -j1-> l1 -j2-> l2.
GOOD_URDF = _urdf(_link("base"), _link("l1"), _link("l2"), _joint("j1", "base", "l1"), _joint("j2", "l1", "l2"))


def _scenario(urdf: str = "arm.urdf", joints=("j1", "j2"), robot_extra: str = "", actual: str = "mass_factors = 1.1",
              head: str = "") -> str:
    n = len(joints)
    per = lambda v: "[" + ", ".join([v] * n) + "]"  # noqa: E731
    return f"""{head}name = "arm"
[robot]
urdf = {json.dumps(urdf)}
joints = {json.dumps(list(joints))}
stiffness = 1000.0
motor_inertias = 0.1
{robot_extra}
[actual]
{actual}
[reference]
terms = {per("[{ amplitude = 0.1, frequency = 1.0 }]")}
[disturbance]
terms = {per("[]")}
[initial]
q = 0.0
dq = 0.0
qm = 0.0
dqm = 0.0
[gains]
K1 = 20.0
K2 = 50.0
k1 = 35.0
k2 = 20.0
ka = 0.1
b = 10.0
nodes = 11
gamma_C = 0.1
gamma_G = 0.1
eta_C = 1e-4
eta_G = 1e-4
Lambda = 50.0
Ko = 50.0
zeta1 = 2e-3
zeta2 = 2e-3
"""


def _files(tmp_path: Path, urdf: str | None = GOOD_URDF, scenario: str | None = None) -> Path:
    if urdf is not None:
        (tmp_path / "arm.urdf").write_text(urdf)
    path = tmp_path / "arm.toml"
    path.write_text(_scenario() if scenario is None else scenario)
    return path


# ---- the examples -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(ARMS))
def test_arm_examples_read_and_round_trip(name, tmp_path):
    sc = read_scenario(REPO / "examples" / f"{name}.toml")
    assert isinstance(sc.nominal, ArmParams) and sc.n == ARMS[name]
    assert sc.actual.mass_factors == (1.1,) * sc.n and sc.actual.inertia_factors == (1.1,) * sc.n
    (tmp_path / "robots").symlink_to(REPO / "examples" / "robots")       # the iiwa14's relative urdf
    path = tmp_path / "s.toml"
    path.write_text(scenario_text(sc))
    assert read_scenario(path) == sc


def test_check_names_the_joints_and_links(capsys):
    sc = read_scenario(REPO / "examples" / "panda.toml")
    text = scenario_summary(sc)
    assert text.startswith("7 joints of panda (package://example-robot-data/panda_description/urdf/panda.urdf)")
    assert "panda_joint1 -> panda_link1" in text and "panda_joint7 -> panda_link7" in text
    assert "base link panda_link0" in text
    assert main(["scenario", "--check", str(REPO / "examples" / "panda.toml")]) == EXIT_OK
    out = capsys.readouterr()
    assert "valid scenario" in out.out and "warning" not in out.err      # its reference is within the limits
    assert "M_ii at q_d(0): 0.5302, 1.554," in out.out and "Jm: 0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.05 kg m^2" in out.out


def test_check_warns_of_a_reference_outside_the_position_limits(tmp_path, capsys):
    """Valid (exit 0), but a real arm cannot follow q_d there: panda_joint4 is limited to
    [-3.0718, -0.0698] rad, and 0.2 sin t about -0.1 rad rises above it (the start moved along)."""
    text = (REPO / "examples" / "panda.toml").read_text()
    path = tmp_path / "outside.toml"
    path.write_text(text.replace("offsets = [0.0, -0.785, 0.0, -2.356,", "offsets = [0.0, -0.785, 0.0, -0.1,")
                    .replace("0.01, -2.346, 0.01, 1.581", "0.01, -0.09, 0.01, 1.581"))
    (tmp_path / "robots").symlink_to(REPO / "examples" / "robots")
    assert main(["scenario", "--check", str(path)]) == EXIT_OK
    err = capsys.readouterr().err
    assert "warning" in err and "joint 4 (panda_joint4)'s position limits [-3.0718, -0.0698] rad" in err, err
    assert "joint 1 " not in err and err.count("\n") == 1, err


def test_package_paths_resolve_in_the_installed_wheel():
    path = resolve_urdf("package://example-robot-data/ur_description/urdf/ur5_robot.urdf", Path("."))
    assert path.is_file() and path.as_posix().endswith("share/example-robot-data/robots/ur_description/urdf/"
                                                       "ur5_robot.urdf")
    with pytest.raises(ParameterError, match="ships no robots/nope.urdf"):
        resolve_urdf("package://example-robot-data/nope.urdf", Path("."))
    with pytest.raises(ParameterError, match="package:// paths name a file of example-robot-data"):
        resolve_urdf("package://other/x.urdf", Path("."))


def test_a_missing_package_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)
    monkeypatch.setattr(scenario_file.importlib.metadata, "distribution", missing)
    path = _files(tmp_path, None, _scenario("package://example-robot-data/panda_description/urdf/panda.urdf"))
    assert main(["scenario", "--check", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "pip install example-robot-data" in err, err


def test_the_parameter_table_lists_the_robot_keys():
    table = scenario_parameter_table()
    robot = {row.split("`")[1] for row in table.splitlines() if row.startswith("| [robot] (a URDF arm")}
    assert robot == {name for name, _ in declarations(ArmParams)} - {"tree"}
    assert "| [actual] with [robot] | `mass_factors` |" in table
    assert "| [actual] with [robot] | `stiffness` |" not in table


# ---- [robot] and [actual] ------------------------------------------------------------------------

def test_a_small_arm_reads_with_its_defaults(tmp_path):
    sc = read_scenario(_files(tmp_path))
    arm = sc.nominal
    assert arm.urdf == "arm.urdf" and arm.joints == ("j1", "j2") and arm.gravity == (0.0, 0.0, -9.81)
    assert arm.friction == (0.0, 0.0) and arm.mass_factors == (1.0, 1.0)
    assert sc.actual.mass_factors == (1.1, 1.1) and sc.actual.inertia_factors == (1.0, 1.0)
    assert sc.actual.tree == arm.tree and sc.actual.stiffness == arm.stiffness


def test_limit_overrides_replace_the_urdfs(tmp_path):
    sc = read_scenario(_files(tmp_path, scenario=_scenario(robot_extra="position_upper = [0.5, 0.8]\n"
                                                                       "effort_limit = 5.0")))
    limits = sc.nominal.links().limits
    assert limits.upper == (0.5, 0.8) and limits.lower == (-1.0, -1.0) and limits.effort == (5.0, 5.0)
    assert sc.actual.links().limits == limits
    path = tmp_path / "again.toml"
    path.write_text(scenario_text(sc))
    assert read_scenario(path) == sc and "position_upper = [0.5, 0.8]" in path.read_text()
    assert "\nposition_lower =" not in path.read_text()      # left to the URDF's: a comment only


def test_another_urdf_for_the_actual_plant(tmp_path):
    (tmp_path / "heavier.urdf").write_text(GOOD_URDF.replace('value="1.0"', 'value="1.5"'))
    sc = read_scenario(_files(tmp_path, scenario=_scenario(actual='urdf = "heavier.urdf"')))
    assert sc.actual.urdf == "heavier.urdf" and sc.actual.links().masses == (1.5, 1.5)
    assert sc.nominal.links().masses == (1.0, 1.0)
    path = tmp_path / "again.toml"
    path.write_text(scenario_text(sc))
    assert read_scenario(path) == sc


def test_an_actual_the_file_cannot_hold_is_refused(tmp_path):
    sc = read_scenario(_files(tmp_path))
    odd = dataclasses.replace(sc, actual=dataclasses.replace(sc.actual, stiffness=(1.0, 1.0)))
    with pytest.raises(ValueError, match="holds only urdf, mass_factors, inertia_factors"):
        scenario_text(odd)


# ---- bad input: one line, exit 2, naming the scenario file, the URDF and the link or joint ---------

BAD_URDFS = {
    "does not parse": (GOOD_URDF[:-12], "the XML does not parse", None),
    "not a robot": ('<?xml version="1.0"?><model/>', "its root element is <model>", None),
    "joint not in it": (GOOD_URDF.replace('"j2"', '"elbow"'), "joint 'j2' is not in the file", "j2"),
    "closed chain": (GOOD_URDF.replace("</robot>", _joint("j3", "base", "l2") + "</robot>"),
                     "closed chain: link 'l2' is the child of joints 'j2' and 'j3'", "l2"),
    "mimic joint": (GOOD_URDF.replace('velocity="2"/></joint></robot>',
                                      'velocity="2"/><mimic joint="j1"/></joint></robot>'), "mimic", "j2"),
    "zero mass": (_urdf(_link("base"), _link("l1"), _link("l2", 0.0), _joint("j1", "base", "l1"),
                        _joint("j2", "l1", "l2")), "mass", "l2"),
    "no inertial": (_urdf(_link("base"), _link("l1", None), _link("l2"), _joint("j1", "base", "l1"),
                          _joint("j2", "l1", "l2")), "mass", "l1"),
    "missing file": (None, "no such URDF file", None),
}


@pytest.mark.parametrize("command", ["check", "simulate"])
@pytest.mark.parametrize("case", list(BAD_URDFS))
def test_bad_urdf_is_one_line_exit_2(case, command, tmp_path, capsys):
    urdf, expected, name = BAD_URDFS[case]
    path = _files(tmp_path, urdf)
    argv = (["scenario", "--check", str(path)] if command == "check"
            else ["simulate", "--scenario", str(path), "--out", str(tmp_path / "o"), "--no-figures"])
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert str(path) in err and str(tmp_path / "arm.urdf") in err and expected in err, err
    assert name is None or f"'{name}'" in err, err
    assert not (tmp_path / "o").exists()


BAD_TABLES = {
    "unknown robot key": (_scenario(robot_extra="stiffnes = 1.0"), "robot: unknown key(s) stiffnes; allowed: urdf"),
    "tree is no key": (_scenario(robot_extra="tree = 1.0"), "robot: unknown key(s) tree"),
    "missing urdf": (_scenario().replace('urdf = "arm.urdf"\n', ""), "robot: missing key(s) urdf"),
    "missing stiffness": (_scenario().replace("stiffness = 1000.0\n", ""), "robot: missing key(s) stiffness"),
    "wrong length": (_scenario().replace("stiffness = 1000.0", "stiffness = [1.0, 2.0, 3.0]"),
                     "robot.stiffness: expected a list of 2 numbers, one per joint, > 0 (or one number for all), "
                     "got a list of 3"),
    "string for a number": (_scenario().replace("motor_inertias = 0.1", 'motor_inertias = "0.1"'),
                            "robot.motor_inertias: expected a list of 2 numbers"),
    "gravity of 2": (_scenario(robot_extra="gravity = [0.0, -9.81]"), "robot.gravity: expected 3 numbers"),
    "joint twice": (_scenario(joints=("j1", "j1")), "robot.joints: 'j1' is listed twice"),
    "no joints": (_scenario(joints=()), "robot.joints: name at least one"),
    "base_link not a link": (_scenario(robot_extra='base_link = "nope"'), "base_link 'nope' is not a link"),
    "override below lower": (_scenario(robot_extra="position_upper = -2.0"), "robot.position_upper: joint 1 'j1'"),
    "unknown actual key": (_scenario(actual="masses = 1.1"), "actual: unknown key(s) masses; allowed in the [actual] "
                                                             "of a [robot] scenario: urdf, mass_factors"),
    "actual factor out of range": (_scenario(actual="inertia_factors = -1.0"),
                                   "actual.inertia_factors[0] (joint 1) = -1.0: must be > 0"),
    "robot and nominal": (_scenario() + "[nominal]\nlengths = [1.0]\n", "robot, nominal: a scenario has one of them"),
    "no actual": (re.sub(r"\[actual\]\n.*\n", "", _scenario()), "missing key(s) actual"),
    "unknown top-level key": (_scenario(head="horizon = 3.0\n"), "unknown key(s) horizon; allowed: name"),
    "gains wrong length": (_scenario().replace("K1 = 20.0", "K1 = [1.0]"), "gains.K1: expected a list of 2 numbers"),
    "robot not a table": (re.sub(r"\[robot\]\n(.*\n)*?(?=\[actual\])", "", _scenario(head="robot = 1\n")),
                          "robot: expected a table"),
}


@pytest.mark.parametrize("case", list(BAD_TABLES))
def test_bad_robot_or_actual_is_one_line_exit_2(case, tmp_path, capsys):
    text, expected = BAD_TABLES[case]
    path = _files(tmp_path, scenario=text)
    assert main(["scenario", "--check", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"{path}: " in err and expected in err, err


# ---- the examples track (a compile and a 10 s run each) ------------------------------------------

@pytest.mark.slow
def test_the_panda_example_tracks(tmp_path, cache_dir):
    out = tmp_path / "panda"
    assert main(["simulate", "--scenario", str(REPO / "examples" / "panda.toml"), "--out", str(out),
                 "--no-figures", "--cache", str(cache_dir)]) == EXIT_OK
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["constraint_held"] and metrics["links"] == 7
    assert max(metrics["tail_max_abs_e"]) < 5e-5, metrics["tail_max_abs_e"]     # measured 2.1e-5 rad


@pytest.mark.slow
def test_the_xarm7_example_tracks_within_its_limits(tmp_path, cache_dir):
    """issue 30: the new user's xArm7 with the gains `tune --sampled` chose for it (examples/xarm7.toml),
    in the continuous loop and in the sampled-data loop the generated C runs (the first tune's
    continuous gains broke the constraint there at 0.593 s, which `fjrm-cg mujoco` showed):
    the constraint held, tail max |e| <= 1e-4 rad, no time at the limit in the tail, the applied
    torque within the URDF's limits (it meets them only in the first 20 ms: the start's 0.01 rad
    and 0.2 rad/s off the reference)."""
    for loop in ([], ["--sampled"]):        # the continuous loop, and the C controller's at Ts = 1e-4 s
        out = tmp_path / ("xarm7" + "".join(loop))
        assert main(["simulate", "--scenario", str(REPO / "examples" / "xarm7.toml"), "--out", str(out),
                     "--no-figures", "--cache", str(cache_dir), *loop]) == EXIT_OK, loop
        m = json.loads((out / "metrics.json").read_text())
        assert m["status"] == "ok" and m["constraint_held"] and m["links"] == 7
        assert max(m["tail_max_abs_e"]) <= 1e-5, m["tail_max_abs_e"]       # measured 1.8e-7 to 4.4e-7 rad
        assert max(m["tail_saturated_s"]) == 0 and max(m["saturated_s"]) < 0.05, m["saturated_s"]
        limits = (50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0)
        assert all(t <= lim for t, lim in zip(m["max_abs_tau"], limits)), m["max_abs_tau"]


@pytest.mark.slow
def test_the_xarm7_start_was_unstable_at_its_last_joints_resonance():
    """The cause of the xArm7's divergence (docs/robot.md "Where the torque goes"): with filters
    set by the motor side (zeta = 0.1 / max sqrt(K/Jm), the tuner's earlier start) the closed loop
    linearised on the reference has an unstable pair at joint 7's two-mass resonance
    sqrt(K (1/Jm + 1/M_77)) = 3.8e3 rad/s, with no torque limit in it; with the start of
    fjrm_cg.studies.tune.start_gains (a tenth of that resonance's period) every fast pole is stable, with
    the first tune's k1, k2, Lambda and Ko (with the paper's, not yet); the
    slowest (0.014 1/s at 2.9 rad/s, the actual links' 10% excess against the model) is left
    to the tuner, whose gains track (the test above)."""
    import numpy as np

    from fjrm_cg.controllers import build_controller
    from fjrm_cg.studies.tune import start_gains
    from symbolic.state_feedback import resonances
    from verification.linear import linearised_closed_loop
    from symbolic import InitialState
    from symbolic.signals import build_reference_jet
    # the start's other gains (k1, k2, Lambda, Ko) as the first, continuous-loop tune chose them
    # (examples/xarm7.toml until its sampled tune): with the paper's the resonance pair of the new
    # start is still unstable (Re +29 1/s, measured), and the search moves away from it
    sc = read_scenario(REPO / "examples" / "xarm7.toml")
    sc = dataclasses.replace(sc, gains=dataclasses.replace(
        sc.gains, k1=131.6571016159614, k2=6.192620109137618, Lambda=(49.1522732104335,) * sc.n,
        Ko=(475.21196968252946,) * sc.n))
    # on the reference, the springs wound as the task needs (the feedforward's qm_d), no limit
    jet = [np.asarray(v, dtype=float).ravel() for v in build_reference_jet(sc.reference)(0.0)]
    on_ref = np.concatenate([jet[0], jet[1], jet[0], jet[1]])
    sig = dict(zip(*(lambda f: (f.name_out(), f(0.0, on_ref, np.zeros(sc.n))))(build_controller("fsf", sc).signals)))
    sc = dataclasses.replace(sc, actuators=dataclasses.replace(sc.actuators, torque_limit=None), initial=InitialState(
        q=tuple(jet[0]), dq=tuple(jet[1]), qm=tuple(np.asarray(sig["qmd"]).ravel()), dqm=tuple(np.asarray(sig["dqmd"]).ravel())))
    omega = resonances(sc.nominal, sc.initial.q)
    assert 3.5e3 < omega[6] == max(omega) and omega[6] > 15 * (sc.nominal.stiffness[6] / sc.nominal.motor_inertias[6]) ** 0.5
    new = start_gains(sc)
    old_zeta = 0.1 / max((k / j) ** 0.5 for k, j in zip(sc.nominal.stiffness, sc.nominal.motor_inertias))
    old = dataclasses.replace(new, zeta1=old_zeta, zeta2=old_zeta)
    worst = {}
    for label, gains in (("old", old), ("new", new)):
        s = dataclasses.replace(sc, gains=gains)
        c = build_controller("dnismco", s)
        y0 = np.array(s.initial.vector)
        x0 = np.concatenate([y0, np.asarray(c.init(0.0, y0)).ravel()])
        ((point, _),) = linearised_closed_loop(s, c, np.array([0.0]), x0[None, :])
        fast = [p for p in point.poles if abs(p) > 100.0]
        worst[label] = (max(fast, key=lambda p: p.real), max(point.poles, key=lambda p: p.real))
    assert worst["old"][0].real > 10 and abs(abs(worst["old"][0].imag) - omega[6]) < 0.1 * omega[6], worst
    assert worst["new"][0].real < 0 and worst["new"][1].real < 0.1, worst
