"""Named entries (issue 21 item 3): the header's index macros and the FMUs' variable names
follow the robot's joint names (joint1..jointn of a planar chain, the URDF's for an arm),
and the spec refuses names that would break the C or the FMI names."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import re
import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest

from codegen import CodegenError, STRICT_FLAGS
from codegen.spec import Block, entry_identifier, fmi_entry_name
from fjrm_cg import build_controller
from fjrm_cg.studies.cmodule import controller_module_spec, generate_controller_module
from fjrm_cg.io.urdf import read_urdf
from symbolic import (ArmParams, DisturbanceParams, DnismcoGains, InitialState, ReferenceParams,
                      ScenarioParams)

ERD = Path(importlib.metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots"))
PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
#: Inside the Panda's joint limits; the reference oscillates about it (ka must exceed e(0)).
HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)


def _panda() -> ScenarioParams:
    """The Panda of the example-robot-data wheel with Section 4's gains: enough to generate
    its module (the names are checked here, not the tracking: tests/fjrm_cg/test_arm_controller.py)."""
    arm = ArmParams(tree=read_urdf(ERD / "panda_description/urdf/panda.urdf", PANDA_JOINTS), joints=PANDA_JOINTS,
                    stiffness=(1e4,) * 7, motor_inertias=(0.5,) * 7)
    return ScenarioParams(name="panda-names", nominal=arm, actual=arm,
                          reference=ReferenceParams(terms=ReferenceParams.section4(7).terms, offsets=HOME),
                          disturbance=DisturbanceParams.zero(7),
                          initial=InitialState(q=HOME, dq=(0.0,) * 7, qm=HOME, dqm=(0.0,) * 7),
                          gains=DnismcoGains.section4(7), T=0.01)


@pytest.fixture(scope="module")
def panda():
    return _panda()


@pytest.fixture(scope="module")
def panda_fmus(panda, tmp_path_factory):
    pytest.importorskip("fmpy", reason="the FMU host is fmpy (pip install 'fjrm-cg[fmu]')")
    from fjrm_cg.studies.fmu_cosim import export_fmus
    return export_fmus(build_controller("dnismco", panda), panda, tmp_path_factory.mktemp("panda_fmu"))


def _printed_indices(module_dir: Path, joints: tuple[str, ...], tmp_path: Path) -> list[int]:
    """The value of FJRM_DNISMCO_JOINT_<NAME> for each joint, printed by a program that
    includes the header and compiles under the strict flags."""
    macros = [f"FJRM_DNISMCO_JOINT_{entry_identifier(j)}" for j in joints]
    src = tmp_path / "indices.c"
    src.write_text('#include <stdio.h>\n#include "fjrm_dnismco.h"\n\nint main(void)\n{\n'
                   "    double q[FJRM_DNISMCO_N_Q] = {0};\n"
                   + "".join(f"    q[{m}] = {k}.0;\n" for k, m in enumerate(macros))
                   + "".join(f'    printf("%d %g\\n", {m}, q[{m}]);\n' for m in macros)
                   + "    return 0;\n}\n")
    exe = tmp_path / "indices"
    subprocess.run(["gcc", *STRICT_FLAGS, f"-I{module_dir}", str(src), "-o", str(exe)], check=True,
                   capture_output=True)
    rows = [line.split() for line in subprocess.run([str(exe)], check=True, capture_output=True,
                                                    text=True).stdout.splitlines()]
    assert all(int(k) == int(float(v)) for k, v in rows)      # each joint's entry written through its macro
    return [int(k) for k, _ in rows]


@pytest.mark.slow
def test_header_macros_index_the_joints_of_a_3_link_chain(tmp_path):
    sc = ScenarioParams.section4(links=3)
    joints = sc.nominal.links().joint_names
    assert joints == ("joint1", "joint2", "joint3")
    out = generate_controller_module(build_controller("dnismco", sc), sc, tmp_path / "m")
    header = (out / "fjrm_dnismco.h").read_text()
    assert "#define FJRM_DNISMCO_JOINT_JOINT3 2  /* joint3 */" in header
    assert _printed_indices(out, joints, tmp_path) == [0, 1, 2]


@pytest.mark.slow
def test_header_macros_index_the_joints_of_the_panda(panda, panda_fmus, tmp_path):
    joints = panda.nominal.links().joint_names
    assert joints == PANDA_JOINTS
    header = (panda_fmus.module_dir / "fjrm_dnismco.h").read_text()
    assert "#define FJRM_DNISMCO_JOINT_PANDA_JOINT4 3  /* panda_joint4 */" in header
    assert "q[FJRM_DNISMCO_JOINT_PANDA_JOINT7]" in header    # the section's example
    assert _printed_indices(panda_fmus.module_dir, joints, tmp_path) == list(range(7))
    manifest = json.loads((panda_fmus.module_dir / "manifest.json").read_text())
    assert manifest["entries"]["blocks"]["tau"] == list(PANDA_JOINTS)
    assert manifest["entries"]["macros"]["FJRM_DNISMCO_JOINT_PANDA_JOINT1"] == 0


@pytest.mark.slow
def test_the_fmus_name_the_pandas_joints_and_validate(panda_fmus):
    import fmpy

    from fjrm_cg.studies.fmu_cosim import validate
    assert validate(panda_fmus.controller) == [] and validate(panda_fmus.plant) == []
    md = fmpy.read_model_description(str(panda_fmus.controller))
    assert md.variableNamingConvention == "structured"
    vs = md.modelVariables
    assert [v.valueReference for v in vs] == list(range(len(vs)))          # ordered as before, by position
    by_block = [f"{b}.{j}" for b in ("q", "dq", "qm", "dqm") for j in PANDA_JOINTS]
    assert [v.name for v in vs if v.causality == "input"] == by_block
    assert [v.name for v in vs if v.causality == "output"] == [f"tau.{j}" for j in PANDA_JOINTS]
    assert {v.name for v in md.outputs[0].dependencies} == set(by_block)
    plant = fmpy.read_model_description(str(panda_fmus.plant)).modelVariables
    assert [v.name for v in plant if v.causality == "input"] == [f"tau.{j}" for j in PANDA_JOINTS]
    assert [v.name for v in plant if v.causality == "output"] == by_block
    assert [v.name for v in plant if v.causality == "parameter"][:7] == [f"q_0.{j}" for j in PANDA_JOINTS]


def test_entry_names_are_checked_where_a_block_is_made():
    assert Block("q", 2, "angles", entries=("a", "b")).fmi_names() == ("q.a", "q.b")
    assert Block("q", 2, "angles").fmi_names() == ("q[1]", "q[2]")
    for entries, words in ((("a",), "1 entry names for 2"), (("a", "a"), "'a' repeats"),
                           (("a", "b */"), "'*/'"), (("a", "it's"), '"\'"'), (("a", ""), "non-empty"),
                           (("a", "\u00e9"), "'\u00e9'")):
        with pytest.raises(CodegenError, match="^Block 'q': .*" + re.escape(words)):
            Block("q", 2, "angles", entries=entries)
    with pytest.raises(CodegenError, match="entry_macro"):
        Block("q", 2, "angles", entries=("a", "b"), entry_macro="JOINT-1")


def test_a_name_that_is_no_identifier_is_quoted_in_the_fmu_and_made_one_in_c():
    assert fmi_entry_name("q", "elbow") == "q.elbow"
    assert fmi_entry_name("q", "arm-1 (elbow)") == "q.'arm-1 (elbow)'" and fmi_entry_name("q", "1") == "q.'1'"
    assert entry_identifier("arm-1 (elbow)") == "ARM_1__ELBOW_"
    fmpy_validation = pytest.importorskip("fmpy.validation", reason="fmpy holds FMI 2.0's name grammar")
    names = [fmi_entry_name("q", e) for e in ("elbow", "arm-1 (elbow)", "1", "a*b/c?d.e[2]")]
    md = SimpleNamespace(variableNamingConvention="structured",
                         modelVariables=[SimpleNamespace(name=n, sourceline=k) for k, n in enumerate(names)])
    assert fmpy_validation._validate_variable_names(md) == []     # what validate_fmu runs on the names


def test_colliding_or_mismatched_macros_are_refused(dnismco, section4):
    spec = controller_module_spec(dnismco, section4)
    with pytest.raises(CodegenError, match=r"'A_1'.*FJRM_DNISMCO_JOINT_A_1.*'a-1'"):
        dataclasses.replace(spec, output=dataclasses.replace(spec.output, entries=("a-1", "A_1")),
                            measurements=tuple(dataclasses.replace(b, entries=("a-1", "A_1"))
                                               for b in spec.measurements))
    with pytest.raises(CodegenError, match="share the index macros FJRM_DNISMCO_JOINT_"):
        dataclasses.replace(spec, output=dataclasses.replace(spec.output, entries=("x", "y")))
    # a word that makes a macro the header already has (FJRM_DNISMCO_N_Q, the size of q)
    with pytest.raises(CodegenError, match="FJRM_DNISMCO_N_Q, which is already another macro"):
        dataclasses.replace(spec, output=dataclasses.replace(spec.output, entries=("q", "dq"), entry_macro="N"))
