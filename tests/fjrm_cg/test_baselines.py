"""The five baselines: tracking on Section 4, C generation and cross-check, CLI errors."""

from __future__ import annotations

import numpy as np
import pytest

from fjrm_cg import Simulator
from fjrm_cg.cli import EXIT_BAD_INPUT, main
from fjrm_cg.cmodule import generate_controller_module, module_prefix
from fjrm_cg.controllers import BASELINES, build_controller, canonical_name, stops_at_constraint
from fjrm_cg.crosscheck import ModuleBuild, pointwise_checks
from fjrm_cg.cmodule import build_controller_module
from fjrm_cg.sweep import sample_scenarios
from symbolic import ParameterError, ScenarioParams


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
