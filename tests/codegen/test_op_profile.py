"""codegen.op_profile: a kernel's operations by term sum to the kernel's own count, shared work
goes to the earliest term, parameter-only work is left out; and the DNISMCO step's profile."""

from __future__ import annotations

import casadi as ca
import pytest

from codegen.errors import CodegenError
from codegen.hoist import count_operations, split_parametric
from codegen.op_profile import DIV_BY_HOISTED, REST, term_costs


def _toy() -> ca.Function:
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    shared = ca.sin(x[0]) * x[1]                   # 2 ops, needed by both terms
    a = shared + 1 / p                             # + 1 (1/p is parameter-only)
    b = shared * x[0] / x[1]                       # + 2 (one div)
    out = a + b + ca.exp(p) * x[0]                 # + 3 (exp(p) parameter-only)
    return ca.Function("toy", [x, p], [a, b, out], ["x", "p"], ["a", "b", "out"], {"cse": True})


@pytest.mark.parametrize("order, expected, b_ops", [
    (("a", "b"), {"a": 3, "b": 2, REST: 3}, {"div": 1}),
    (("b", "a"), {"b": 4, "a": 1, REST: 3}, {"div": 1, "sin": 1}),
])
def test_shared_work_goes_to_the_earliest_term_and_the_costs_sum_to_the_kernel(order, expected, b_ops):
    f = _toy()
    costs = term_costs(f, [(o, [o]) for o in order], ["out"], hoisted=["p"])
    assert {c.name: c.operations for c in costs} == expected
    _, fast = split_parametric(ca.Function("k", f.sx_in(), [f.call(f.sx_in())[2]], ["x", "p"], ["out"],
                                           {"cse": True}), "p", prepare_name="kp", fast_name="kf")
    assert sum(c.operations for c in costs) == count_operations(fast)["total"] == 8
    assert {c.name: dict(c.by_op) for c in costs}["b"] == b_ops


def test_without_hoisting_the_parameter_work_counts():
    costs = term_costs(_toy(), [("a", ["a"])], ["out"])
    assert sum(c.operations for c in costs) == 10      # 1/p and exp(p) too


def test_a_term_the_kernel_does_not_need_costs_nothing():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.cos(x) * 3, x * x], ["x"], ["unused", "k"], {"cse": True})
    assert [c.operations for c in term_costs(f, [("unused", ["unused"])], ["k"])] == [0, 1]


@pytest.mark.parametrize("terms, kernel, hoisted", [([("t", ["nope"])], ["out"], ()), ([], ["nope"], ()),
                                                    ([], ["out"], ("q",))])
def test_unknown_names_are_refused(terms, kernel, hoisted):
    with pytest.raises(CodegenError, match="nope|q"):
        term_costs(_toy(), terms, kernel, hoisted=hoisted)


@pytest.mark.parametrize("reference", [None, "runtime"])
def test_section4_profile_covers_the_module_step_and_names_every_term(section4, reference):
    from fjrm_cg.studies.step_profile import TERM_ORDER, step_profile
    pr = step_profile(section4, name="section4", reference=reference)
    assert [label for label, _, _ in pr.terms[:-1]] == [label for label, _, _ in TERM_ORDER]
    assert pr.profiled == sum(c.operations for _, _, c in pr.terms) == pr.module    # no limits on Section 4
    assert all(c.operations > 0 for _, _, c in pr.terms)
    # (45) by the unrolled L^T D L: no square root left in the step, one division per pivot
    assert not any("sqrt" in c.by_op for _, _, c in pr.terms)
    observer = {label: cost for label, _, cost in pr.terms}["disturbance observer"]
    assert observer.by_op.get("div", 0) <= section4.n


def test_divisions_by_prepared_values_are_counted_apart():
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    f = ca.Function("f", [x, p], [x / (p * p) + p / x], ["x", "p"], ["y"], {"cse": True})
    (rest,) = term_costs(f, [], ["y"], hoisted=["p"])
    assert rest.by_op == {"div": 2, DIV_BY_HOISTED: 1}


def test_a_function_that_calls_another_is_refused():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    inner = ca.Function("inner", [x], [ca.sin(x)], {"never_inline": True})
    calling = ca.Function("calling", [y], [inner(y) * 2], ["y"], ["z"])
    with pytest.raises(CodegenError, match="calls another Function"):
        term_costs(calling, [], ["z"])
