"""The five baselines: tracking on Section 4, C generation and cross-check, CLI errors."""

from __future__ import annotations

import numpy as np
import pytest

from fjrm_cg import Simulator
from fjrm_cg.cli import EXIT_BAD_INPUT, main
from fjrm_cg.studies.cmodule import generate_controller_module, module_prefix
from fjrm_cg.controllers import BASELINES, build_controller, canonical_name, stops_at_constraint
from fjrm_cg.studies.crosscheck import ModuleBuild, pointwise_checks
from fjrm_cg.studies.cmodule import build_controller_module
from fjrm_cg.studies.sweep import sample_scenarios
from symbolic import REAL_ARM_BASELINES, ParameterError, ScenarioParams


@pytest.mark.slow
@pytest.mark.parametrize("name", BASELINES)
def test_baseline_tracks_section4(name, section4, cache_dir):
    m = Simulator(section4, build_controller(name, section4), cache_dir=cache_dir).run(
        stop_at_constraint=stops_at_constraint(name)).metrics
    assert m.constraint_held
    assert all(np.isfinite(m.max_abs_tau))
    assert max(m.tail_max_abs_e) < 1e-3 < max(m.max_abs_e)


@pytest.mark.slow
@pytest.mark.parametrize("name", BASELINES)
def test_baseline_c_code_generates_and_cross_checks(name, section4, tmp_path):
    controller = build_controller(name, section4)
    src = generate_controller_module(controller, section4, tmp_path / "src")
    built = build_controller_module(src, tmp_path / "lib", prefix=module_prefix(controller))
    build = ModuleBuild(built=built, module=built.ctypes(), make_dir=tmp_path)
    for r in pointwise_checks(controller, section4, build, count=300):
        assert r.passed, r


def test_names():
    assert canonical_name("NN-TSMD") == "nn_tsmd"
    assert not stops_at_constraint("dsc") and stops_at_constraint("dnismco")


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--controller", "pd"], "controller 'pd' is unknown; allowed: dnismco, lss, dsc, nnc, nn_tsmd, snnc"),
    (["sweep", "--controller", "foo", "--n", "2", "--seed", "1"], "controller 'foo' is unknown"),
    (["sweep", "--controller", "lss", "--n", "0", "--seed", "1"], "argument --n: 0 is out of range: an integer from 1"),
    (["sweep", "--controller", "lss", "--n", "2", "--seed", "-3"], "--seed = -3: must be an integer >= 0"),
    (["codegen", "--controller", "mpc", "--check"], "controller 'mpc' is unknown"),
])
def test_bad_names_and_sweep_arguments(argv, message, capsys):
    try:
        status = main(argv)
    except SystemExit as exc:       # argparse's own errors (an option's range) leave through parser.exit
        status = exc.code
    assert status == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err


def test_sweep_samples_are_seeded_and_within_bounds():
    a = sample_scenarios(5, seed=3)
    b = sample_scenarios(5, seed=3)
    assert [s.actual for s in a] == [s.actual for s in b]
    assert [s.actual for s in a] != [s.actual for s in sample_scenarios(5, seed=4)]
    nominal = ScenarioParams.section4().nominal
    for s in a:
        ratio = np.array(s.actual.masses) / np.array(nominal.masses)
        assert np.all((ratio >= 0.6) & (ratio <= 1.4))
    with pytest.raises(ParameterError, match="must be an integer >= 1"):
        sample_scenarios(0, seed=1)


@pytest.mark.slow
def test_sweep_cli_short(tmp_path, cache_dir):
    out = tmp_path / "sw"
    assert main(["sweep", "--controller", "dnismco,dsc", "--n", "2", "--seed", "5", "--T", "0.5",
                 "--out", str(out), "--cache", str(cache_dir)]) == 0
    text = (out / "sweep.md").read_text()
    assert "| dnismco | 2/2 | 2/2 |" in text and "| dsc | 2/2 |" in text
    assert (out / "sweep.png").stat().st_size > 10_000


def test_the_paper_baselines_leave_the_real_arm_ones_out():
    """issue 30 item 4: the motor-side PD is a controller of the registry (every command takes it)
    but not one of the paper's baselines, so the reproduction of Section 4 is unchanged."""
    from symbolic import REAL_ARM_BASELINES, controller_entry
    assert BASELINES == ("lss", "dsc", "nnc", "nn_tsmd", "snnc") and REAL_ARM_BASELINES == ("motor_pd", "fsf")
    assert controller_entry("motor_pd").senses == ("q", "qm", "dqm")      # its guard reads q
    assert controller_entry("fsf").senses == ("q", "dq", "qm", "dqm")     # the full state


def test_motor_pd_is_tomei_at_the_equilibrium(section4):
    """At rest on a constant reference with the springs deflected by K^-1 G(q_d), the torque is
    G(q_d) (the gravity compensation) and the integral does not move: Tomei's equilibrium."""
    import dataclasses

    from symbolic import InitialState, MotorPdGains, ReferenceParams, build_plant
    from symbolic.params import SinusoidTerm
    qd = np.array([0.3, -0.2])
    sc = dataclasses.replace(section4, motor_pd=MotorPdGains(wn=40.0, zeta=0.8, wi=2.0), reference=ReferenceParams(
        terms=((SinusoidTerm(amplitude=0.0, frequency=1.0, phase=0.0),),) * 2, offsets=tuple(qd)),
        initial=InitialState(q=tuple(qd), dq=(0.0, 0.0), qm=tuple(qd), dqm=(0.0, 0.0)))
    c = build_controller("motor_pd", sc)
    G = np.asarray(build_plant(sc.nominal).G(qd), dtype=float).ravel()
    qm = qd + G / np.array(sc.nominal.stiffness)
    y = np.concatenate([qd, np.zeros(2), qm, np.zeros(2)])
    tau = np.asarray(c.output(0.0, y, np.zeros(2)), dtype=float).ravel()
    np.testing.assert_allclose(tau, G, rtol=1e-12)
    assert np.allclose(np.asarray(c.dynamics(0.0, y, np.zeros(2)), dtype=float), 0.0, atol=1e-12)


