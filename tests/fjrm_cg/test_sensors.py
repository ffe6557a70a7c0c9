"""Sensors and timing in the sampled-data loop (issue 23 item 5): encoder quantisation, white
noise, a one-sample computation delay, differenced velocities, and the deploy study's sensor part."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import casadi as ca
import numpy as np
import pytest

from fjrm_cg.cli import main
from fjrm_cg.cli.status import EXIT_BAD_INPUT
from fjrm_cg.studies.deploy_study import (DeployRow, SensorRow, coarsest_counts, largest_noise, run_sensor_study, write_deploy_study)
from fjrm_cg.run.sampled import SampledDataSimulator, controller_params, plant_sample_function, plant_substeps
from fjrm_cg.run.sensors import NOISE_BLOCK, NoiseSequence, SensorModel, sensor_function, sensor_runtime_size
from symbolic import ParameterError, ScenarioParams

#: A quantised value divided by its resolution is a whole number up to the division's rounding
#: (|m| eps for |m| < 2^20 counts: 2.3e-10 is generous).
WHOLE_TOL = 1e-9
#: The mean and standard deviation of 40,000 standard normal draws are within 5 sigma of 0 and 1
#: (sigma = 1/sqrt(40000) = 0.005 for the mean, 0.0035 for the deviation).
NORMAL_TOL = 0.025
#: A short run: long enough for a tail (the second half) after the first transient.
SHORT_T = 0.5
TS = 1e-4


def _short():
    return ScenarioParams.section4(T=SHORT_T)


# ---- the record ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    ({"counts_q": (0, 1024)}, "SensorModel.counts_q[0] (joint 1) = 0: must be an integer from 1 to"),
    ({"counts_qm": (1024, 2.5)}, "SensorModel.counts_qm[1] (joint 2) = 2.5: must be an integer from 1 to"),
    ({"counts_q": (1024, 1024), "counts_qm": (1024,)}, "counts_qm: has 1 entries, expected 2"),
    ({"noise_q": -1e-3}, "SensorModel.noise_q = -0.001: must be >= 0"),
    ({"noise_dqm": float("nan")}, "SensorModel.noise_dqm = nan: must be finite"),
    ({"delay": 2}, "SensorModel.delay = 2: must be an integer >= 0 and <= 1"),
    ({"velocity": "filtered"}, "SensorModel.velocity = 'filtered': must be one of: measured, differenced"),
    ({"velocity": "differenced", "noise_dq": 1e-3}, "noise_dq = 0.001: must be 0 with velocity = 'differenced'"),
    ({"seed": -1}, "SensorModel.seed = -1: must be an integer >= 0"),
])
def test_a_bad_sensor_model_names_its_field_and_range(kwargs, message):
    with pytest.raises(ParameterError, match=re.escape(message)):
        SensorModel(**kwargs)


def test_ideal_and_runtime_vector():
    assert SensorModel().ideal and not SensorModel(delay=1).ideal and not SensorModel(noise_q=1e-9).ideal
    assert not SensorModel(velocity="differenced").ideal
    r = SensorModel(counts_q=(4096, 1000), noise_dq=0.5).runtime(2)
    assert r.shape == (sensor_runtime_size(2),)
    assert r[0] == 2 * math.pi / 4096 and r[1] == 2 * math.pi / 1000 and not r[2:4].any()
    assert list(r[4:]) == [0.0, 0.5, 0.0, 0.0]
    with pytest.raises(ParameterError, match="sensors.counts_q: has 2 entries, expected 3"):
        SensorModel(counts_q=(4096, 1000)).runtime(3)


# ---- the measurement ----------------------------------------------------------------------

def test_quantised_measurements_are_multiples_of_the_resolution():
    n, rng = 2, np.random.default_rng(5)
    f = sensor_function(n, "measured")
    r = SensorModel(counts_q=(4096, 1000), counts_qm=(2**20, 7)).runtime(n)
    res_q, res_qm = r[:n], r[n:2 * n]
    for _ in range(200):
        y = rng.uniform(-7, 7, 4 * n)
        m = np.asarray(f(y, np.zeros(4 * n), r)).ravel()
        for meas, true, res in ((m[:n], y[:n], res_q), (m[2 * n:3 * n], y[2 * n:3 * n], res_qm)):
            counts = meas / res
            assert np.all(np.abs(counts - np.round(counts)) <= WHOLE_TOL * np.maximum(1, np.abs(counts)))
            assert np.all(np.abs(meas - true) <= res / 2 * (1 + WHOLE_TOL))
        assert np.array_equal(m[n:2 * n], y[n:2 * n]) and np.array_equal(m[3 * n:], y[3 * n:])


def test_without_encoders_and_noise_the_measurement_is_the_state_exactly():
    n, rng = 3, np.random.default_rng(6)
    y, w = rng.normal(size=4 * n), rng.normal(size=4 * n)
    r = SensorModel().runtime(n)
    assert np.array_equal(np.asarray(sensor_function(n, "measured")(y, w, r)).ravel(), y)
    # noise: the state plus sd times the draw, per signal
    r = SensorModel(noise_q=1e-3, noise_dq=2e-3, noise_qm=3e-3, noise_dqm=4e-3).runtime(n)
    sd = np.repeat([1e-3, 2e-3, 3e-3, 4e-3], n)
    assert np.array_equal(np.asarray(sensor_function(n, "measured")(y, w, r)).ravel(), y + sd * w)


def test_differenced_velocities_are_the_quantised_positions_differenced():
    n, Ts, rng = 2, 1e-4, np.random.default_rng(7)
    f = sensor_function(n, "differenced")
    r = SensorModel(counts_q=(4096,) * n, counts_qm=(8192,) * n, velocity="differenced").runtime(n)
    y, mem = rng.uniform(-1, 1, 4 * n), rng.uniform(-1, 1, 2 * n)
    meas, mem_next = (np.asarray(v).ravel() for v in f(y, np.zeros(4 * n), r, mem, Ts))
    assert np.array_equal(mem_next, np.concatenate([meas[:n], meas[2 * n:3 * n]]))
    assert np.array_equal(meas[n:2 * n], (meas[:n] - mem[:n]) / Ts)
    assert np.array_equal(meas[3 * n:], (meas[2 * n:3 * n] - mem[n:]) / Ts)
    # the plant's velocities are not used
    y2 = y.copy()
    y2[n:2 * n] += 5.0
    assert np.array_equal(np.asarray(f(y2, np.zeros(4 * n), r, mem, Ts)[0]).ravel(), meas)


def test_noise_sequence_is_a_function_of_seed_and_step():
    a = NoiseSequence(3, 8)
    whole = a.rows(0, 3 * NOISE_BLOCK + 17)
    parts = np.concatenate([NoiseSequence(3, 8).rows(k, m) for k, m in
                            ((0, 1000), (1000, NOISE_BLOCK), (1000 + NOISE_BLOCK, 2 * NOISE_BLOCK + 17 - 1000))], axis=1)
    assert whole.shape == (8, 3 * NOISE_BLOCK + 17) and whole.tobytes() == parts.tobytes()
    assert a.rows(NOISE_BLOCK - 2, 5).tobytes() == whole[:, NOISE_BLOCK - 2:NOISE_BLOCK + 3].tobytes()
    assert not np.array_equal(NoiseSequence(4, 8).rows(0, 100), whole[:, :100])
    draws = NoiseSequence(0, 4).rows(0, 10_000).ravel()
    assert abs(draws.mean()) < NORMAL_TOL and abs(draws.std() - 1) < NORMAL_TOL
    with pytest.raises(ParameterError, match="noise seed = -1: must be an integer from 0"):
        NoiseSequence(-1, 4)


# ---- the compiled loop ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def plain(dnismco, cache_dir):
    """The ideal-sensor loop of before, and its run."""
    sim = SampledDataSimulator(_short(), dnismco, TS, cache_dir=cache_dir)
    return sim, sim.run()


def _same_run(a, b) -> bool:
    return (a.y.tobytes() == b.y.tobytes() and a.tau.tobytes() == b.tau.tobytes()
            and dataclasses.replace(a.metrics, wall_s=0, compile_s=0) == dataclasses.replace(b.metrics, wall_s=0,
                                                                                              compile_s=0))


@pytest.mark.slow
def test_an_ideal_sensor_model_is_the_loop_of_before(plain, dnismco, cache_dir):
    sim, ref = plain
    ideal = SampledDataSimulator(_short(), dnismco, TS, cache_dir=cache_dir, sensors=SensorModel(seed=9))
    assert ideal.sensors is None and ideal.library == sim.library
    assert _same_run(ideal.run(), ref)


@pytest.mark.slow
def test_noise_of_sd_zero_gives_exactly_the_noiseless_run(plain, dnismco, cache_dir):
    """The sensor library fed its draws with every sd and resolution 0 reproduces the plain loop
    bit for bit; the same seed reproduces a noisy run byte for byte, another seed does not."""
    _, ref = plain
    noisy = SampledDataSimulator(_short(), dnismco, TS, cache_dir=cache_dir,
                                 sensors=SensorModel(noise_q=1e-5, noise_qm=1e-5, noise_dq=1e-3, seed=3))
    assert _same_run(noisy.with_sensors(SensorModel(seed=3)).run(), ref)
    first, again = noisy.run(), noisy.with_sensors(noisy.sensors).run()
    assert _same_run(first, again) and not _same_run(first, ref)
    other = noisy.with_sensors(dataclasses.replace(noisy.sensors, seed=4)).run()
    assert not np.array_equal(other.tau, first.tau)


@pytest.mark.slow
def test_a_coarser_encoder_and_more_noise_give_larger_tail_errors(dnismco, cache_dir):
    sim = SampledDataSimulator(_short(), dnismco, TS, cache_dir=cache_dir, sensors=SensorModel(counts_q=(2**20,) * 2,
                                                                                               counts_qm=(2**20,) * 2))
    fine = max(sim.run().metrics.tail_max_abs_e)
    coarse = max(sim.with_sensors(SensorModel(counts_q=(256,) * 2, counts_qm=(256,) * 2)).run().metrics.tail_max_abs_e)
    assert coarse > 10 * fine
    quiet = max(sim.with_sensors(SensorModel(noise_q=1e-6, noise_qm=1e-6)).run().metrics.tail_max_abs_e)
    loud = max(sim.with_sensors(SensorModel(noise_q=1e-3, noise_qm=1e-3)).run().metrics.tail_max_abs_e)
    assert loud > quiet
    with pytest.raises(ValueError, match="with_sensors: \\(delay, velocity\\) = \\(1, 'measured'\\)"):
        sim.with_sensors(SensorModel(delay=1))


@pytest.mark.slow
def test_the_delayed_loop_applies_the_previous_samples_torque(plain, dnismco, cache_dir):
    """Along a delayed run, the torque applied over sample k + 1 is the one the controller
    computed at sample k, which is the undelayed step's torque on the same state."""
    sim, _ = plain
    sc = _short()
    n, nx = sc.n, 4 * sc.n + dnismco.sampled_state_size
    delayed = SampledDataSimulator(sc, dnismco, TS, cache_dir=cache_dir, sensors=SensorModel(delay=1))
    p = controller_params(dnismco, TS)
    plant = plant_sample_function(sc, plant_substeps(TS))
    x = delayed.loop.initial_state()
    assert x.shape == (nx + n,) and not x[nx:].any()          # nothing computed before the first sample
    for k in range(30):
        # the undelayed sample step on this state: the torque the controller computes now
        _, mon_now = sim.sample(x[:nx], k * TS, p)
        tau_now = np.asarray(mon_now).ravel()[2 * n:]
        x_next, mon = delayed.loop.step_once(x, k)
        assert np.array_equal(mon[2 * n:3 * n], x[nx:])        # applied: the previous sample's
        assert np.array_equal(x_next[nx:], tau_now)             # kept for the next sample
        y_next = np.asarray(plant(x[:4 * n], x[nx:], k * TS, TS)).ravel()
        assert np.allclose(x_next[:4 * n], y_next, rtol=1e-12, atol=0)   # the plant driven by it
        x = x_next


