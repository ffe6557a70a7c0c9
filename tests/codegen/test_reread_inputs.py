"""codegen.pipeline.reread_inputs: an input used again after a long gap is read from its argument
again (issue 35 item 3): the same values bit for bit, the reads where the rule puts them, and
nothing carried across a statement that is not straight-line code."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from codegen.pipeline import REREAD_GAP, build, generate, load, reread_inputs


def _body(statements: list[str]) -> str:
    return "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {\n" \
        + "".join(f"  {s};\n" for s in statements) + "  return 0;\n}\n"


def _filler(count: int) -> list[str]:
    return ["a9=(a9+a8)" for _ in range(count)]


@pytest.mark.parametrize("gap, reread", [(REREAD_GAP, False), (REREAD_GAP + 1, True)])
def test_a_use_after_the_gap_reads_the_argument_again(gap, reread):
    # the use is ``gap`` statements after the previous one (a8=(a1*a1))
    text = _body(["a1=arg[2][41]", "a8=(a1*a1)", "a9=a8", *_filler(gap - 2), "a9=(a9+a1)", "res[0][0]=a9"])
    out = reread_inputs(text)
    assert ("  a1=arg[2][41];\n  a9=(a9+a1);" in out) is reread
    assert out.count("arg[2][41]") == 1 + reread


@pytest.mark.parametrize("between", ["a1=(a1*a8)", "for (i=0; i<2; ++i) a9+=a1", "if (a8) return 1"])
def test_nothing_is_reread_once_the_local_no_longer_holds_the_input(between):
    text = _body(["a1=arg[0][3]", "a8=(a1+a1)", between, "a9=a8", *_filler(REREAD_GAP + 2), "res[0][0]=(a9+a1)"])
    assert reread_inputs(text).count("arg[0][3]") == 1


def test_the_compiled_values_are_the_same_bit_for_bit(tmp_path):
    x = ca.SX.sym("x", 8)
    acc = x[0] * x[1]
    for k in range(3 * REREAD_GAP):      # a chain long enough that x[0] .. x[7] are used again after it
        acc = ca.sin(acc) * x[(k % 6) + 2] + acc * 0.5
    outs = [acc * x[0] + x[1] / x[7], acc - x[0] * x[3]]
    f = ca.Function("fjrm_test_reread", [x], [ca.vertcat(*outs)], ["x"], ["y"], {"cse": True})
    values = []
    for reread, name in ((False, "plain"), (True, "reread")):
        src = generate([f], tmp_path / name, "k", reread=reread)
        text = src.c_file.read_text()
        assert (text.count("arg[0][0]") > 1) is reread      # x[0] read again after the chain
        lib = build(src.c_file, tmp_path / name / "libk.so")
        values.append(np.array(load(lib, f.name())(np.linspace(0.3, 1.1, 8))).ravel())
    assert values[0].tobytes() == values[1].tobytes()
    assert values[0].tobytes() == np.array(f(np.linspace(0.3, 1.1, 8))).ravel().tobytes()
