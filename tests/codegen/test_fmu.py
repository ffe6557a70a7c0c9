"""The FMI 2.0 co-simulation FMUs of issue 10: fmpy finds no problem, the controller FMU
replays a recorded measurement sequence bit for bit like the C API, the two FMUs co-simulated
by fmpy track like the project's sampled-data run, and errors surface as fmi2Error with the
module's status string logged."""

from __future__ import annotations

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="the FMU host is fmpy (pip install 'fjrm-cg[fmu]')")

from fjrm_cg.fmu_cosim import (COSIM_TAIL, FmuRunner, cosim_against_sampled, export_fmus,  # noqa: E402
                               replay_against_c_api, validate)


@pytest.fixture(scope="session")
def fmus(dnismco, section4, tmp_path_factory):
    return export_fmus(dnismco, section4, tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def cosim(fmus, dnismco, section4, cache_dir):
    return cosim_against_sampled(fmus, dnismco, section4, cache_dir=cache_dir)


@pytest.mark.slow
def test_fmpy_validation_is_clean(fmus):
    assert validate(fmus.controller) == [] and validate(fmus.plant) == []


@pytest.mark.slow
def test_model_description_names_every_parameter_with_unit_and_default(fmus, dnismco, section4):
    md = fmpy.read_model_description(str(fmus.controller))
    par = dnismco.parametric
    by_name = {v.name: v for v in md.modelVariables}
    assert float(md.defaultExperiment.stepSize) == section4.Ts
    assert not md.coSimulation.canHandleVariableCommunicationStepSize
    k = 0
    for (name, size), doc in zip(par.params.blocks, par.param_docs):
        for i in range(size):
            v = by_name[name if size == 1 else f"{name}[{i + 1}]"]
            assert v.causality == "parameter" and float(v.start) == par.defaults[k]
            if doc.endswith("]"):
                assert v.unit == doc[doc.rindex("[") + 1:-1]
            k += 1
    # the per-joint variables by the joints' names (the planar model's joint1, joint2)
    assert [v.name for v in md.modelVariables if v.causality == "output"] == ["tau.joint1", "tau.joint2"]
    assert {v.name for v in md.outputs[0].dependencies} >= {"q.joint1", "dqm.joint2"}   # direct feedthrough


@pytest.mark.slow
def test_controller_fmu_replays_measurements_bit_identically_to_the_c_api(fmus, cosim, dnismco, section4,
                                                                            tmp_path):
    co, _, _ = cosim
    tau_f, tau_c = replay_against_c_api(fmus, dnismco, section4, tmp_path, co.y[:20_000], section4.Ts)
    assert np.array_equal(tau_f, tau_c)


@pytest.mark.slow
def test_two_fmus_track_like_the_sampled_data_run(cosim):
    _, co_tail, ref_tail = cosim
    for a, b in zip(co_tail, ref_tail):
        assert abs(a - b) <= COSIM_TAIL * b


def test_bad_parameter_is_an_fmi_error_with_the_status_logged(fmus):
    f = FmuRunner(fmus.controller, "bad")
    try:
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            f.start(0.0, {"zeta1": -1.0})
        assert any("outside its declared bounds" in m and m.endswith(": zeta1 > 0") for m in f.log), f.log
    finally:
        f.close()


def test_communication_step_other_than_ts_is_refused(fmus, section4):
    f = FmuRunner(fmus.controller, "step")
    try:
        f.start(0.0)
        with pytest.raises(Exception, match="fmi2DoStep"):
            f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=2 * section4.Ts)
        assert any("sample time" in m for m in f.log)
    finally:
        f.close()


def test_fixed_parameters_cannot_change_while_stepping(fmus):
    f = FmuRunner(fmus.controller, "fixed")
    try:
        f.start(0.0)
        with pytest.raises(Exception, match="fmi2SetReal"):
            f.fmu.setReal([f.vr["k1"]], [10.0])
    finally:
        f.close()


@pytest.mark.slow
def test_export_is_byte_identical(fmus, dnismco, section4, tmp_path):
    again = export_fmus(dnismco, section4, tmp_path)
    assert again.controller.read_bytes() == fmus.controller.read_bytes()
    assert again.plant.read_bytes() == fmus.plant.read_bytes()