@pytest.mark.slow
def test_differenced_velocities_in_the_loop_come_from_the_kept_positions(dnismco, cache_dir):
    sc = _short()
    n, nx = sc.n, 4 * sc.n + dnismco.sampled_state_size
    model = SensorModel(counts_q=(4096,) * n, counts_qm=(4096,) * n, velocity="differenced")
    sim = SampledDataSimulator(sc, dnismco, TS, cache_dir=cache_dir, sensors=model)
    x = sim.loop.initial_state()
    res = 2 * math.pi / 4096
    for k in range(20):
        x_next, _ = sim.loop.step_once(x, k)
        mem = x_next[nx:nx + 2 * n]
        counts = mem / res
        assert np.all(np.abs(counts - np.round(counts)) <= WHOLE_TOL * np.maximum(1, np.abs(counts)))
        assert np.all(np.abs(mem - np.concatenate([x[:n], x[2 * n:3 * n]])) <= res / 2 * (1 + WHOLE_TOL))
        x = x_next


# ---- the study ------------------------------------------------------------------------------

def _row(counts, noise, status="ok", tail=1e-5):
    return SensorRow(delay=0, velocity="measured", counts=counts, noise=noise, status=status,
                     tail_max_abs_e=(tail, tail) if status == "ok" else None, max_abs_tau=None, failed_at=None,
                     failed_joint=None, message="")


