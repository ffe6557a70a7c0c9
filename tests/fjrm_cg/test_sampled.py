"""The sampled-data controller: stability of its one-sample update, and the deployment study."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest


from fjrm_cg.studies.deploy_study import DeployRow, largest_ts_within, run_deploy_study, write_deploy_study
from fjrm_cg.run.sampled import SampledDataSimulator, controller_params
from symbolic import ParameterError, ScenarioParams, build_dnismco

#: The update's spectral radius must not exceed 1 (the ISS integrals sit exactly at 1).
RADIUS_TOL = 1e-9
TS_GRID = tuple(np.logspace(-5, -3, 9)) + (2e-3,)


def _jacobians(controller):
    par = controller.parametric
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 4 * controller.n)
    xs = ca.SX.sym("xs", controller.sampled_state_size)
    p = ca.SX.sym("p", par.params.size)
    upd = ca.Function("J_update", [t, y, xs, p], [ca.jacobian(par.update(t, y, xs, p), xs)])
    xi = xs[:controller.nx]
    euler = xi + p[par.params.slice("Ts")] * par.dynamics(t, y, xi, p)
    eul = ca.Function("J_euler", [t, y, xs, p], [ca.jacobian(euler, xi)])
    return upd, eul


def _radius(J) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(J)))))


@pytest.mark.parametrize("hold", ["foh", "zoh"])
def test_update_is_stable_for_every_sample_time(section4, hold):
    """zeta1 = zeta2 = 1e-4 s: the update's spectral radius stays <= 1 up to Ts = 2e-3 s."""
    c = build_dnismco(section4.nominal, section4.gains, section4.reference, hold=hold)
    upd, eul = _jacobians(c)
    rng = np.random.default_rng(3)
    y = np.array(section4.initial.vector)
    for Ts in TS_GRID:
        p = controller_params(c, Ts)
        for _ in range(3):
            xs = rng.uniform(-1, 1, c.sampled_state_size)
            assert _radius(upd(0.3, y, xs, p)) <= 1 + RADIUS_TOL, Ts
    # The check is not vacuous: explicit Euler of the same dynamics is unstable past 2 zeta.
    p = controller_params(c, 1e-3)
    assert _radius(eul(0.3, y, rng.uniform(-1, 1, c.sampled_state_size), p)) > 5.0


def test_foh_update_reproduces_a_ramp_exactly():
    """For a ramp input the FOH filter update keeps a = u - zeta1 v and b = v exactly."""
    from symbolic import blocks as B
    zeta, Ts, v = 1e-4, 3e-4, 2.5
    u_prev, u = 1.0, 1.0 + v * Ts
    a, b = u - zeta * v, v                       # the continuous filter's steady state on the ramp
    a1, b1 = B.filter_cascade_foh(ca.DM(a), ca.DM(b), ca.DM(u), ca.DM(u_prev), zeta, zeta, Ts)
    u_next = u + v * Ts
    assert float(a1) == pytest.approx(u_next - zeta * v, rel=1e-12)
    assert float(b1) == pytest.approx(v, rel=1e-12)
    # The held-input (ZOH) update lags: its derivative estimate is biased on the same ramp.
    a0, b0 = B.filter_cascade_zoh(ca.DM(a), ca.DM(b), ca.DM(u), zeta, zeta, Ts)
    assert abs((u_next - float(a0)) / zeta - v) > 0.1 * v


@pytest.mark.slow
def test_sampled_run_tracks_at_1e4(section4, dnismco, cache_dir):
    m = SampledDataSimulator(section4, dnismco, 1e-4, cache_dir=cache_dir).run().metrics
    assert m.constraint_held and max(m.tail_max_abs_e) <= 1e-4


@pytest.mark.slow
def test_deploy_study_short(tmp_path, cache_dir):
    sc = ScenarioParams.section4(T=0.5)
    rows = run_deploy_study(sc, Ts_grid=(1e-4, 2e-3), holds=("foh",), cache_dir=cache_dir)
    assert [r.Ts for r in rows] == [1e-4, 2e-3]
    assert rows[0].status == "ok" and rows[1].status == "constraint"
    assert rows[1].failed_at is not None and rows[1].failed_joint in (1, 2)
    paths = write_deploy_study(rows, tmp_path, scenario=sc)
    assert sorted(p.name for p in paths) == ["deploy.json", "deploy.md", "deploy.png"]
    assert "| foh | 0.002 | constraint at t =" in (tmp_path / "deploy.md").read_text()


def test_largest_ts_within_stops_at_first_failure():
    def row(Ts, tail):
        return DeployRow(Ts=Ts, hold="foh", status="ok" if tail else "constraint",
                         tail_max_abs_e=(tail, tail) if tail else None, max_abs_tau=None, failed_at=None,
                         failed_joint=None, message="", wall_s=0.0)
    rows = [row(1e-5, 3e-5), row(1e-4, 5e-5), row(2e-4, 2e-4), row(3e-4, 5e-5)]
    assert largest_ts_within(rows) == 1e-4
    assert largest_ts_within([row(1e-5, None)]) is None


@pytest.mark.parametrize("kwargs, message", [
    ({"Ts_grid": (0.0,)}, "Ts = 0.0: must be > 0"),
    ({"holds": ("cubic",)}, "hold = 'cubic': must be one of foh, zoh"),
])
def test_deploy_study_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        run_deploy_study(ScenarioParams.section4(T=0.1), **kwargs)


@pytest.mark.slow
def test_deploy_study_for_a_baseline(tmp_path, cache_dir):
    """DSC has no held-input variant: its study runs the FOH update alone."""
    sc = ScenarioParams.section4(T=0.3)
    rows = run_deploy_study(sc, Ts_grid=(1e-4,), cache_dir=cache_dir, controller="dsc")
    assert [(r.hold, r.status) for r in rows] == [("foh", "ok")]
    write_deploy_study(rows, tmp_path, scenario=sc, controller="dsc")
    assert "sampled-data dsc" in (tmp_path / "deploy.md").read_text()
