"""The CasADi model and the independent numpy oracle agree at random states."""

from __future__ import annotations

import numpy as np
import pytest

from symbolic import DNISMCO_SIGNALS, ScenarioParams, build_dnismco, build_plant
from verification.numpy_oracle import FamilyOracle, plant_ode, reference

#: Two independent double-precision evaluations of the same formulas differ by rounding
#: only; 1e-10 relative (docs/verification.md "Verification in the test suite") is still ~1e6 ulp of headroom.
ORACLE_RTOL = 1e-10
SAMPLES = 300


def _rel(a, b):
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


def _random_point(rng, sc, nx):
    """A point inside the operating region: |e_i| < ka_i, moderate velocities and weights."""
    n = sc.n
    t = rng.uniform(0.0, sc.T)
    qd, dqd, _ = reference(sc.reference, t)
    ka = np.array(sc.gains.ka)
    q = qd + rng.uniform(-0.9, 0.9, n) * ka
    dq = dqd + rng.uniform(-1, 1, n)
    qm = q + rng.uniform(-0.2, 0.2, n)
    dqm = dq + rng.uniform(-1, 1, n)
    xi = rng.uniform(-1.0, 1.0, nx)
    return t, np.concatenate([q, dq, qm, dqm]), xi


@pytest.mark.parametrize("links", [2, 3])
def test_plant_ode_matches_oracle(links):
    sc = ScenarioParams.section4(links=links)
    plant = build_plant(sc.actual)
    rng = np.random.default_rng(10 + links)
    worst = 0.0
    for _ in range(SAMPLES):
        y = rng.uniform(-2, 2, 4 * links)
        tau = rng.uniform(-100, 100, links)
        tau_d = rng.uniform(-3, 3, links)
        worst = max(worst, _rel(plant.ode(y, tau, tau_d), plant_ode(sc.actual, y, tau, tau_d)))
    assert worst < ORACLE_RTOL


@pytest.mark.parametrize("links", [2, 3])
@pytest.mark.parametrize("output", ["tau", "dxi"])
def test_dnismco_matches_oracle(links, output):
    sc = ScenarioParams.section4(links=links)
    ctrl = build_dnismco(sc.nominal, sc.gains, sc.reference)
    oracle = FamilyOracle(nominal=sc.nominal, gains=sc.gains, ref=sc.reference)
    fn = ctrl.output if output == "tau" else ctrl.dynamics
    rng = np.random.default_rng(20 + links)
    worst = 0.0
    for _ in range(SAMPLES):
        t, y, xi = _random_point(rng, sc, ctrl.nx)
        worst = max(worst, _rel(fn(t, y, xi), oracle.evaluate(t, y, xi)[output]))
    assert worst < ORACLE_RTOL


@pytest.mark.parametrize("links", [2, 3])
def test_dnismco_init_matches_oracle(links):
    sc = ScenarioParams.section4(links=links)
    ctrl = build_dnismco(sc.nominal, sc.gains, sc.reference)
    oracle = FamilyOracle(nominal=sc.nominal, gains=sc.gains, ref=sc.reference)
    y0 = np.array(sc.initial.vector)
    xi0 = np.asarray(ctrl.init(0.0, y0)).ravel()
    assert _rel(xi0, oracle.init(0.0, y0)) < ORACLE_RTOL
    # The paper's initial conditions (34), (36) and this project's p(0) reading, on the
    # CasADi signals (exact: a(0) is qmd(0) itself).
    sig = dict(zip(DNISMCO_SIGNALS, ctrl.signals(0.0, y0, xi0)))
    np.testing.assert_array_equal(np.asarray(sig["qmd"]).ravel(), xi0[ctrl.layout.slice("a")])
    np.testing.assert_array_equal(np.asarray(sig["dqmd_hat"]), 0.0)
    np.testing.assert_array_equal(np.asarray(sig["ddqmd_hat"]), 0.0)
    np.testing.assert_allclose(np.asarray(sig["Delta_hat"]), 0.0, atol=1e-15)


def test_oracle_comparison_can_fail():
    """A perturbed gain set in the oracle is detected: the comparison is not vacuous."""
    import dataclasses
    sc = ScenarioParams.section4()
    ctrl = build_dnismco(sc.nominal, sc.gains, sc.reference)
    wrong = FamilyOracle(nominal=sc.nominal, gains=dataclasses.replace(sc.gains, k2=20.0 * (1 + 1e-6)),
                          ref=sc.reference)
    rng = np.random.default_rng(0)
    t, y, xi = _random_point(rng, sc, ctrl.nx)
    assert _rel(ctrl.output(t, y, xi), wrong.evaluate(t, y, xi)["tau"]) > ORACLE_RTOL


@pytest.mark.parametrize("links", [2, 3])
def test_sampled_update_matches_oracle(links):
    """The CasADi sampled-data step (torque and next state) equals the numpy one."""

    from fjrm_cg.run.sampled import controller_params
    sc = ScenarioParams.section4(links=links)
    ctrl = build_dnismco(sc.nominal, sc.gains, sc.reference)
    oracle = FamilyOracle(nominal=sc.nominal, gains=sc.gains, ref=sc.reference)
    f = ctrl.step_function()
    rng = np.random.default_rng(40 + links)
    worst_tau = worst_x = 0.0
    for _ in range(SAMPLES):
        t, y, _ = _random_point(rng, sc, ctrl.nx)
        xs = rng.uniform(-1, 1, ctrl.sampled_state_size)
        Ts = 10 ** rng.uniform(-5, -3)
        tau, xs_next, _ = f(t, y, xs, controller_params(ctrl, Ts))
        tau_o, xs_o = oracle.sampled_step(t, y, xs, Ts)
        worst_tau = max(worst_tau, _rel(tau, tau_o))
        worst_x = max(worst_x, _rel(xs_next, xs_o))
    assert worst_tau < ORACLE_RTOL and worst_x < ORACLE_RTOL, (worst_tau, worst_x)


def _baseline_oracle(name, sc):
    from symbolic import DscGains
    from verification.numpy_oracle import DscOracle
    if name == "dsc":
        d = DscGains()
        return DscOracle(nominal=sc.nominal, c=(d.c1, d.c2, d.c3, d.c4), tau_f=d.tau_f, gamma=d.gamma_S,
                         eta=d.eta_S, b=d.b, nodes=d.nodes, span=d.centre_span, ref=sc.reference)
    return FamilyOracle(nominal=sc.nominal, gains=sc.gains, ref=sc.reference, variant=name)


@pytest.mark.parametrize("name", ["lss", "dsc", "nnc", "nn_tsmd", "snnc"])
@pytest.mark.parametrize("links", [2, 3])
def test_baseline_laws_match_numpy(name, links):
    """Each baseline's torque and state derivative equal an independent numpy evaluation."""
    from fjrm_cg.controllers import build_controller
    sc = ScenarioParams.section4(links=links)
    ctrl = build_controller(name, sc)
    oracle = _baseline_oracle(name, sc)
    assert ctrl.nx == oracle.nx
    rng = np.random.default_rng(60 + links)
    worst = {"tau": 0.0, "dxi": 0.0}
    for _ in range(SAMPLES):
        t, y, xi = _random_point(rng, sc, ctrl.nx)
        ref = oracle.evaluate(t, y, xi)
        worst["tau"] = max(worst["tau"], _rel(ctrl.output(t, y, xi), ref["tau"]))
        worst["dxi"] = max(worst["dxi"], _rel(ctrl.dynamics(t, y, xi), ref["dxi"]))
    assert worst["tau"] < ORACLE_RTOL and worst["dxi"] < ORACLE_RTOL, worst