def test_coarsest_encoder_and_largest_noise_stop_at_the_first_failure():
    rows = [_row(None, 0.0), _row(2**20, 0.0), _row(2**12, 0.0, tail=2e-4), _row(2**8, 0.0, "constraint"),
            _row(2**6, 0.0), _row(None, 1e-6), _row(None, 1e-4, "non-finite"), _row(None, 1e-2)]
    assert coarsest_counts(rows, 0, "measured") == 2**12
    assert coarsest_counts(rows, 0, "measured", bound=True) == 2**20
    assert largest_noise(rows, 0, "measured") == 1e-6
    assert coarsest_counts(rows, 1, "measured") is None
    assert coarsest_counts([_row(2**20, 0.0, "constraint")], 0, "measured") is None


@pytest.mark.slow
def test_sensor_study_short(tmp_path, cache_dir):
    sc = ScenarioParams.section4(T=0.3)
    study = run_sensor_study(sc, counts_grid=(2**20, 16), noise_grid=(1e-6, 0.3), delays=(0, 1),
                             velocities=("measured",), cache_dir=cache_dir)
    assert study.modes == [(0, "measured"), (1, "measured")]
    assert [(r.counts, r.noise) for r in study.rows[:5]] == [(None, 0.0), (2**20, 0.0), (16, 0.0), (None, 1e-6),
                                                             (None, 0.3)]
    # 16 counts/rev is a resolution of 0.39 rad, and 0.3 rad of noise: both past ka = 0.1 rad
    for d in (0, 1):
        assert study.coarsest(d, "measured") == 2**20 and study.largest(d, "measured") == 1e-6
    ts_row = DeployRow(Ts=1e-4, hold="foh", status="ok", tail_max_abs_e=(1e-5, 1e-5), max_abs_tau=(1.0, 1.0),
                       failed_at=None, failed_joint=None, message="", wall_s=0.0)
    paths = write_deploy_study([ts_row], tmp_path, scenario=sc, sensors=study)
    assert "sensors.png" in [p.name for p in paths]
    text = (tmp_path / "deploy.md").read_text()
    assert "## Sensors and timing (Ts = 0.0001 s, hold `foh`, noise seed 1)" in text
    assert "| 0 | measured | 1,048,576 | 1e-06 |" in text
    data = json.loads((tmp_path / "deploy.json").read_text())
    assert data["sensors"]["summary"][1] == {"delay": 1, "velocity": "measured", "coarsest_counts_below_ka": 2**20,
                                             "largest_noise_below_ka": 1e-6,
                                             "coarsest_counts_within_bound": study.coarsest(1, "measured", bound=True),
                                             "largest_noise_within_bound": study.largest(1, "measured", bound=True)}


