"""codegen.pipeline.pair_input_uses: the second use of an input entry read twice moves up to its
first, with what it needs (issue 35 item 3): the same values bit for bit, each entry read once,
its two uses next to each other, the limits kept, and any other function left as it is."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest

from codegen.pipeline import PAIR_LIMIT, build, drop_null_tests, generate, load, pair_input_uses

_HEAD = "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {\n"


def _body(statements: list[str], decl: str = "  casadi_real a0, a1, a2, a3, a4, a5, a6, a7, a8, a9;\n") -> str:
    return _HEAD + "  (void)arg; (void)res; (void)iw; (void)w; (void)mem;\n" + decl \
        + "".join(f"  {s};\n" for s in statements) + "  return 0;\n}\n"


def _statements(text: str) -> list[str]:
    return [line.strip().rstrip(";") for line in text.splitlines() if re.match(r"^  (a\d+|res\[\d+\]\[\d+\])=", line)]


def _network(n: int, l: int) -> ca.Function:
    """A block of RBF networks like (38)-(42), out_i = other + sum_k W_ik h_k and
    W_ik <- a W_ik - c_i h_k, beside another term, ``other``, that the torque uses first and the
    state again (like the nominal model's values)."""
    W, h, c, a, x = ca.SX.sym("W", n * l), ca.SX.sym("h", l), ca.SX.sym("c", n), ca.SX.sym("a"), ca.SX.sym("x", 3)
    other = ca.sin(x[0]) * x[1] + ca.cos(x[2])
    # each network's output times an input (like C_NN's entries times dq): _products
    out = ca.vertcat(*[other + ca.dot(W[i * l:(i + 1) * l], ca.sin(h)) * x[1] for i in range(n)])
    new = ca.vertcat(*[a * W[i * l + k] - (c[i] * ca.cos(a)) * ca.sin(h[k]) for i in range(n) for k in range(l)],
                     other * other)
    return ca.Function("fjrm_test_pair", [W, h, c, a, x], [out, new], ["W", "h", "c", "a", "x"], ["out", "W_new"],
                       {"cse": True})


def test_the_second_use_moves_next_to_the_first():
    # a1 (arg[0][0]) is used at a2=... and, after unrelated work, at a5=...: a5 and what leads
    # from it to res[1][0] move up behind a2
    text = _body(["a1=arg[0][0]", "a2=(a1*a1)", "a3=arg[1][0]", "a4=(a3+a3)", "a9=(a4*a4)", "res[0][0]=a9",
                  "a5=(a1-a3)", "a6=(a5*a3)", "res[1][0]=a6", "res[0][1]=a2"])
    got = _statements(pair_input_uses(text))
    assert got == ["a0=arg[0][0]", "a1=(a0*a0)", "a2=arg[1][0]", "a0=(a0-a2)", "a0=(a0*a2)", "res[1][0]=a0",
                   "a0=(a2+a2)", "a0=(a0*a0)", "res[0][0]=a0", "res[0][1]=a1"]


def test_an_entry_read_twice_is_one_value():
    text = _body(["a1=arg[0][0]", "a2=(a1*a1)", "res[0][0]=a2", "a1=arg[0][0]", "a3=(a1+a1)", "res[0][1]=a3"])
    out = pair_input_uses(text)
    assert out.count("arg[0][0]") == 1        # one value with two uses, paired like any other
    assert _statements(out) == ["a0=arg[0][0]", "a1=(a0*a0)", "a0=(a0+a0)", "res[0][1]=a0", "res[0][0]=a1"]


@pytest.mark.parametrize("extra, moves", [(PAIR_LIMIT - 4, True), (PAIR_LIMIT - 3, False)])
def test_no_more_than_the_limit_moves(extra, moves):
    # the second use of a1 needs a3's chain, computed after the first use: the store, the use,
    # the chain's ``extra`` statements, its start and a3's read move while they number at most
    # PAIR_LIMIT
    chain = [f"a{5 - k % 2}=(a{4 + k % 2}*a3)" for k in range(extra)]
    text = _body(["a1=arg[0][0]", "a2=(a1*a1)", "res[0][0]=a2", "a3=arg[1][0]", "a4=(a3*a3)", *chain,
                  f"a6=(a1*a{5 - (extra - 1) % 2})", "res[1][0]=a6"])
    stores = [s.split("=")[0] for s in _statements(pair_input_uses(text)) if s.startswith("res")]
    assert stores == (["res[1][0]", "res[0][0]"] if moves else ["res[0][0]", "res[1][0]"])


@pytest.mark.parametrize("line", ["for (i=0; i<2; ++i) a2+=a1", "if (a2) return 1", "w[0]=a2"])
def test_a_function_that_is_not_straight_line_is_left_as_it_is(line):
    text = _body(["a1=arg[0][0]", "a2=(a1*a1)", line, "a3=(a1+a2)", "res[0][0]=a3"])
    assert pair_input_uses(text).split("*/\n", 1)[1] == text


def test_a_result_entry_written_twice_leaves_the_function_as_it_is():
    # the two writes have no order between them in the graph: the pass must not reorder them
    text = _body(["a1=arg[0][0]", "a2=(a1*a1)", "res[0][1]=a2", "a3=arg[1][0]", "a4=(a1+a3)", "res[0][1]=a4"])
    assert pair_input_uses(text).split("*/\n", 1)[1] == text


def test_a_local_used_before_it_is_assigned_leaves_the_function_as_it_is():
    text = _body(["a2=(a1*a1)", "res[0][0]=a2"])
    assert pair_input_uses(text).split("*/\n", 1)[1] == text


def _use_gaps(text: str) -> list[int]:
    """Per weight (arg[0][k]), the statements between its two uses."""
    holds, uses = {}, {}
    for k, s in enumerate(_statements(text)):
        lhs, rhs = s.split("=", 1)
        for v in set(re.findall(r"\ba\d+\b", rhs)):
            if v in holds:
                uses.setdefault(holds[v], []).append(k)
        holds.pop(lhs, None)
        if rhs.startswith("arg[0]["):
            holds[lhs] = rhs
    assert all(len(u) == 2 for u in uses.values())
    return [u[1] - u[0] for u in uses.values()]


def test_the_weights_are_used_in_a_row_and_the_values_are_the_same_bit_for_bit(tmp_path):
    n, l = 3, 5
    f = _network(n, l)
    plain = drop_null_tests(generate([f], tmp_path / "plain", "k").c_file.read_text())
    paired = pair_input_uses(plain)
    # CasADi: the outputs' sums first, the updates after them; paired: each weight's update
    # right behind its product (the first weight of a block after its drive factor's cos(a))
    assert min(_use_gaps(plain)) > n * l and max(_use_gaps(paired)) <= 3
    assert len(re.findall(r"arg\[0\]\[\d+\]", paired)) == n * l
    # the networks first: CasADi computes ``other`` (x, arg[4]) before them, the pass after
    assert plain.index("arg[4][") < plain.index("arg[0][") and paired.index("arg[0][") < paired.index("arg[4][")
    assert pair_input_uses(plain) == paired           # deterministic
    rng = np.random.default_rng(35)
    args = [rng.standard_normal(n * l), rng.standard_normal(l), rng.standard_normal(n), 0.97, rng.standard_normal(3)]
    values = []
    for reread, name in ((False, "casadi"), (True, "paired")):
        src = generate([f], tmp_path / name, "k", reread=reread)
        lib = build(src.c_file, tmp_path / name / "libk.so")
        values.append(b"".join(np.array(v).tobytes() for v in load(lib, f.name())(*args)))
    assert values[0] == values[1] == b"".join(np.array(v).tobytes() for v in f(*args))