def test_fsf_gains_place_the_two_mass_poles():
    """The four gains of symbolic/state_feedback.py put the linearised two-mass loop's poles at
    the roots of (s^2 + 2 zeta wn s + wn^2)^2: the closed loop's characteristic polynomial."""
    from symbolic.state_feedback import pole_placement_gains
    for wn, zeta, Ml, K, Jm in [(20.0, 1.0, 10.4, 5000.0, 1.0), (80.0, 0.7, 0.3, 1e4, 0.05), (5.0, 0.5, 2.0, 50.0, 0.5)]:
        k1, k2, k3, k4 = pole_placement_gains(wn, zeta, Ml, K, Jm)
        # x = [e, de, em, dem]: Ml dde = K (em - e), Jm ddem = -K (em - e) - k.x
        A = np.array([[0, 1, 0, 0], [-K / Ml, 0, K / Ml, 0], [0, 0, 0, 1],
                      [(K - k1) / Jm, -k2 / Jm, -(K + k3) / Jm, -k4 / Jm]])
        want = np.polymul([1, 2 * zeta * wn, wn ** 2], [1, 2 * zeta * wn, wn ** 2])
        np.testing.assert_allclose(np.poly(A), want, rtol=1e-9)


def test_fsf_feedforward_is_the_inverse_dynamics(section4):
    """On the nominal plant, started on the reference's motor trajectory, the torque is the
    feedforward alone (every error 0), and the plant then stays on the reference: the torque of
    the task check (docs/robot.md "Does your arm fit?"), tracked to 1e-6 rad."""
    import dataclasses

    from symbolic import DisturbanceParams, InitialState, build_plant
    from symbolic.signals import build_reference_jet
    nominal = section4.nominal
    jet = [np.asarray(v, dtype=float).ravel() for v in build_reference_jet(section4.reference)(0.0)]
    plant = build_plant(nominal)
    tau_link = (np.asarray(plant.M(jet[0]), dtype=float) @ jet[2] + np.asarray(plant.C(jet[0], jet[1]), dtype=float) @ jet[1]
                + np.asarray(plant.G(jet[0]), dtype=float).ravel())
    K = np.array(nominal.stiffness)
    sc = dataclasses.replace(section4, actual=nominal.without_friction(), disturbance=DisturbanceParams.zero(2), T=1.0)
    c = build_controller("fsf", sc)
    sig = dict(zip(c.signals.name_out(), c.signals(0.0, np.concatenate([jet[0], jet[1], jet[0], jet[1]]), np.zeros(2))))
    qmd, dqmd = (np.asarray(sig[k], dtype=float).ravel() for k in ("qmd", "dqmd"))
    np.testing.assert_allclose(qmd, jet[0] + tau_link / K, rtol=1e-12)
    y0 = np.concatenate([jet[0], jet[1], qmd, dqmd])
    tau = np.asarray(c.output(0.0, y0, np.zeros(2)), dtype=float).ravel()
    np.testing.assert_allclose(tau, np.asarray(sig["tau_ff"], dtype=float).ravel(), rtol=1e-12)
    sc = dataclasses.replace(sc, initial=InitialState(q=tuple(jet[0]), dq=tuple(jet[1]), qm=tuple(qmd), dqm=tuple(dqmd)))
    m = Simulator(sc, build_controller("fsf", sc)).run().metrics
    assert max(m.max_abs_e) < 1e-6, m.max_abs_e


@pytest.mark.slow
@pytest.mark.parametrize("name", REAL_ARM_BASELINES)
def test_real_arm_baseline_cross_checks_at_0_ulp(name, section4, tmp_path, cache_dir):
    """Each real-arm baseline's C module at 0 ulp against CasADi, pointwise and in the closed
    loop, over the 0.15 s the motor PD holds Section 4's constraint (issue 30 item 4)."""
    import dataclasses

    from fjrm_cg.studies.crosscheck import run_crosscheck
    c = build_controller(name, section4)
    short = dataclasses.replace(section4, T=0.15)
    records = run_crosscheck(c, short, work=tmp_path / "a", count=300, cache_dir=cache_dir, full_horizon=0.15)
    loop = [r for r in records if "continuous" not in r.name]
    assert len(loop) == 11 and all(r.passed and r.max_ulp == 0 for r in loop), [r.as_dict() for r in loop]


@pytest.mark.slow
def test_a_stopped_demo_keeps_the_records(section4, tmp_path, cache_dir):
    """Over 1 s the motor PD's demo stops at the guard (t = 0.18 s): issue 30 item 6, a
    traceback that lost the pointwise records before, now a failed record saying where, the
    records of the part that ran kept."""
    import dataclasses

    from fjrm_cg.studies.crosscheck import run_crosscheck
    c = build_controller("motor_pd", section4)
    records = run_crosscheck(c, dataclasses.replace(section4, T=1.0), work=tmp_path / "b", count=50,
                             cache_dir=cache_dir, full_horizon=1.0)
    stopped = [r for r in records if r.name == "closed loop: the C demo ran to T"]
    assert len(stopped) == 1 and not stopped[0].passed and "after t = 0.18" in stopped[0].method
    assert all(r.passed and r.max_ulp == 0 for r in records if r.name.startswith(("pointwise", "closed loop q")))