@pytest.mark.parametrize("argv, expected", [
    (["--counts", "0"], "argument --counts: 0 is out of range: an integer from 1 to"),
    (["--counts", "1.5"], "argument --counts: '1.5' is not an integer"),
    (["--noise=-1e-3"], "argument --noise: '-1e-3' must be a finite number > 0"),
    (["--delay", "2"], "argument --delay: invalid choice: 2"),
    (["--velocity", "filtered"], "argument --velocity: invalid choice: 'filtered'"),
    (["--seed", "-1"], "argument --seed: -1 is out of range"),
    (["--sensor-Ts", "0"], "argument --sensor-Ts: '0' must be a finite number > 0"),
    (["--counts", *["1024"] * 65], "--counts: 65 values, at most 64 allowed"),
    (["--T", "0.1", "--sensor-Ts", "0.5"], "--sensor-Ts: 0.5 s over T = 0.1 s: must be <= T"),
])
def test_bad_sensor_options_are_one_line_exit_2(argv, expected, tmp_path, capsys):
    try:
        status = main(["deploy-study", *argv, "--out", str(tmp_path / "o"), "--quiet"])
    except SystemExit as exc:       # argparse's own errors leave through parser.exit
        status = exc.code
    assert status == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_simulate_runs_the_sampled_loop_with_its_sensors(tmp_path, cache_dir, capsys):
    """issue 30 item 6: no command gave the sampled-data loop with sensors as a trajectory and
    figures; simulate --sampled does."""
    import json

    from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, main
    out = tmp_path / "s"
    assert main(["simulate", "--sampled", "--counts", "16384", "--velocity", "differenced", "--T", "0.2",
                 "--cache", str(cache_dir), "--out", str(out), "--quiet", "--no-figures"]) == EXIT_OK
    printed = capsys.readouterr().out
    assert "the sampled-data loop at Ts = 0.0001 s with 16,384 counts/rev" in printed and "differenced" in printed
    # no split: the controller saw the measurements, the terms of the recorded state would not sum to its torque
    assert "torque terms not split: the controller saw the sensors' measurements" in printed
    record = json.loads((out / "metrics.json").read_text())
    assert record["passed"] and (out / "trajectory.csv").is_file() and "torque_split" not in record
    assert main(["simulate", "--noise", "1e-5", "--T", "0.2", "--out", str(tmp_path / "x"), "--quiet"]) == EXIT_BAD_INPUT
    assert "--noise describe the sensors of the sampled-data loop; add --sampled" in capsys.readouterr().err


