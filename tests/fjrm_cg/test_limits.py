"""Actuator limits through the simulators and the generated C (issue 22 item 1): the plant's
input saturated, time saturated reported, the sampled step's slew limit, the C step's LIMITED
status bit (its crosscheck at 0 ulp is tests/fjrm_cg/test_crosscheck.py's on a limited scenario)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from codegen.spec import LIMITED
from fjrm_cg import Simulator, build_controller
from fjrm_cg.studies.cmodule import build_controller_module, generate_controller_module
from fjrm_cg.run.sampled import SampledDataSimulator, controller_params
from symbolic import ScenarioParams
from symbolic.params import ActuatorParams

#: Section 4's first torque is 9161 N m: these limits bind at the start, not in the tail.
LIMIT = (3000.0, 2500.0)
#: A slew limit that binds in the first samples [N m/s].
RATE = (5e6, 5e6)
#: Relative room for the rounding of the comparisons (min/max themselves are exact).
ROUNDING = 1e-12


def _limited(T: float = 0.5, **act) -> ScenarioParams:
    return dataclasses.replace(ScenarioParams.section4(T=T), actuators=ActuatorParams(torque_limit=LIMIT, **act))


@pytest.mark.parametrize("controller", ["dnismco", "dsc"])
def test_the_plant_never_gets_more_than_the_limit(controller, cache_dir):
    sc = _limited()
    m = Simulator(sc, build_controller(controller, sc), cache_dir=cache_dir).run(
        stop_at_constraint=False).metrics
    assert all(t <= L for t, L in zip(m.max_abs_tau, LIMIT))
    assert all(s > 0 for s in m.saturated_s)
    if controller == "dnismco":       # DSC has no anti-windup and no limit in its design: it stays there
        assert m.tail_saturated_s == (0.0, 0.0)
    free = ScenarioParams.section4(T=0.5)
    assert Simulator(free, build_controller(controller, free), cache_dir=cache_dir).run(
        stop_at_constraint=False).metrics.saturated_s is None


def test_sampled_step_keeps_to_the_slew_limit(cache_dir):
    sc = _limited(T=0.05, torque_rate_limit=RATE)
    c = build_controller("dnismco", sc)
    trace = SampledDataSimulator(sc, c, sc.Ts, cache_dir=cache_dir).run()
    rate = np.abs(np.diff(trace.tau, axis=0)).max(axis=0) / (trace.t[1] - trace.t[0])
    # the recorded rows are 1 ms apart: 10 samples of at most R Ts each
    assert np.all(rate <= np.array(RATE) * (1 + ROUNDING))
    assert np.all(np.abs(trace.tau) <= np.array(LIMIT) * (1 + ROUNDING))
    assert trace.metrics.max_rate_tau_per_s is not None


@pytest.fixture(scope="module")
def limited_module(tmp_path_factory):
    sc = _limited(torque_rate_limit=RATE)
    c = build_controller("dnismco", sc)
    root = tmp_path_factory.mktemp("limited")
    src = generate_controller_module(c, sc, root / "src")
    built = build_controller_module(src, root / "build", prefix="fjrm_dnismco")
    return sc, c, src, built.ctypes()


def test_c_step_raises_the_limited_bit_and_saturates(limited_module):
    sc, c, src, mod = limited_module
    header = (src / "fjrm_dnismco.h").read_text()
    assert f"#define FJRM_DNISMCO_LIMITED {LIMITED}" in header
    assert "FJRM_DNISMCO_P_TAU_MAX" in header and "FJRM_DNISMCO_P_TAU_RATE_MAX" in header
    p = controller_params(c, sc.Ts)
    y = np.array(sc.initial.vector)
    xs = mod.init(0.0, y, p)
    u = np.zeros(2)
    status = mod.step_raw(0.0, y, xs.copy(), p, u)
    assert status == LIMITED, mod.status_string(status)
    assert "limited" in mod.status_string(status)
    # from no torque, the first sample may rise by R Ts at most
    np.testing.assert_array_equal(np.abs(u), np.array(RATE) * sc.Ts)
    u2, _ = mod.step(0.0, y, xs, p)     # the wrapper takes the flag for a success
    np.testing.assert_array_equal(u2, u)


def test_a_limit_lowered_at_run_time_holds_from_the_next_call(limited_module):
    """issue 32 item 1: the C step at its limits for 50 samples, then the limit cut to a tenth
    (p is the caller's at every call): the next output is within the new limit, although the
    previous torque, which the slew window starts from, is far outside it."""
    sc, c, _, mod = limited_module
    p = controller_params(c, sc.Ts)
    y = np.array(sc.initial.vector)
    xs = mod.init(0.0, y, p)
    for k in range(50):
        u, xs = mod.step(k * sc.Ts, y, xs, p)
    assert np.all(np.abs(u) > np.array(LIMIT) / 10)
    low = p.copy()
    off = mod.param_index("torque_limit")
    low[off:off + 2] = np.array(LIMIT) / 10
    u, _ = mod.step(50 * sc.Ts, y, xs, low)
    assert np.all(np.abs(u) <= np.array(LIMIT) / 10), u


def test_unlimited_module_has_no_limited_bit(tmp_path):
    sc = ScenarioParams.section4()
    src = generate_controller_module(build_controller("dnismco", sc), sc, tmp_path / "src")
    assert "LIMITED" not in (src / "fjrm_dnismco.h").read_text()


@pytest.mark.slow
def test_limited_module_matches_casadi_at_0_ulp(tmp_path, cache_dir):
    """The C step saturates and slew-limits as the CasADi step does: pointwise and in the closed
    loop (C API and the demo).  (The sampled-vs-continuous record is a 10 s run's criterion; the
    continuous-time run has no slew limit, so on this short, slew-limited start it differs.)"""
    from fjrm_cg.studies.crosscheck import run_crosscheck
    sc = _limited(T=0.2, torque_rate_limit=RATE)
    records = [r for r in run_crosscheck(build_controller("dnismco", sc), sc, work=tmp_path, count=500,
                                         cache_dir=cache_dir, full_horizon=0.2) if "continuous" not in r.name]
    assert len(records) == 11 and all(r.passed and r.max_ulp == 0 for r in records), \
        [r.as_dict() for r in records if not r.passed]


@pytest.mark.slow
def test_limited_fmus_replay_and_co_simulate(tmp_path, capsys):
    """The controller FMU of a limited controller, with the reference at run time (fmu's default:
    q_d, dq_d, ddq_d inputs the master feeds): its LIMITED steps are successes in the replay
    against the C API (which once raised on status 16 at sample 0) and in the two-FMU loop."""
    pytest.importorskip("fmpy")
    from fjrm_cg.cli import EXIT_OK, main
    from fjrm_cg.io.scenario_file import scenario_text
    path = tmp_path / "limited.toml"
    path.write_text(scenario_text(_limited(T=0.2)))
    assert main(["fmu", "--scenario", str(path), "--out", str(tmp_path / "f"), "--quiet"]) == EXIT_OK
    out = capsys.readouterr().out
    assert "controller FMU vs C API" in out and out.count("PASS") >= 5 and "FAIL" not in out
    import zipfile
    with zipfile.ZipFile(tmp_path / "f" / "fjrm_dnismco.fmu") as z:
        description = z.read("modelDescription.xml").decode()
    for name in ("q_d.joint1", "dq_d.joint2", "ddq_d.joint1", "tau.joint2"):
        assert f'name="{name}"' in description, name


#: The fuzz harness's calls on the limited module (issue 32: at least 1e6, about 2 s here).
FUZZ_CALLS = 1_000_000
#: The factor one random state in four is scaled by: histories (tau_prev) far past the limits.
WIDE_STATE = 1e4


def _fuzz(spec, src, tmp_path, iterations: int) -> tuple[int, dict[str, str], str]:
    """The seeded fuzz harness (codegen.harness) on ``spec``'s module in ``src``: (exit code,
    the printed counts, stdout)."""
    import subprocess

    from codegen import OPT_FLAGS, STRICT_FLAGS
    from codegen.harness import fuzz_harness_source
    harness = tmp_path / "fuzz.c"
    harness.write_text(fuzz_harness_source(spec, iterations=iterations, seed=11, t_range=(0.0, 0.05),
                                           ranges=[(-0.06, 0.06), (-1.0, 1.0), (-1.0, 1.0), (-5.0, 5.0)],
                                           wide_state=WIDE_STATE))
    exe = tmp_path / "fuzz"
    subprocess.run(["gcc", *STRICT_FLAGS, *OPT_FLAGS, "-I", str(src), str(harness), str(src / "fjrm_dnismco.c"),
                    str(src / "fjrm_dnismco_kernels.c"), "-o", str(exe), "-lm"], check=True, capture_output=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    return proc.returncode, dict(kv.split("=") for kv in proc.stdout.split() if "=" in kv), proc.stdout


def test_fuzz_harness_never_sees_a_torque_over_the_limit(limited_module, tmp_path):
    """issue 32 item 1: 1e6 seeded calls (NaN/Inf/huge inputs, every call's limits other, one
    random state in eight with its history scaled by 1e4: previous torques far past the limit)
    on a slew- and torque-limited module: no success returns |tau_i| > torque_limit_i (the
    harness checks every one against the call's p; 25,332 of 200,000 were over it before the
    fix), the LIMITED flag only with OK, every error with nothing written, and step_prepared
    equal to step, the flag included."""
    from fjrm_cg.studies.cmodule import controller_module_spec
    sc, c, src, _ = limited_module
    spec = controller_module_spec(c, sc)
    assert spec.output_bound == "torque_limit"
    code, counts, out = _fuzz(spec, src, tmp_path, FUZZ_CALLS)
    assert code == 0 and counts["failures"] == "0" and counts["over_bound"] == "0", out
    # every success was checked; the slew limit from random previous torques binds in nearly all
    assert int(counts["bounded"]) == int(counts["status0"]) > FUZZ_CALLS // 2, counts
    assert 100 < int(counts["limited"]) <= int(counts["status0"]), counts


def test_fuzz_harness_catches_an_output_over_its_bound(limited_module, tmp_path):
    """The harness's bound check can fail: named against a bound the torques exceed (ka, 0.1 rad)."""
    from fjrm_cg.studies.cmodule import controller_module_spec
    sc, c, src, _ = limited_module
    spec = dataclasses.replace(controller_module_spec(c, sc), output_bound="ka")
    code, counts, out = _fuzz(spec, src, tmp_path, 2_000)
    assert code == 1 and int(counts["over_bound"]) > 0 and "over its bound" in out, out


