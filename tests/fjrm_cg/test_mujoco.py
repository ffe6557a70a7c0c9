"""The arm in MuJoCo (issue 34, docs/mujoco.md): the model of the actual plant against the
project's, the generated C controller on it against the project's sampled-data loop, and the
check failing on a wrong joint order, a wrong K and a missing rotor."""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from pathlib import Path

import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, main
from fjrm_cg.controllers import build_controller
from fjrm_cg.io.scenario_file import read_scenario
from fjrm_cg.run.mujoco_model import MUJOCO_EXTRA, mujoco_model
from fjrm_cg.studies.cmodule import SHIPPED_REFERENCE
from fjrm_cg.studies.mujoco_study import TRAJECTORY_RAD, agreement_checks, arm_urdf_text, model_checks, rows_result, run_loops

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: The two arms of issue 34 item 5: the Section 4 chain (MJCF bodies) and the Panda (MuJoCo's URDF importer).
ARMS = ("section4.toml", "panda.toml")


@pytest.fixture(scope="session")
def mujoco_arms():
    """(scenario, its MuJoCo model) of each arm, built once."""
    pytest.importorskip("mujoco", reason=f"the mujoco extra is not installed: {MUJOCO_EXTRA}")
    out = {}
    for name in ARMS:
        scenario = read_scenario(EXAMPLES / name)
        out[name] = (scenario, mujoco_model(scenario, arm_urdf_text(scenario, EXAMPLES)))
    return out


@pytest.mark.parametrize("arm", ARMS)
def test_the_model_is_the_projects_plant(mujoco_arms, arm):
    scenario, model = mujoco_arms[arm]
    checks = model_checks(scenario, model)
    assert len(checks) == 4 and all(c.passed for c in checks), [c for c in checks if not c.passed]


def test_the_panda_model_names_what_the_importer_changed(mujoco_arms):
    _, model = mujoco_arms["panda.toml"]
    text = "\n".join(model.undone)
    for change in ("joint damping", "position limits", "effort limits", "mimic equality", "panda_finger_joint1"):
        assert change in text, model.undone
    assert mujoco_arms["section4.toml"][1].undone == ()


def _swapped(model):
    links = list(model.links)
    links[0], links[1] = links[1], links[0]
    return dataclasses.replace(model, links=tuple(links))


def _wrong_k(model):
    first = re.search(r'stiffness="([^"]+)"', model.xml)
    return dataclasses.replace(model, xml=model.xml.replace(first.group(0), f'stiffness="{float(first.group(1)) * 1.01!r}"', 1))


def _no_rotor(model):
    body = re.search(r'    <body name="[^"]*_rotor".*?</body>\n', model.xml, flags=re.S)
    return dataclasses.replace(model, xml=model.xml.replace(body.group(0), "", 1))


@pytest.mark.parametrize("arm", ARMS)
@pytest.mark.parametrize("break_it, fails", [(_swapped, "M(q)"), (_wrong_k, "spring forces"),
                                             (_no_rotor, "rotor")], ids=["joint order", "K", "rotor"])
def test_a_broken_model_fails_its_check(mujoco_arms, arm, break_it, fails):
    scenario, model = mujoco_arms[arm]
    failed = [c for c in model_checks(scenario, break_it(model)) if not c.passed]
    assert failed and any(fails in c.name for c in failed), [c.name for c in failed]


@pytest.mark.slow
@pytest.mark.parametrize("arm", ARMS)
def test_mujoco_agrees_with_the_sampled_data_loop(mujoco_arms, arm, tmp_path, capsys):
    """issue 34 item 2 on a 2 s run: the trajectory within 1e-9 rad, the tails within 1e-6,
    simulate's files written."""
    out = tmp_path / "run"
    assert main(["mujoco", "--scenario", str(EXAMPLES / arm), "--T", "2", "--out", str(out), "--no-figures",
                 "--quiet"]) == EXIT_OK, capsys.readouterr()
    report = json.loads((out / "mujoco.json").read_text())
    assert report["passed"] and len(report["checks"]) == 7, report
    trajectory = next(c for c in report["checks"] if c["name"].startswith("trajectory link angles"))
    assert trajectory["max_abs"] <= TRAJECTORY_RAD
    for name in ("model.xml", "trajectory.csv", "metrics.json", "report.html"):
        assert (out / name).is_file(), name
    assert "Every check passed." in (out / "report.html").read_text()
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"


@pytest.mark.slow
def test_a_wrong_joint_order_in_the_loop_fails_the_agreement(mujoco_arms, tmp_path):
    """The loop reads the plant by the names it is given: with two links swapped the controller
    drives the wrong joints, and the loop stops at the constraint (measured: 14 ms into the
    Section 4 run) or its rows are not the project's."""
    scenario, model = mujoco_arms["section4.toml"]
    scenario = dataclasses.replace(scenario, T=0.5)
    (tmp_path / "model.xml").write_text(model.xml)
    controller = build_controller("dnismco", scenario, reference=SHIPPED_REFERENCE)
    runs = run_loops(controller, scenario, _swapped(model), tmp_path / "model.xml", tmp_path / "build")
    assert runs.project_status == 0, runs.project_stderr
    if runs.mujoco_status != 0:         # the controller's guard stopped the loop: the study fails on it
        assert "a link error reached its bound" in runs.mujoco_stderr, runs.mujoco_stderr
        return
    checks = agreement_checks(scenario, rows_result(scenario, "dnismco", runs.mujoco, 1.0),
                              rows_result(scenario, "dnismco", runs.project, 1.0))
    assert not checks[0].passed and checks[0].max_abs > 1e-3, checks[0]


@pytest.mark.parametrize("argv, names", [
    (["--T", "-1"], "--T"),
    (["--scenario", "no-such-file.toml"], "no-such-file.toml"),
    (["--controller", "nope"], "--controller"),
    (["--damping", "-1"], "--damping"),
    (["--backlash", "nan"], "--backlash"),
])
def test_bad_options_exit_2_in_one_line(tmp_path, capsys, argv, names):
    pytest.importorskip("mujoco", reason=f"the mujoco extra is not installed: {MUJOCO_EXTRA}")
    try:
        status = main(["mujoco", "--out", str(tmp_path / "run"), *argv])
    except SystemExit as exc:       # argparse's own errors (an option's range) leave through parser.exit
        status = exc.code
    assert status == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and names in err, err


def test_without_mujoco_the_command_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)          # import mujoco raises ImportError
    assert main(["mujoco", "--out", str(tmp_path / "run")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'fjrm-cg[mujoco]'" in err, err


def test_the_skeleton_is_mujocos_forward_kinematics(mujoco_arms, tmp_path):
    """The strip's points are the link frames' origins MuJoCo computes: the Section 4 chain at
    q = (0, 0) and (pi/2, 0) has its second joint at (l1, 0, 0) and (0, l1, 0)."""
    import numpy as np

    from fjrm_cg.report.mujoco_pictures import render_frames, skeleton_strip, skeletons
    scenario, model = mujoco_arms["section4.toml"]
    l1 = scenario.actual.lengths[0]
    times, points = skeletons(model.xml, model.links, np.array([0.0, 1.0]), np.array([[0.0, 0.0], [np.pi / 2, 0.0]]))
    assert times.tolist() == [0.0, 1.0] and points.shape == (2, 3, 3)
    assert np.allclose(points[0], [[0, 0, 0], [0, 0, 0], [l1, 0, 0]], atol=1e-15)
    assert np.allclose(points[1], [[0, 0, 0], [0, 0, 0], [0, l1, 0]], atol=1e-15)
    assert skeleton_strip(times, points, tmp_path / "strip.png", "test").stat().st_size > 1000
    rendered, why = render_frames(model.xml, model.links, times, np.zeros((2, 2)), tmp_path / "frames.png")
    # either MuJoCo rendered (an OpenGL context on this machine) or it says in one line why not
    assert (rendered is not None and rendered.is_file() and why == "") or (rendered is None and "\n" not in why
                                                                            and "unavailable" in why)


@pytest.mark.parametrize("effect, value", [("damping", 0.3), ("frictionloss", 0.2), ("armature", 0.05),
                                           ("payload", 1.5), ("backlash", 2e-3)])
def test_each_unmodelled_effect_is_in_the_model_and_only_there(mujoco_arms, effect, value):
    """issue 34 item 3: the option changes what MuJoCo compiles, by the amount given, and the
    model without it is the project's plant."""
    import mujoco
    import numpy as np

    from fjrm_cg.run.mujoco_model import MujocoEffects
    scenario, base = mujoco_arms["panda.toml"]
    model = mujoco_model(scenario, arm_urdf_text(scenario, EXAMPLES), effects=MujocoEffects(**{effect: value}))
    m0, m = (mujoco.MjModel.from_xml_string(x.xml) for x in (base, model))
    dofs = [int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]) for j in model.links]
    got = {"damping": m.dof_damping[dofs], "frictionloss": m.dof_frictionloss[dofs],
           "armature": m.dof_armature[dofs] - m0.dof_armature[dofs],
           "payload": np.array([m.body_mass.sum() - m0.body_mass.sum()]),
           "backlash": m.tendon_lengthspring[:, 1] - m.tendon_lengthspring[:, 0]}[effect]
    assert np.allclose(got, value, rtol=1e-15, atol=0), got
    assert model.effects.describe()[0].startswith(f"{effect} {value:g}")
    assert base.effects.any is False and model.effects.any