def test_tune_runs_the_sampled_loop_when_ts_is_coarser_than_dt():
    """issue 30 item 3: tune --sampled is the default whenever the scenario's Ts is coarser than
    its simulation step; --continuous and --sampled choose either."""
    import argparse
    import dataclasses

    from fjrm_cg.cli.tune import _scoring
    from fjrm_cg.studies.tune import ContinuousScoring, SampledScoring
    from symbolic import ScenarioParams
    args = dict(counts=None, noise=None, delay=0, velocity=None, sensor_seed=0)
    s4 = ScenarioParams.section4()
    coarse = dataclasses.replace(s4, Ts=1e-3)
    assert isinstance(_scoring(argparse.Namespace(sampled=None, **args), coarse), SampledScoring)
    assert isinstance(_scoring(argparse.Namespace(sampled=None, **args), s4), ContinuousScoring)
    assert isinstance(_scoring(argparse.Namespace(sampled=False, **args), coarse), ContinuousScoring)
    assert isinstance(_scoring(argparse.Namespace(sampled=True, **args), s4), SampledScoring)


@pytest.mark.parametrize("options, counts_q, counts_qm, velocity", [
    ({}, (4096,) * 2, None, "differenced"),                                 # the declaration
    ({"counts": 65536}, (65536,) * 2, (65536,) * 2, "differenced"),         # an option replaces its part
    ({"velocity": "measured"}, (4096,) * 2, None, "measured"),
])
def test_the_declared_sensors_are_the_sampled_loops_default(options, counts_q, counts_qm, velocity):
    """The scenario's [sensors] (its encoders' counts, its velocity mode) are the sensors of the
    sampled-data loop of simulate and tune unless an option says otherwise: an SO-101's 12-bit
    encoders were ignored without --counts."""
    import argparse

    from fjrm_cg.cli.sensor_options import sensor_model
    from symbolic import SensorParams
    args = argparse.Namespace(**{**dict(counts=None, noise=None, delay=0, velocity=None, sensor_seed=0), **options})
    declared = SensorParams(counts_link=(4096, 4096), velocity="differenced")
    m = sensor_model(args, 2, "tune", sampled=True, declared=declared)
    assert (m.counts_q, m.counts_qm, m.velocity) == (counts_q, counts_qm, velocity)