#: Histories, limits and rates of the property test (seeded): a tenth of the previous torques
#: in range, the rest up to 1e6 times the limit or +-1e308.
PROPERTY_POINTS = 20_000
PROPERTY_SEED = 3201


def test_limited_step_keeps_every_output_within_the_limit_in_force(limit_property):
    """issue 32 item 1, the property over limits, rates and histories (the CasADi step the C is
    generated from, at 0 ulp): |tau_i| <= L_i for every point; the step moves at most R Ts from
    the previous torque clipped into the limit; a previous torque in range and a command in its
    window pass unchanged."""
    tau, prev, L, R, Ts, unlimited, passed = limit_property
    assert np.all(np.abs(tau) <= L), np.max(np.abs(tau) / L)
    window = np.clip(prev, -L, L)
    # the window's ends prev +- R Ts are rounded on the grid of numbers up to L: an ulp of L each,
    # and one more for the difference taken here
    assert np.all(np.abs(tau - window) <= R * Ts + 2 * np.spacing(L))
    np.testing.assert_array_equal(passed, unlimited)


@pytest.fixture(scope="module")
def limit_property():
    """The limited step at PROPERTY_POINTS seeded points: (tau, tau_prev, L, R, Ts, the command
    of the same step with limits so wide that they never bind, the output of the same step with
    L over the command and tau_prev within 0.9 R Ts of it), each (n, points)."""
    sc = _limited(torque_rate_limit=RATE)
    c = build_controller("dnismco", sc)
    par = c.require_parametric()
    p0 = np.array(controller_params(c, sc.Ts))
    names = [name for name, _ in par.params.blocks]
    sizes = dict(par.params.blocks)
    off = {name: sum(sizes[k] for k in names[:names.index(name)]) for name in names}
    n, rng = sc.n, np.random.default_rng(PROPERTY_SEED)
    y = np.array(sc.initial.vector)
    xs0 = np.array(par.init_sampled(0.0, y, p0)).ravel()
    P = np.repeat(p0[:, None], PROPERTY_POINTS, axis=1)
    L = rng.uniform(1.0, 5000.0, (n, PROPERTY_POINTS))
    R = 10.0 ** rng.uniform(2, 8, (n, PROPERTY_POINTS))
    P[off["torque_limit"]:off["torque_limit"] + n] = L
    P[off["torque_rate_limit"]:off["torque_rate_limit"] + n] = R
    X = np.repeat(xs0[:, None], PROPERTY_POINTS, axis=1)
    X[:-n] += rng.uniform(-0.05, 0.05, X[:-n].shape)
    prev = L * np.where(rng.uniform(size=L.shape) < 0.1, rng.uniform(-1, 1, L.shape),
                        rng.choice([-1, 1], L.shape) * 10.0 ** rng.uniform(0, 6, L.shape))
    prev[:, ::97] = -1e308
    prev[:, 1::97] = 1e308
    X[-n:] = prev
    Y = np.repeat(y[:, None], PROPERTY_POINTS, axis=1) + rng.uniform(-0.05, 0.05, (y.size, PROPERTY_POINTS))
    fm = c.step_function().map(PROPERTY_POINTS)
    tau = np.array(fm(0.0, Y, X, P)[0])
    wide = P.copy()
    wide[off["torque_limit"]:off["torque_limit"] + n] = 1e300
    wide[off["torque_rate_limit"]:off["torque_rate_limit"] + n] = 1e300
    unlimited = np.array(fm(0.0, Y, X, wide)[0])
    fits = P.copy()
    fits[off["torque_limit"]:off["torque_limit"] + n] = 2 * np.abs(unlimited) + 1
    X[-n:] = unlimited + R * sc.Ts * rng.uniform(-0.9, 0.9, L.shape)
    passed = np.array(fm(0.0, Y, X, fits)[0])
    return tau, prev, L, R, sc.Ts, unlimited, passed


@pytest.mark.slow
def test_float_study_of_a_limited_controller(tmp_path, capsys):
    """The float cross-check on a limited controller: the LIMITED flag with OK counts as a
    computed point (it crashed with no point left), and a scenario whose double controller
    itself breaks the constraint exits 3 with one line, not a traceback."""
    from pathlib import Path

    from fjrm_cg.cli import main
    from fjrm_cg.studies.float_study import float_pointwise
    sc = _limited(torque_rate_limit=RATE)
    r = float_pointwise(build_controller("dnismco", sc), sc, tmp_path / "fp", count=200)
    assert r.count == 200 and np.isfinite(r.tau_max) and r.statuses_differ <= 2, r
    quanser = Path(__file__).resolve().parents[2] / "examples" / "quanser_like.toml"    # the paper's gains fail on it
    rc = main(["crosscheck", "--scenario", str(quanser), "--real", "float", "--count", "50", "--float-ts", "1e-4",
               "--T", "0.2", "--out", str(tmp_path / "x"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 3 and "the double controller's demo stopped" in err and "Traceback" not in err, err
