"""The reference at run time (issue 22 item 2): q_d, dq_d, ddq_d as measurement inputs of the
controller, the generated C and the FMU; the same numbers as the compiled form when fed the
scenario's reference."""

from __future__ import annotations

import numpy as np
import pytest

from fjrm_cg import build_controller
from fjrm_cg.studies.cmodule import generate_controller_module
from symbolic import CONTROLLER_NAMES, ScenarioParams, build_reference, close_reference, controller_entry


def _constant_reference(sc):
    """``sc`` with q_d held at its offsets (every derivative 0)."""
    import dataclasses

    from symbolic import ReferenceParams
    return dataclasses.replace(sc, reference=ReferenceParams(terms=tuple(() for _ in range(sc.n)),
                                                             offsets=sc.reference.offsets))


#: The controllers whose laws read q_d up to ddq_d (all a runtime reference carries) on
#: Section 4's reference; those reading its jerk and snap (the inverse-dynamics feedforward,
#: ControllerEntry.jet_order 4) equal their compiled form where those are 0, a constant q_d.
CASES = [(name, "section4") for name in CONTROLLER_NAMES if controller_entry(name).jet_order <= 2] + [
    (name, "constant") for name in CONTROLLER_NAMES if controller_entry(name).jet_order > 2]


@pytest.mark.parametrize("name, reference", CASES)
def test_runtime_step_equals_the_compiled_one_bit_for_bit(name, reference):
    sc = ScenarioParams.section4()
    if reference == "constant":
        sc = _constant_reference(sc)
    c = build_controller(name, sc)
    r = build_controller(name, sc, reference="runtime")
    assert r.ny == 7 * sc.n and c.ny == 4 * sc.n
    p = c.parametric.defaults_array()
    rng = np.random.default_rng(4)
    ref = build_reference(sc.reference)
    for _ in range(10):
        t = float(rng.uniform(0, 10))
        y = np.array(sc.initial.vector) + 0.01 * rng.standard_normal(4 * sc.n)
        yr = np.concatenate([y, *(np.asarray(v).ravel() for v in ref(t))])
        xs = np.asarray(c.parametric.init_sampled(0.0, y, p)).ravel() + 1e-3 * rng.standard_normal(c.sampled_state_size)
        for a, b in zip(c.step_function()(t, y, xs, p), r.step_function()(t, yr, xs, p)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    closed = close_reference(r, ref)
    y0 = np.array(sc.initial.vector)
    np.testing.assert_array_equal(np.asarray(closed.output(0.3, y0, closed.init(0.3, y0))),
                                  np.asarray(c.output(0.3, y0, c.init(0.3, y0))))


def test_header_names_the_reference_inputs(tmp_path):
    sc = ScenarioParams.section4()
    src = generate_controller_module(build_controller("dnismco", sc, reference="runtime"), sc, tmp_path / "m")
    header = (src / "fjrm_dnismco.h").read_text()
    assert ("int fjrm_dnismco_step(double t, const double *q, const double *dq, const double *qm, const double *dqm, "
            "const double *q_d, const double *dq_d, const double *ddq_d, double *xi, const double *p, double *tau);"
            ) in header
    assert "#define FJRM_DNISMCO_N_DDQ_D 2" in header and "The reference q_d, dq_d," in header


def test_unknown_form_is_refused():
    from symbolic import ParameterError
    with pytest.raises(ParameterError, match="reference = 'table': must be one of compiled, runtime"):
        build_controller("dnismco", ScenarioParams.section4(), reference="table")


@pytest.mark.slow
def test_runtime_module_matches_casadi_at_0_ulp(tmp_path, cache_dir):
    """Pointwise, in the closed loop through the C API, and the demo (which feeds the scenario's
    reference each sample) at 0 ulp."""
    from fjrm_cg.studies.crosscheck import run_crosscheck
    sc = ScenarioParams.section4(T=0.2)
    records = [r for r in run_crosscheck(build_controller("dnismco", sc, reference="runtime"), sc, work=tmp_path,
                                         count=500, cache_dir=cache_dir, full_horizon=0.2)
               if "continuous" not in r.name]
    assert len(records) == 11 and all(r.passed and r.max_ulp == 0 for r in records), \
        [r.as_dict() for r in records if not r.passed]