def test_sensor_variants_change_one_factor_at_a_time():
    """issue 30 item 3: the variants a robust tune runs beside the declared sensors."""
    from fjrm_cg.run.sensors import SensorModel, sensor_variants
    base = SensorModel(counts_q=(16384,) * 2, counts_qm=(16384,) * 2, noise_q=1e-5, noise_qm=1e-5)
    variants = sensor_variants(base)
    assert [v.counts_q[0] for v in variants] == [4096, 65536, 16384, 16384, 16384]
    assert [(v.delay, v.velocity) for v in variants[2:4]] == [(1, "measured"), (0, "differenced")]
    assert not variants[4].noisy
    ideal = sensor_variants(None)
    assert [(v.delay, v.velocity) for v in ideal] == [(1, "measured"), (0, "differenced")]


@pytest.mark.slow
def test_gains_tuned_over_sensor_variants_hold_the_constraint_under_each(tmp_path, cache_dir):
    """issue 30 item 3, the test on one arm: Section 4 (2 s) tuned in the sampled-data loop with
    16-bit encoders and every variant (14 and 18 bits, a one-sample delay, differenced
    velocities): the tuned gains hold the constraint under all five."""
    import dataclasses
    import json

    from fjrm_cg.cli import EXIT_OK, main
    from fjrm_cg.io.scenario_file import builtin_scenario, scenario_text
    path = tmp_path / "s4.toml"
    path.write_text(scenario_text(dataclasses.replace(builtin_scenario("section4"), T=2.0)))
    out = tmp_path / "t"
    assert main(["tune", "--scenario", str(path), "--sampled", "--counts", "65536", "--sensor-variants",
                 "--plants", "0", "--evaluations", "4", "--no-figures", "--quiet", "--cache", str(cache_dir),
                 "--out", str(out)]) == EXIT_OK
    record = json.loads((out / "tune.json").read_text())
    assert record["passed"] and len(record["scores"]) == 5
    assert all(s["status"] == "ok" for s in record["scores"]), record["scores"]
    assert "4,096" not in record["scores"][1]["plant"] and "16,384 counts/rev" in record["scores"][1]["plant"]