def test_an_effect_below_zero_is_refused():
    from fjrm_cg.run.mujoco_model import MujocoEffects
    from symbolic import ParameterError
    with pytest.raises(ParameterError, match="MujocoEffects.payload"):
        MujocoEffects(payload=-1.0)


@pytest.mark.slow
def test_a_run_with_an_effect_names_it_and_compares_tails_not_trajectories(tmp_path, capsys):
    pytest.importorskip("mujoco", reason=f"the mujoco extra is not installed: {MUJOCO_EXTRA}")
    out = tmp_path / "run"
    assert main(["mujoco", "--scenario", str(EXAMPLES / "section4.toml"), "--T", "1", "--frictionloss", "0.2",
                 "--out", str(out), "--no-figures", "--quiet"]) == EXIT_OK, capsys.readouterr()
    report = json.loads((out / "mujoco.json").read_text())
    assert report["effects"]["frictionloss"] == 0.2 and report["passed"]
    assert [c["name"].split(":")[0] for c in report["checks"]] == [
        "model M(q), eq. (1)", "model C(q, dq) dq + G(q), eq. (1)", "model rotor inertias diag(Jm), eq. (2)",
        "model spring forces K (qm - q), eq. (1)-(2)"]
    mj, ours = report["tail_max_abs_e"]["mujoco"], report["tail_max_abs_e"]["project"]
    assert len(mj) == len(ours) == 2 and mj != ours
    assert 'frictionloss="0.2"' in (out / "model.xml").read_text()


