"""The generated C against the CasADi Functions: pointwise, closed loop, demo, sampled vs continuous."""

from __future__ import annotations

import csv
import json
import subprocess

import numpy as np
import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from fjrm_cg.studies.crosscheck import (LOOP_RTOL, POINTWISE_RTOL, closed_loop_checks, pointwise_checks,
                                random_points, sampled_vs_continuous_check)
from fjrm_cg.run.demo_run import read_demo_csv
from fjrm_cg.io.outputs import trajectory_columns
from verification.compare import compare_arrays, ulp_distance


@pytest.fixture(scope="session")
def pointwise(dnismco, section4, module_build):
    return pointwise_checks(dnismco, section4, module_build, count=10_000)


@pytest.fixture(scope="session")
def closed_loop(dnismco, section4, module_build):
    return closed_loop_checks(dnismco, section4, module_build)


@pytest.mark.slow
def test_pointwise_10000_points_agree(pointwise):
    assert len(pointwise) == 4
    for r in pointwise:
        assert r.passed and r.max_rel <= POINTWISE_RTOL, r
        assert "10000 seeded random" in r.method


@pytest.mark.slow
def test_closed_loop_and_demo_agree(closed_loop):
    names = [r.name for r in closed_loop]
    assert names == ["closed loop q: C API vs CasADi step", "closed loop qm: C API vs CasADi step",
                     "closed loop tau: C API vs CasADi step", "demo CSV q: C demo vs CasADi step",
                     "demo CSV qm: C demo vs CasADi step", "demo CSV tau: C demo vs CasADi step",
                     "demo CSV e: C demo vs q - q_d(t) of the CasADi loop"]
    for r in closed_loop:
        assert r.passed and r.max_rel <= LOOP_RTOL, r


@pytest.mark.slow
def test_sampled_at_1e4_within_10_percent_of_continuous(dnismco, section4, cache_dir):
    r = sampled_vs_continuous_check(dnismco, section4, cache_dir=cache_dir)
    assert r.passed, r


def test_pointwise_comparison_detects_a_perturbed_parameter(dnismco, section4, module_build):
    """The C step with Ts perturbed by 1e-9 relative differs beyond the tolerance."""
    (t, y, xs, p), = random_points(dnismco, section4, 1, seed=5)
    f_ref = np.asarray(module_build.built.external("step")(t, y, xs, p)[1]).ravel()
    bad = p.copy()
    bad[dnismco.parametric.params.slice("Ts")] *= 1 + 1e-9
    _, xn = module_build.module.step(t, y, xs, bad)
    assert not compare_arrays("x", "m", xn, f_ref, rtol=POINTWISE_RTOL).passed


def test_ulp_distance():
    a = np.array([1.0, -1.0, 0.0, 1e-300])
    b = np.nextafter(a, np.inf)
    np.testing.assert_array_equal(ulp_distance(a, b), [1, 1, 1, 1])
    assert ulp_distance(np.array([-0.0]), np.array([0.0]))[0] == 0
    assert ulp_distance(np.array([1.0]), np.array([1.0 + 2 ** -50]))[0] == 4


def test_random_points_are_inside_the_operating_region(dnismco, section4):
    pts = random_points(dnismco, section4, 200, seed=1)
    par = dnismco.parametric
    for t, y, xs, p in pts:
        ka = p[par.params.slice("ka")]
        qd = 0.3 * np.sin(2 * t)
        assert np.all(np.abs(y[:2] - qd) < ka)
        assert 1e-5 <= p[par.params.slice("Ts")][0] <= 1e-3
        assert np.all(p[par.params.slice("zeta1")] > 0)


@pytest.mark.slow
def test_crosscheck_cli_writes_records(tmp_path, cache_dir, capsys):
    out = tmp_path / "xc"
    rc = main(["crosscheck", "--out", str(out), "--count", "200", "--T", "1", "--cache", str(cache_dir)])
    data = json.loads((out / "crosscheck.json").read_text())
    assert rc == EXIT_OK
    assert len(data["checks"]) == 12
    for rec in data["checks"]:
        assert set(rec) >= {"name", "max_abs", "max_rel", "max_ulp", "passed"}
        assert rec["passed"] is True
    assert "PASS  pointwise torque" in capsys.readouterr().out


