"""The faster step of issue 10: the RBF recurrence against the plain formula, the prepare split
bit for bit, baked = runtime at the defaults, and the C API's names and parameter lookup."""

from __future__ import annotations

import dataclasses
import re

import casadi as ca
import numpy as np
import pytest

from codegen.hoist import split_parametric
from symbolic import ParameterError, ScenarioParams
from symbolic import blocks as B
from verification.numpy_oracle import rbf_basis

#: The recurrence multiplies at most l/2 rounded factors per node: a few ulp per node, far
#: below the bound issue 10 sets against the plain formula (1e-12 relative).
RBF_RTOL = 1e-12
SEED = 1010


@pytest.mark.slow
@pytest.mark.parametrize("dim, nodes, span, b", [(4, 11, (-0.3, 0.3), 10.0), (2, 11, (-0.3, 0.3), 10.0),
                                                 (12, 7, (-1.0, 2.0), 0.8), (4, 10, (-0.3, 0.3), 0.09)],
                         ids=["section4-C", "section4-G", "six-link-wide", "near-limit-even-nodes"])
def test_rbf_recurrence_matches_plain_formula(dim, nodes, span, b):
    mu = B.rbf_nodes(nodes, span)
    assert b > B.rbf_recurrence_bound(dim, nodes, span)
    z = ca.SX.sym("z", dim)
    f = ca.Function("h", [z], [B.rbf_basis_shared(z, mu, b)])
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for _ in range(10_000):
        zz = rng.uniform(-1.5, 1.5, dim) * max(1.0, abs(span[1]))
        ref = rbf_basis(zz, mu, b)
        got = np.asarray(f(zz)).ravel()
        worst = max(worst, float(np.max(np.abs(got - ref)) / np.max(np.abs(ref))))
    assert worst < RBF_RTOL, worst


def test_rbf_recurrence_uses_two_exp_per_network():
    z, b = ca.SX.sym("z", 4), ca.SX.sym("b")
    f = ca.Function("h", [z, b], [B.rbf_basis_shared(z, B.rbf_nodes(11, (-0.3, 0.3)), b)])
    _, fast = split_parametric(f, "i1", prepare_name="prep", fast_name="fast")
    ops = [fast.instruction_id(k) for k in range(fast.n_instructions())]
    assert ops.count(ca.OP_EXP) == 2


def test_width_below_the_recurrence_limit_is_refused():
    sc = ScenarioParams.section4()
    bound = B.rbf_recurrence_bound(2 * sc.n, sc.gains.nodes, sc.gains.centre_span)
    # refused where the record is made (a scenario file with it fails when read), before any build
    with pytest.raises(ParameterError, match=r"DnismcoGains\.b = .*must be > 0\.075"):
        dataclasses.replace(sc.gains, b=0.5 * bound)


def test_prepare_split_is_bit_identical_in_casadi(dnismco, section4):
    from fjrm_cg.studies.crosscheck import random_points
    f = dnismco.step_function()
    prepare, fast = split_parametric(f, "p", prepare_name="prep", fast_name="fast")
    for t, y, xs, p in random_points(dnismco, section4, 300, seed=SEED):
        ref = [np.asarray(v) for v in f(t, y, xs, p)]
        got = [np.asarray(v) for v in fast(t, y, xs, prepare(p))]
        for a, b in zip(got, ref):
            assert np.array_equal(a, b)


@pytest.mark.slow
def test_c_prepared_step_and_step_agree_bit_for_bit(module_build, dnismco, section4):
    from fjrm_cg.studies.crosscheck import random_points
    m = module_build.module
    for t, y, xs, p in random_points(dnismco, section4, 300, seed=SEED):
        u1, x1 = m.step(t, y, xs, p)
        u2, x2 = m.step_prepared(t, y, xs, m.prepare(p))
        assert np.array_equal(u1, u2) and np.array_equal(x1, x2)


@pytest.mark.slow
def test_prepare_rejects_bad_parameters_and_writes_nothing(module_build):
    m = module_build.module
    p = m.default_params()
    prep = np.full(m.nprep, -7.0)
    bad = p.copy()
    bad[m.param_index("b")] = 0.01          # below the recurrence's width limit
    assert m.prepare_raw(bad, prep) == m.status_codes["FJRM_DNISMCO_ERR_BAD_PARAM"]
    bad = p.copy()
    bad[m.param_index("zeta1")] = np.nan
    assert m.prepare_raw(bad, prep) == m.status_codes["FJRM_DNISMCO_ERR_NONFINITE_INPUT"]
    assert np.all(prep == -7.0)
    assert m.prepare_raw(p, prep) == 0 and np.all(np.isfinite(prep))


def test_param_index_finds_every_block_and_only_those(module_build, dnismco):
    m = module_build.module
    par = dnismco.parametric
    for name, _ in par.params.blocks:
        assert m.param_index(name) == par.params.slice(name).start
    for absent in ("", "k", "K1 ", "k1x", "KA", "Ts\n", "gravityy"):
        assert m.param_index(absent) == -1
    assert m.param_index("K1") != m.param_index("k1")


