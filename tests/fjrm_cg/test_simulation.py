"""The compiled closed-loop simulation of Section 4."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fjrm_cg import ConstraintViolation, Divergence, Simulator, build_controller
from fjrm_cg.report.figures import figure_filename, figure_specs
from symbolic import ScenarioParams

#: The paper's Fig 12 reports steady errors of order 1e-4 rad; the test asks at most this (README "Findings at a glance").
TAIL_ERROR_BOUND = 1e-4
#: Runtime and compiled-in plant parameters: same closed loop up to rounding, held to the
#: 1e-9 relative bound the C cross-check uses for closed loops.
UNCERTAIN_RTOL = 1e-9
#: Halving dt may change tail_max_abs_e by less than this fraction (docs/verification.md "Verification in the test suite").
DT_CONVERGENCE = 0.05


@pytest.mark.slow
def test_section4_run_tracks_within_bounds(section4_run):
    m = section4_run.metrics
    assert m.constraint_held
    assert m.steps == 100_000 and m.dt == 1e-4 and m.T == 10.0
    assert max(m.tail_max_abs_e) <= TAIL_ERROR_BOUND, m.tail_max_abs_e
    # The error starts at e(0) = 0.02 rad and the tail is far below it: tracking happened.
    assert m.max_abs_e == pytest.approx((0.02, 0.02))
    assert all(0 < rms <= mx for rms, mx in zip(m.tail_rms_e, m.tail_max_abs_e))


@pytest.mark.slow
def test_halving_dt_changes_tail_error_little(section4_run, section4_run_half_dt):
    a = np.array(section4_run.metrics.tail_max_abs_e)
    b = np.array(section4_run_half_dt.metrics.tail_max_abs_e)
    assert np.all(np.abs(a - b) / b < DT_CONVERGENCE), (a, b)


@pytest.mark.slow
def test_recorded_rows_every_millisecond(section4_run):
    r = section4_run
    assert r.t.size == 10_001
    np.testing.assert_allclose(np.diff(r.t), 1e-3, rtol=1e-9)
    assert r.y.shape == (10_001, 8) and r.tau.shape == (10_001, 2)
    # Recorded initial row is the scenario's initial state, and the reference is 0.3 sin 2t.
    np.testing.assert_array_equal(r.y[0], ScenarioParams.section4().initial.vector)
    np.testing.assert_allclose(r.qd[:, 0], 0.3 * np.sin(2 * r.t), atol=1e-15)


@pytest.mark.slow
def test_three_link_instance_simulates(three_link_run):
    m = three_link_run.metrics
    assert three_link_run.y.shape[1] == 12
    assert m.constraint_held
    assert len(m.tail_max_abs_e) == 3 and max(m.tail_max_abs_e) < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("stop_at_constraint, error, kind", [
    (True, ConstraintViolation, "constraint"),
    (False, Divergence, "non-finite"),
])
def test_unstable_run_stops_with_time_and_joint(cache_dir, stop_at_constraint, error, kind):
    """dt = 1e-3 s is outside RK4's stability region for zeta = 1e-4 s: the run blows up."""
    sc = ScenarioParams.section4(T=1.0, dt=1e-3)
    sim = Simulator(sc, build_controller("dnismco", sc), cache_dir=cache_dir)
    with pytest.raises(error) as info:
        sim.run(stop_at_constraint=stop_at_constraint)
    assert info.value.kind == kind
    assert info.value.joint in (1, 2)
    assert 0 < info.value.time < 1.0
    assert f"t = {info.value.time:.6g} s" in str(info.value)
    assert f"joint {info.value.joint}" in str(info.value) or f"e_{info.value.joint}" in str(info.value)


@pytest.mark.slow
def test_uncertain_simulator_matches_compiled_in_plant(cache_dir):
    """Runtime plant and disturbance parameters give the same run as constants compiled in."""
    from fjrm_cg.studies.sweep import sample_scenarios
    sc = dataclasses.replace(sample_scenarios(1, seed=11)[0], T=1.0)
    ctrl = build_controller("dnismco", sc)
    a = Simulator(sc, ctrl, cache_dir=cache_dir).run()
    b = Simulator(sc, ctrl, cache_dir=cache_dir, uncertain=True).run()
    # Folding constants or not changes the operation order, so results differ by rounding
    # (observed 9e-12 after 10,000 steps); the closed-loop bound of the C cross-check applies.
    scale = np.abs(a.y).max(axis=0)
    assert np.all(np.abs(b.y - a.y).max(axis=0) <= UNCERTAIN_RTOL * scale)
    assert b.metrics.tail_max_abs_e == pytest.approx(a.metrics.tail_max_abs_e, rel=1e-9)
    # A second sample reuses the same library.
    other = dataclasses.replace(sample_scenarios(2, seed=11)[1], T=1.0)
    assert Simulator(other, ctrl, cache_dir=cache_dir, uncertain=True).library == \
        Simulator(sc, ctrl, cache_dir=cache_dir, uncertain=True).library


@pytest.mark.slow
def test_batched_sweep_equals_the_per_run_path(cache_dir):
    """A batch rebinds one simulator to each sample's plant (issue 13): the same rows as a
    simulator built for every sample."""
    from fjrm_cg.studies.sweep import run_sweep
    batched = run_sweep(["dnismco"], 4, 3, T=0.3, cache_dir=cache_dir, batch_size=4)
    single = run_sweep(["dnismco"], 4, 3, T=0.3, cache_dir=cache_dir, batch_size=1)
    assert batched == single and len({r.masses for r in batched}) == 4


def test_rebinding_refuses_a_different_structure(cache_dir):
    import dataclasses
    from fjrm_cg.studies.sweep import sample_scenarios
    sc = sample_scenarios(1, 0, T=0.2)[0]
    sim = Simulator(sc, build_controller("dnismco", sc), cache_dir=cache_dir, uncertain=True)
    with pytest.raises(ValueError, match="more than the loop's runtime inputs"):
        sim.for_plant(dataclasses.replace(sc, T=0.4))


@pytest.mark.parametrize("n", [2, 3, 6])
def test_figure_names_follow_one_rule_for_every_n(n):
    # figNN.png for the paper's Figs 3-10 (joints 1-2), figNN_jointJ.png beyond, NN the quantity's joint-1 figure
    specs = figure_specs(n)
    assert [s.filename for s in specs[:8]] == [f"fig{k:02d}.png" for k in range(3, 11)]
    first = {"position": 3, "position_error": 5, "velocity_error": 7, "torque": 9}
    assert [(s.filename, s.joint) for s in specs[8:]] == [
        (f"fig{first[s.quantity]:02d}_joint{s.joint}.png", s.joint) for s in specs[8:]]
    assert sorted(s.joint for s in specs[8:]) == sorted(list(range(3, n + 1)) * 4)
    assert len({s.filename for s in specs}) == 4 * n and figure_filename(12) == "fig12.png"