@pytest.mark.slow
def test_crosscheck_of_the_module_a_user_ships(tmp_path, cache_dir, capsys):
    """--module DIR: the shipped folder is compared byte for byte with the generation the checks
    run; an edited module fails before any check, and crosscheck.json records which module."""
    shipped = tmp_path / "shipped"
    assert main(["codegen", "--out", str(shipped)]) == EXIT_OK
    out = tmp_path / "xc"
    args = ["crosscheck", "--module", str(shipped), "--count", "50", "--T", "0.2", "--cache", str(cache_dir)]
    assert main([*args, "--out", str(out)]) == EXIT_OK
    data = json.loads((out / "crosscheck.json").read_text())
    assert data["module"]["matches"] is True and data["module"]["path"] == str(shipped.resolve())
    assert "PASS  --module" in capsys.readouterr().out
    text = (shipped / "fjrm_dnismco.c").read_text()
    (shipped / "fjrm_dnismco.c").write_text(text + "/* a hand edit */\n")
    assert main([*args, "--out", str(tmp_path / "xc2")]) == EXIT_FAILED
    data = json.loads((tmp_path / "xc2" / "crosscheck.json").read_text())
    assert data["passed"] is False and data["module"]["differs"] == ["fjrm_dnismco.c"] and data["checks"] == []
    assert main([*args[:2], str(tmp_path / "none"), *args[3:], "--out", str(tmp_path / "xc3")]) == EXIT_BAD_INPUT
    dsc = tmp_path / "dsc"
    assert main(["codegen", "--controller", "dsc", "--out", str(dsc)]) == EXIT_OK
    capsys.readouterr()
    assert main([*args[:2], str(dsc), *args[3:], "--out", str(tmp_path / "xc4")]) == EXIT_BAD_INPUT
    assert "prefix 'fjrm_dsc', not 'fjrm_dnismco'; name its controller with --controller" in capsys.readouterr().err


@pytest.mark.slow
def test_codegen_check_cli(tmp_path, capsys):
    assert main(["codegen", "--check"]) == EXIT_OK
    out = tmp_path / "gen"
    assert main(["codegen", "--out", str(out)]) == EXIT_OK
    (out / "Makefile").write_text("changed\n")
    assert main(["codegen", "--check", "--out", str(out)]) == EXIT_FAILED
    assert "differs from a fresh generation in: Makefile" in capsys.readouterr().err
    # a folder with no module is a wrong argument (exit 2), not a module that differs
    assert main(["codegen", "--check", "--out", str(tmp_path / "missing")]) == EXIT_BAD_INPUT


