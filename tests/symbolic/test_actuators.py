"""Actuator limits on the laws (symbolic/actuators.py): saturation, the sampled step's slew
limit, back-calculation anti-windup of (6)'s integral, and what stays the paper's."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from symbolic import CONTROLLER_NAMES, ParameterError, ScenarioParams, controller_entry
from symbolic.params import ActuatorParams

#: Limits are min/max and the bleed one product: equal to the formula up to a few roundings.
EXACT = 1e-12


def _limited(**act) -> ScenarioParams:
    return dataclasses.replace(ScenarioParams.section4(), actuators=ActuatorParams(**act))


def _point(controller, p, seed=3):
    """A state where (25) asks for far more than the limit: the Section 4 start, weights random."""
    sc = ScenarioParams.section4()
    rng = np.random.default_rng(seed)
    y = np.array(sc.initial.vector)
    xs = np.asarray(controller.parametric.init_sampled(0.0, y, p)).ravel()
    xs[:controller.nx] += 0.01 * rng.standard_normal(controller.nx)
    return y, xs


def test_unlimited_controller_is_the_papers():
    c = controller_entry("dnismco").build(ScenarioParams.section4())
    assert not c.limited
    assert c.step_function().n_out() == 3
    assert "torque_limit" not in c.parametric.params.names


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_output_saturates_at_the_limit(name):
    L = (300.0, 200.0)
    c = controller_entry(name).build(_limited(torque_limit=L))
    par = c.parametric
    p = par.defaults_array()
    assert list(p[par.params.slice("torque_limit")]) == list(L)
    y, xs = _point(c, p)
    tau, _, _, limited = (np.asarray(v).ravel() for v in c.step_function()(0.0, y, xs, p))
    free = controller_entry(name).build(ScenarioParams.section4())
    pf = free.parametric.defaults_array()
    cmd = np.asarray(free.step_function()(0.0, y, xs, pf)[0]).ravel()
    np.testing.assert_array_equal(tau, np.clip(cmd, -np.array(L), np.array(L)))
    assert limited[0] == np.count_nonzero(np.abs(cmd) > np.array(L))


def test_slew_limit_of_the_sampled_step():
    R = (1e5, 2e5)
    c = controller_entry("dnismco").build(_limited(torque_limit=(1e4, 1e4), torque_rate_limit=R))
    par = c.parametric
    assert par.history.names[-1] == "tau_prev"
    p = par.defaults_array()
    Ts = p[par.params.slice("Ts")][0]
    y, xs = _point(c, p)
    step = c.step_function()
    for prev in (np.zeros(2), np.array([9000.0, 5100.0])):
        xs[-2:] = prev
        tau, xs_next, _, limited = (np.asarray(v).ravel() for v in step(0.0, y, xs, p))
        assert np.all(np.abs(tau - prev) <= np.array(R) * Ts * (1 + EXACT))
        np.testing.assert_array_equal(xs_next[-2:], tau)        # the history keeps what was applied
        assert limited[0] >= 1
    xs0 = np.asarray(par.init_sampled(0.0, y, p)).ravel()
    assert list(xs0[-2:]) == [0.0, 0.0]        # the drive starts from no torque


def test_rate_limit_needs_a_torque_limit():
    with pytest.raises(ParameterError, match="torque_rate_limit: needs a torque limit"):
        _limited(torque_rate_limit=(1.0, 1.0))


def test_limits_have_the_scenarios_joints():
    with pytest.raises(ParameterError, match="actuators: has 3 joints, expected 2"):
        _limited(torque_limit=(1.0, 1.0, 1.0))


def test_back_calculation_bleeds_the_iss_integral():
    """d(int e_m)/dt gains (tau_cmd - tau)/(K2 k2 T_t), and int e_m enters (25) through -K2 k2,
    so the excess decays with the tracking time T_t."""
    L, Tt = (300.0, 200.0), 0.02
    c = controller_entry("dnismco").build(_limited(torque_limit=L, aw_time=Tt, anti_windup="back-calculation"))
    free = controller_entry("dnismco").build(ScenarioParams.section4())
    par, fpar = c.parametric, free.parametric
    p, pf = par.defaults_array(), fpar.defaults_array()
    y, xs = _point(c, p)
    xi = xs[:c.nx]
    cmd = np.asarray(fpar.output(0.0, y, xi, pf)).ravel()
    assert np.all(np.abs(cmd) > np.array(L))      # both joints limited at this point
    g = ScenarioParams.section4().gains
    sl = c.layout.slice("int_em")
    bleed = (np.asarray(par.dynamics(0.0, y, xi, p)).ravel() - np.asarray(fpar.dynamics(0.0, y, xi, pf)).ravel())
    expected = (cmd - np.clip(cmd, -np.array(L), np.array(L))) / (np.array(g.K2) * g.k2 * Tt)
    np.testing.assert_allclose(bleed[sl], expected, rtol=EXACT)
    assert np.count_nonzero(np.delete(bleed, np.arange(sl.start, sl.stop))) == 0
    # the sensitivity that makes 1/(K2 k2) the right gain, from the law itself
    t, ys, xis, ps = ca.SX.sym("t"), ca.SX.sym("y", 8), ca.SX.sym("xi", c.nx), ca.SX.sym("p", pf.size)
    J = ca.Function("J", [t, ys, xis, ps], [ca.jacobian(fpar.output(t, ys, xis, ps), xis[sl])])
    np.testing.assert_allclose(np.asarray(J(0.0, y, xi, pf)), -np.diag(np.array(g.K2) * g.k2), rtol=EXACT)


def test_lss_has_no_integral_to_bleed():
    c = controller_entry("lss").build(_limited(torque_limit=(300.0, 200.0)))
    free = controller_entry("lss").build(ScenarioParams.section4())
    p, pf = c.parametric.defaults_array(), free.parametric.defaults_array()
    y, xs = _point(c, p)
    np.testing.assert_array_equal(np.asarray(c.parametric.dynamics(0.0, y, xs[:c.nx], p)),
                                  np.asarray(free.parametric.dynamics(0.0, y, xs[:c.nx], pf)))


def _drifts(scheme: str, L=(300.0, 200.0)):
    """(limited, free) dxi and the commanded torque at the test point, and the int e_m block."""
    c = controller_entry("dnismco").build(_limited(torque_limit=L, anti_windup=scheme))
    free = controller_entry("dnismco").build(ScenarioParams.section4())
    p, pf = c.parametric.defaults_array(), free.parametric.defaults_array()
    y, xs = _point(c, p)
    xi = xs[:c.nx]
    return (np.asarray(c.parametric.dynamics(0.0, y, xi, p)).ravel(),
            np.asarray(free.parametric.dynamics(0.0, y, xi, pf)).ravel(),
            np.asarray(free.parametric.output(0.0, y, xi, pf)).ravel(), c.layout.slice("int_em"), c)


def test_clamping_stops_the_integral_only_where_it_pushes_past_the_limit():
    lim, free, cmd, sl, c = _drifts("clamping")
    L = np.array([300.0, 200.0])
    excess = cmd - np.clip(cmd, -L, L)
    assert np.all(excess != 0)
    drift = free[sl]
    # int e_m enters (25) through -K2 k2: integrating pushes further past where e_m * excess < 0
    expected = np.where(drift * excess < 0, 0.0, drift)
    np.testing.assert_array_equal(lim[sl], expected)
    assert "aw_time" not in c.parametric.params.names      # no tracking time without back-calculation


def test_none_leaves_the_integral():
    lim, free, _, sl, _ = _drifts("none")
    np.testing.assert_array_equal(lim[sl], free[sl])


def test_tracking_time_defaults_to_the_iss_surface():
    c = controller_entry("dnismco").build(_limited(torque_limit=(300.0, 200.0), anti_windup="back-calculation"))
    p = c.parametric.defaults_array()
    k2 = ScenarioParams.section4().gains.k2
    assert p[c.parametric.params.slice("aw_time")][0] == 1.0 / np.sqrt(k2)


def test_unknown_scheme_names_the_choices():
    with pytest.raises(ParameterError, match="anti_windup = 'pid': must be one of: back-calculation, clamping, none"):
        _limited(torque_limit=(1.0, 1.0), anti_windup="pid")