#: A sub-chain of the Panda: base_link above the root's orientation, tip_link before the hand.
PANDA_PART = """name = "panda-part"
[robot]
urdf = "package://example-robot-data/panda_description/urdf/panda.urdf"
joints = ["panda_joint3", "panda_joint4", "panda_joint5"]
base_link = "panda_link2"
tip_link = "panda_link5"
stiffness = [10000.0, 10000.0, 3000.0]
motor_inertias = [0.5, 0.5, 0.1]
[actual]
mass_factors = [1.1, 1.2, 0.9]
inertia_factors = [1.1, 0.8, 1.3]
[reference]
terms = [[{ amplitude = 0.1, frequency = 1.0, phase = 0.0 }], [{ amplitude = 0.1, frequency = 1.0, phase = 0.0 }],
         [{ amplitude = 0.1, frequency = 1.0, phase = 0.0 }]]
[disturbance]
terms = [[], [], []]
[initial]
q = [0.0, 0.0, 0.0]
dq = [0.1, 0.1, 0.1]
qm = [0.0, 0.0, 0.0]
dqm = [0.1, 0.1, 0.1]
"""


def test_a_sub_chain_between_base_link_and_tip_link_is_the_projects_plant(mujoco_arms, tmp_path):
    """base_link panda_link2 (rotated -pi/2 about x from the root: the gravity of its frame is
    turned into MuJoCo's world) and tip_link panda_link5 (links 6, 7 and the hand removed, as
    the project's reader removes them), with per-link factors: the model check holds."""
    (tmp_path / "part.toml").write_text(PANDA_PART)
    scenario = read_scenario(tmp_path / "part.toml")
    model = mujoco_model(scenario, arm_urdf_text(scenario, tmp_path))
    checks = model_checks(scenario, model)
    assert all(c.passed for c in checks), [c for c in checks if not c.passed]
    text = "\n".join(model.undone)
    assert "panda_link6" in text and "base_link panda_link2" in text and "-9.81" in text
    assert model.links == ("panda_joint3", "panda_joint4", "panda_joint5")