def test_codegen_refuses_a_folder_of_other_files(tmp_path, capsys):
    """An embedded engineer's firmware folder: codegen must not overwrite its Makefile."""
    fw = tmp_path / "fw"
    fw.mkdir()
    (fw / "Makefile").write_text("all:\n")
    assert main(["codegen", "--out", str(fw)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no fjrm-cg manifest.json" in err, err
    assert (fw / "Makefile").read_text() == "all:\n" and sorted(p.name for p in fw.iterdir()) == ["Makefile"]
    mod = tmp_path / "mod"
    assert main(["codegen", "--out", str(mod)]) == EXIT_OK
    (mod / "fjrm_dnismco.o").write_text("a build product")      # make -C mod, then regenerate
    assert main(["codegen", "--out", str(mod)]) == EXIT_OK
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "afile").write_text("x")
    for bad, message in ((tmp_path / "dangling", "symbolic link to nothing"),
                         (tmp_path / "afile" / "sub", "which is a file")):
        capsys.readouterr()
        assert main(["codegen", "--out", str(bad)]) == EXIT_BAD_INPUT
        assert message in capsys.readouterr().err


def _points_by_uniform(controller, scenario, count, seed):
    """The draws as random_points documents them, one Generator.uniform call per block: the
    points the cross-check has used since issue 4 (the fast path must give the same ones)."""
    par = controller.parametric
    rng = np.random.default_rng(seed)
    n, nxs, p0 = controller.n, controller.sampled_state_size, par.defaults_array()
    out = []
    for _ in range(count):
        while True:
            p = p0.copy()
            for name in par.positive:
                sl = par.params.slice(name)
                p[sl] = p0[sl] * rng.uniform(0.7, 1.3, sl.stop - sl.start)
            p[par.params.slice("Ts")] = 10 ** rng.uniform(-5, -3)
            if np.all(np.asarray(par.param_guard(p)) > 0):
                break
        t = rng.uniform(0, scenario.T)
        qd = 0.3 * np.sin(2 * t)
        q = qd + rng.uniform(-0.9, 0.9, n) * p[par.params.slice("ka")]
        dq = rng.uniform(-1, 1, n)
        qm = q + rng.uniform(-0.2, 0.2, n)
        dqm = dq + rng.uniform(-1, 1, n)
        out.append((t, np.concatenate([q, dq, qm, dqm]), rng.uniform(-1, 1, nxs), p))
    return out


@pytest.mark.parametrize("name", ["dnismco", "nn_tsmd"])
def test_random_points_equal_one_uniform_call_per_block(name, section4):
    from fjrm_cg import build_controller
    controller = build_controller(name, section4)
    fast = random_points(controller, section4, 300, seed=3)
    plain = _points_by_uniform(controller, section4, 300, seed=3)
    for a, b in zip(fast, plain, strict=True):
        assert a[0] == b[0]
        for k in (1, 2, 3):
            np.testing.assert_array_equal(a[k], b[k])


def test_random_points_equal_the_plain_draws_when_the_guard_rejects(section4):
    """A guard that refuses about half the draws (the first positive parameter below its
    default): the redraws consume the generator as the plain formulation does."""
    import dataclasses

    import casadi as ca

    from fjrm_cg import build_controller
    base = build_controller("dnismco", section4)
    par = base.parametric
    k = par.params.slice(par.positive[0]).start
    p = ca.SX.sym("p", par.params.size)
    guard = ca.Function("reject_half", [p], [ca.vertcat(par.param_guard(p), p[k] - par.defaults_array()[k])])
    controller = dataclasses.replace(base, parametric=dataclasses.replace(par, param_guard=guard))
    fast = random_points(controller, section4, 200, seed=4)
    plain = _points_by_uniform(controller, section4, 200, seed=4)
    assert all(pt[3][k] > par.defaults_array()[k] for pt in fast)
    for a, b in zip(fast, plain, strict=True):
        assert a[0] == b[0]
        for j in (1, 2, 3):
            np.testing.assert_array_equal(a[j], b[j])


def test_simulate_and_the_demo_write_one_csv_format(module_build, cache_dir, tmp_path):
    # the same short scenario (Section 4 over 0.05 s) through `fjrm-cg simulate` and the module's demo
    out = tmp_path / "sim"
    assert main(["simulate", "--quiet", "--T", "0.05", "--no-figures", "--out", str(out),
                 "--cache", str(cache_dir)]) == EXIT_OK
    with open(out / "trajectory.csv") as fh:
        sim = list(csv.reader(fh))
    demo = subprocess.run([str(module_build.make_dir / "fjrm_dnismco_demo"), "0.05"], capture_output=True,
                          text=True, check=True).stdout
    header, rows = read_demo_csv(demo)
    assert sim[0] == header == trajectory_columns(2)
    sim_t = np.array([float(r[0]) for r in sim[1:]])
    assert sim_t.size == rows.shape[0] == 51 and sim_t[0] == 0.0 and sim_t[-1] == 0.05
    # simulate prints 12 significant digits, the demo 17 (round trip): the same times at 12
    assert [f"{t:.12g}" for t in rows[:, 0]] == [r[0] for r in sim[1:]]
    # the columns mean the same: the reference (a function of t alone) agrees to print precision
    sim_rows = np.array([[float(v) for v in r] for r in sim[1:]])
    ref = [k for k, name in enumerate(header) if name.startswith(("q_d", "dq_d"))]
    assert len(ref) == 4 and np.allclose(sim_rows[:, ref], rows[:, ref], rtol=1e-11, atol=1e-14)


@pytest.mark.parametrize("Ts, passed", [(1e-4, True), (2e-4, False)])
def test_sampled_vs_continuous_says_what_to_do_when_it_fails(Ts, passed, cache_dir):
    """Section 4 over 1 s: at Ts = 2e-4 s the sampled tail error is 12% off the continuous one
    (measured), past the 10%; the record then points to tune --sampled, not to the code."""
    from fjrm_cg import build_controller
    from fjrm_cg.studies.crosscheck import SAMPLED_VS_CONTINUOUS
    from symbolic import ScenarioParams
    sc = ScenarioParams.section4(T=1.0)
    r = sampled_vs_continuous_check(build_controller("dnismco", sc, Ts=Ts), sc, Ts=Ts, cache_dir=cache_dir)
    assert r.passed is passed and (r.max_rel <= SAMPLED_VS_CONTINUOUS) is passed, r
    assert ("tune --sampled" in r.method) is not passed, r.method