@pytest.mark.slow
def test_baked_module_equals_runtime_module_at_defaults(dnismco, section4, module_build, tmp_path):
    from fjrm_cg.studies.cmodule import build_controller_module, generate_controller_module
    from fjrm_cg.studies.crosscheck import random_points
    src = generate_controller_module(dnismco, section4, tmp_path / "baked", baked=True)
    baked = build_controller_module(src, tmp_path / "lib", prefix="fjrm_dnismco").ctypes()
    rt = module_build.module
    p0 = rt.default_params()
    y0 = np.array(section4.initial.vector)
    assert np.array_equal(baked.init(0.0, y0), rt.init(0.0, y0, p0))
    ok = 0
    for t, y, xs, _ in random_points(dnismco, section4, 200, seed=SEED):
        x1, x2, u1, u2 = xs.copy(), xs.copy(), np.zeros(2), np.zeros(2)
        s1, s2 = baked.step_raw(t, y, x1, None, u1), rt.step_raw(t, y, x2, p0, u2)
        assert s1 == s2 and np.array_equal(u1, u2) and np.array_equal(x1, x2)
        ok += s1 == 0
    assert ok > 100         # most points are inside the default bound ka


def test_demo_csv_has_reference_and_error_columns(module_build):
    import subprocess
    out = subprocess.run([str(module_build.make_dir / "fjrm_dnismco_demo"), "0.01"], capture_output=True,
                         text=True, check=True).stdout.splitlines()
    header = out[0].split(",")
    assert header[:1] == ["t"] and "q_d1" in header and "e2" in header and header[-2:] == ["tau1", "tau2"]
    row = dict(zip(header, map(float, out[-1].split(","))))
    assert row["e1"] == row["q1"] - row["q_d1"]


def _violating(par, p0, label):
    """p0 with the one entry ``label`` bounds moved just across its bound."""
    m = re.match(r"(\w+)(?:\[(\d+)\])? (>=|>|<=|<) (\S+)", label)
    name, idx, op, value = m.group(1), int(m.group(2) or 0), m.group(3), float(m.group(4))
    q = p0.copy()
    i = par.params.slice(name).start + idx
    q[i] = value - 0.5 * abs(value) - 1e-3 if op.startswith(">") else value + 0.5 * abs(value) + 1e-3
    return q


@pytest.mark.parametrize("name", ["dnismco", "nn_tsmd", "dsc"])
def test_guard_labels_name_the_entry_that_fails(name, section4):
    """Each label of the parameter check is the bound of the entry it stands beside: breaking
    that bound alone makes that entry the first that is not > 0."""
    from fjrm_cg import build_controller
    par = build_controller(name, section4).parametric
    p0 = par.defaults_array()
    assert len(par.guard_labels) == par.param_guard.numel_out(0)
    for k, label in enumerate(par.guard_labels):
        pg = np.asarray(par.param_guard(_violating(par, p0, label))).ravel()
        assert int(np.argmax(~(pg > 0))) == k and not pg[k] > 0, label


def test_c_param_problem_names_the_broken_bound(module_build, dnismco):
    m = module_build.module
    par = dnismco.parametric
    p0 = m.default_params()
    assert m.param_problem(p0) is None
    for label in par.guard_labels:
        assert m.param_problem(_violating(par, p0, label)) == label
    bad = p0.copy()
    bad[3] = np.nan
    assert m.param_problem(bad) == "a parameter is NaN or Inf"


def _ulp_up(v: float) -> float:
    return float(np.nextafter(v, np.inf))


@pytest.mark.slow
@pytest.mark.parametrize("corrupt", [
    lambda b: b.__setitem__(18, np.inf),                 # issue 24: 557,952 N m with status 0 before
    lambda b: b.__setitem__(slice(0, -1), 12345.678),    # 2.3e21 N m with status 0 before
    lambda b: b.__setitem__(slice(None), 0.0),           # ERR_GUARD before: a misleading message
    lambda b: b.__setitem__(3, _ulp_up(b[3])),           # one entry one ulp off
    lambda b: b.__setitem__(-1, b[-1] + 1.0),            # the tag itself
], ids=["inf-entry", "constant-block", "zero-block", "one-ulp", "tag"])
def test_step_prepared_refuses_a_block_prepare_did_not_write(corrupt, module_build, section4):
    """issue 24 item 4: prepare writes a tag after the block's entries and step_prepared checks it
    and their finiteness, with ERR_PREP; nothing is written."""
    m = module_build.module
    p = m.default_params()
    prep = m.prepare(p)
    assert prep.size == m.nprep
    y = np.array(section4.initial.vector)
    xi = m.init(0.0, y, p)
    u = np.full(m.nu, -5.0)
    assert m.step_prepared_raw(0.0, y, xi.copy(), prep, u) == 0 and np.all(u != -5.0)
    bad = prep.copy()
    corrupt(bad)
    u = np.full(m.nu, -5.0)
    xi_bad = xi.copy()
    status = m.step_prepared_raw(0.0, y, xi_bad, bad, u)
    assert status == m.status_codes["FJRM_DNISMCO_ERR_PREP"], m.status_string(status)
    assert np.all(u == -5.0) and np.array_equal(xi_bad, xi)
    assert "prepared block" in m.status_string(status)
