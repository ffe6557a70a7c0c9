"""The FMI 2.0 co-simulation FMUs of issue 10: fmpy finds no problem, the controller FMU
replays a recorded measurement sequence bit for bit like the C API, the two FMUs co-simulated
by fmpy track like the project's sampled-data run, and errors surface as fmi2Error with the
module's status string logged."""

from __future__ import annotations

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="the FMU host is fmpy (pip install 'fjrm-cg[fmu]')")

from codegen.fmu import DEFAULT_EXPERIMENT_SAMPLES  # noqa: E402
from fjrm_cg.studies.fmu_cosim import (COSIM_TAIL, FmuRunner, cosim_against_sampled, cosim_check, cosimulate,  # noqa: E402
                               export_fmus, replay_against_c_api, validate)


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


def test_fmpy_simulate_fmu_runs_both_fmus_with_its_defaults(fmus, section4):
    """fmpy's ``simulate_fmu`` with no step size, output interval or stop time takes the
    DefaultExperiment's stepSize as its communication step and doubles it while the stopTime
    holds more than 1,000 of them: the stopTime was T = 10 s, so it stepped by 128 Ts = 0.0128 s
    and the controller refused its first step (fmi2DoStep: fmi2Error).  Now both FMUs run by
    Ts for 1,000 samples, their inputs unconnected (held at their start values)."""
    Ts = section4.Ts
    for path in (fmus.controller, fmus.plant):
        md = fmpy.read_model_description(str(path), validate=True)
        assert float(md.defaultExperiment.stepSize) == Ts
        result = fmpy.simulate_fmu(str(path))
        assert float(md.defaultExperiment.stopTime) / Ts <= DEFAULT_EXPERIMENT_SAMPLES   # fmpy's doubling test
        # fmpy's points are start + k * stepSize, the same product as here
        assert np.array_equal(result["time"], np.arange(DEFAULT_EXPERIMENT_SAMPLES + 1) * Ts), path.name
        outputs = np.array([result[v.name] for v in md.modelVariables if v.causality == "output"])
        assert np.all(np.isfinite(outputs)) and np.any(outputs), path.name


@pytest.mark.slow
def test_controller_fmu_replays_measurements_bit_identically_to_the_c_api(fmus, cosim, dnismco, section4,
                                                                            tmp_path):
    co, _, _ = cosim
    tau_f, tau_c = replay_against_c_api(fmus, dnismco, section4, tmp_path, co.y[:20_000], section4.Ts)
    assert np.array_equal(tau_f, tau_c)


@pytest.mark.slow
def test_two_fmus_track_like_the_sampled_data_run(cosim, section4):
    """The doc's table, with the master that reads in Initialization Mode and sums its time
    (its last step to T = 10 s is 1e-11 s of rounding, within the FMUs' 1e-9 relative of t)."""
    co, co_tail, ref_tail = cosim
    for a, b in zip(co_tail, ref_tail):
        assert abs(a - b) <= COSIM_TAIL * b
    assert np.array_equal(co.tau_init, co.tau[0]) and 0 < co.h[-1] < 1e-9 * section4.T


def test_the_unrecorded_loop_keeps_two_steps_and_sees_every_one(fmus, section4):
    """issue 32 item 3: ``record=False`` keeps the first and the latest step only (memory does not
    grow with T), while the observer sees every step, the same ones a recorded loop keeps."""
    Ts = section4.Ts
    full = cosimulate(fmus, 200 * Ts, Ts)
    seen = []
    lean = cosimulate(fmus, 200 * Ts, Ts, observer=lambda t, y, u, tau: seen.append((t, list(tau))), record=False)
    assert len(lean.t) == 2 and lean.t[0] == 0.0 and lean.t[-1] == full.t[-1]
    assert [t for t, _ in seen] == list(full.t) and np.array_equal(np.array([v for _, v in seen]), full.tau)
    assert np.array_equal(lean.tau_init, full.tau_init) and lean.h[-1] == full.h[-1]


@pytest.mark.slow
def test_the_streamed_check_is_the_recorded_one(fmus, cosim, dnismco, section4, tmp_path, cache_dir):
    """``fjrm-cg fmu``'s check (fjrm_cg.studies.fmu_cosim.cosim_check: the C API stepped in the loop, the
    tail accumulated) gives the recorded path's numbers over Section 4's 10 s."""
    co, co_tail, ref_tail = cosim
    chk = cosim_check(fmus, dnismco, section4, tmp_path, cache_dir=cache_dir)
    assert chk.cosim_tail == co_tail and chk.sampled_tail == ref_tail
    assert chk.replay_identical and chk.replay_max_abs_difference == 0.0 and chk.replay_samples == len(co.t)
    assert chk.init_is_first_step and chk.last_step == co.h[-1] and chk.tau_init == tuple(co.tau_init)


@pytest.mark.parametrize("name", ["zeta1", "lengths[1]", "lengths[2]", "K1[1]"])
def test_bad_parameter_is_an_fmi_error_with_the_status_logged(fmus, name):
    """The bound is named as the FMU names its variables, entries from 1 (the FMU's lengths[1]
    is the C module's lengths[0]: the message once said "lengths[0] > 0")."""
    f = FmuRunner(fmus.controller, "bad")
    try:
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            f.start(0.0, {name: -1.0})
        assert len(f.log) == 1 and "outside its declared bounds" in f.log[0], f.log
        assert f.log[0].endswith(f": {name} > 0"), f.log
    finally:
        f.close()


@pytest.mark.parametrize("factor", [2.0, 0.5, 1e-6, 1 + 1e-8])
def test_communication_step_other_than_ts_is_refused(fmus, section4, factor):
    """A step that ends neither at the next sample nor, within rounding, at the current one."""
    f = FmuRunner(fmus.controller, "step")
    try:
        f.start(0.0)
        with pytest.raises(Exception, match="fmi2DoStep"):
            f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=factor * section4.Ts)
        assert any("sample time" in m for m in f.log)
    finally:
        _discard(f)


def test_outputs_are_computed_in_initialization_mode(fmus, dnismco, section4, tmp_path):
    """issue 23: the plant FMU returned 0 for q, dq, qm, dqm in Initialization Mode, where the
    modelDescription lists them as InitialUnknowns; a master that reads them there (OMSimulator
    does) gave the controller zeros: tau(0) = 25,220 N m instead of 9,161.  Now both compute
    their outputs there: the plant its initial-state parameters (a change there seen at once),
    the controller the torque of those inputs, the same bits as after initialisation and as the
    C API's first step."""
    plant, ctrl = FmuRunner(fmus.plant, "plant"), FmuRunner(fmus.controller, "controller")
    try:
        plant.enter(0.0)
        ctrl.enter(0.0)
        x0 = [float(v.start) for v in plant.md.modelVariables if v.causality == "parameter"]
        p_out, c_in, c_out = plant.refs("output"), ctrl.refs("input"), ctrl.refs("output")
        assert plant.fmu.getReal(p_out) == x0 and any(x0)
        first = plant.refs("parameter")[0]
        plant.fmu.setReal([first], [x0[0] + 0.25])
        assert plant.fmu.getReal(p_out) == [x0[0] + 0.25, *x0[1:]]
        plant.fmu.setReal([first], [x0[0]])
        y = plant.fmu.getReal(p_out)
        ctrl.fmu.setReal(c_in, y)
        tau_init = ctrl.fmu.getReal(c_out)
        ctrl.fmu.exitInitializationMode()
        plant.fmu.exitInitializationMode()
        assert ctrl.fmu.getReal(c_out) == tau_init
        assert plant.fmu.getReal(p_out) == x0
    finally:
        plant.close()
        ctrl.close()
    _, tau_c = replay_against_c_api(fmus, dnismco, section4, tmp_path, np.array([y]), section4.Ts)
    assert tau_init == list(tau_c[0]) and any(tau_init)
    md = fmpy.read_model_description(str(fmus.plant))
    assert {v.name for v in md.initialUnknowns[0].dependencies} == {v.name for v in md.modelVariables
                                                                   if v.causality == "parameter"}


def test_a_last_step_of_rounding_holds_the_controller(fmus, section4):
    """A master that sums its steps and ends with what is left to its stop time (100 steps of
    Ts fall short of 100 Ts by 5e-18 s; OMSimulator's last step was 2e-13 s): the controller
    accepts that step and holds (no sample taken), so its next full step gives the torque of an
    instance stepped at the exact points."""
    Ts, N = section4.Ts, 100
    total = 0.0
    for _ in range(N):
        total += Ts
    rest = N * Ts - total
    assert 0 < rest < 1e-9 * Ts           # the case this test is about
    summed, exact = FmuRunner(fmus.controller, "summed"), FmuRunner(fmus.controller, "exact")
    try:
        summed.start(0.0)
        exact.start(0.0)
        t = 0.0
        for k in range(N):
            summed.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=Ts)
            exact.fmu.doStep(currentCommunicationPoint=k * Ts, communicationStepSize=Ts)
            t += Ts
        out = summed.refs("output")
        before = summed.fmu.getReal(out)
        summed.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=rest)
        assert summed.fmu.getReal(out) == before == exact.fmu.getReal(out)
        summed.fmu.doStep(currentCommunicationPoint=t + rest, communicationStepSize=Ts)
        exact.fmu.doStep(currentCommunicationPoint=N * Ts, communicationStepSize=Ts)
        assert summed.fmu.getReal(out) == exact.fmu.getReal(out)
        assert summed.log == []
    finally:
        summed.close()
        exact.close()


def test_the_two_fmus_under_a_summing_master_that_reads_in_initialization_mode(fmus, section4):
    """The co-simulation's master (fjrm_cg.studies.fmu_cosim.cosimulate) as OMSimulator runs one, over
    100 samples: the torque read in Initialization Mode is the first step's, from the plant's
    initial state; the last step is rounding only, and accepted by both FMUs."""
    Ts = section4.Ts
    co = cosimulate(fmus, 100 * Ts, Ts)
    assert len(co.t) == 101 and 0 < co.h[-1] < 1e-9 * Ts
    assert np.array_equal(co.tau_init, co.tau[0]) and np.array_equal(co.y_init, co.y[0])
    assert np.all(np.isfinite(co.tau))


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


def _refused(f, call, function, text):
    """``call()`` raises fmpy's FMICallException for ``function`` with status fmi2Error (3), and
    the FMU logged one message holding ``text``."""
    before = len(f.log)
    with pytest.raises(fmpy.fmi1.FMICallException) as info:
        call()
    assert info.value.function == function and info.value.status == 3
    new = f.log[before:]
    assert len(new) == 1 and text in new[0], new
    return new[0]


def _discard(f):
    """Close an instance whatever its state (fmi2Terminate is refused before initialisation and
    after fmi2Terminate)."""
    try:
        f.close()
    except fmpy.fmi1.FMICallException:
        f.fmu.freeInstance()


@pytest.mark.parametrize("h", [float("nan"), 0.0, -1e-4, float("inf"), -float("inf")])
def test_a_bad_step_size_is_an_fmi_error_with_a_message(fmus, section4, h):
    f = FmuRunner(fmus.controller, "h")
    try:
        f.start(0.0)
        _refused(f, lambda: f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h), "fmi2DoStep",
                 "communication step size")
        f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=section4.Ts)   # nothing changed
    finally:
        _discard(f)


@pytest.mark.parametrize("points", [[5.0], [0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 3e-4], [float("nan")],
                                    [0.0, float("inf")], [1e-4]])
def test_a_communication_point_that_jumps_goes_back_or_is_nan_is_refused(fmus, section4, points):
    """The points must be the start time, then each the previous one plus its step (1e-9 relative)."""
    Ts = section4.Ts
    f = FmuRunner(fmus.controller, "t")
    try:
        f.start(0.0)
        for t in points[:-1]:
            f.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=Ts)
        message = _refused(f, lambda: f.fmu.doStep(currentCommunicationPoint=points[-1], communicationStepSize=Ts),
                           "fmi2DoStep", "is not the previous one plus its step")
        expected = points[-2] + Ts if len(points) > 1 else 0.0       # the start time first
        assert float(message.rsplit(", ", 1)[1]) == expected, message
    finally:
        _discard(f)


def test_accumulated_time_and_a_last_step_within_1e9_are_accepted(fmus, section4):
    """A master that adds Ts up (its points drift by rounding) and a final step within 1e-9
    relative of Ts, and one that starts at t0 = 0.01 s."""
    Ts = section4.Ts
    for t0 in (0.0, 0.01):
        f = FmuRunner(fmus.controller, "acc")
        try:
            f.start(t0)
            t = t0
            for _ in range(1000):       # the inputs held: the guard stops the loop near 0.2 s
                f.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=Ts)
                t += Ts
            f.fmu.doStep(currentCommunicationPoint=t * (1 + 5e-10), communicationStepSize=Ts * (1 + 5e-10))
            assert f.log == []
        finally:
            f.close()


def test_out_of_order_calls_are_fmi_errors_with_a_message(fmus):
    """Each refused call says why in one logged line (12 of them once returned fmi2Error silently)."""
    def fresh(stage):
        f = FmuRunner(fmus.controller, stage)
        if stage in ("init", "stepping", "terminated"):
            f.fmu.setupExperiment(startTime=0.0)
            f.fmu.enterInitializationMode()
        if stage in ("stepping", "terminated"):
            f.fmu.exitInitializationMode()
        if stage == "terminated":
            f.fmu.terminate()
        return f

    cases = [
        ("instantiated", lambda f: f.fmu.doStep(0.0, 1e-4), "fmi2DoStep", "not allowed before fmi2EnterInitializationMode"),
        ("instantiated", lambda f: f.fmu.exitInitializationMode(), "fmi2ExitInitializationMode", "not allowed before"),
        ("instantiated", lambda f: f.fmu.getReal([0]), "fmi2GetReal", "not allowed before"),
        ("instantiated", lambda f: f.fmu.terminate(), "fmi2Terminate", "not allowed before"),
        ("init", lambda f: f.fmu.doStep(0.0, 1e-4), "fmi2DoStep", "not allowed in initialisation mode"),
        ("init", lambda f: f.fmu.enterInitializationMode(), "fmi2EnterInitializationMode", "in initialisation mode"),
        ("init", lambda f: f.fmu.setupExperiment(startTime=0.0), "fmi2SetupExperiment", "in initialisation mode"),
        ("stepping", lambda f: f.fmu.exitInitializationMode(), "fmi2ExitInitializationMode", "while stepping"),
        ("stepping", lambda f: f.fmu.enterInitializationMode(), "fmi2EnterInitializationMode", "while stepping"),
        ("stepping", lambda f: f.fmu.setReal([f.vr["tau.joint1"]], [1.0]), "fmi2SetReal", "an output cannot be set"),
        ("stepping", lambda f: f.fmu.getReal([10_000]), "fmi2GetReal", "value reference 10000 is not a variable"),
        ("stepping", lambda f: f.fmu.setReal([10_000], [1.0]), "fmi2SetReal", "value reference 10000"),
        ("stepping", lambda f: f.fmu.getFMUstate(), "fmi2GetFMUstate", "not supported"),
        ("stepping", lambda f: f.fmu.getInteger([0]), "fmi2GetInteger", "not supported"),
        ("terminated", lambda f: f.fmu.setReal([f.vr["q.joint1"]], [0.01]), "fmi2SetReal", "after fmi2Terminate"),
        ("terminated", lambda f: f.fmu.doStep(0.0, 1e-4), "fmi2DoStep", "after fmi2Terminate"),
        ("terminated", lambda f: f.fmu.terminate(), "fmi2Terminate", "after fmi2Terminate"),
        ("terminated", lambda f: f.fmu.exitInitializationMode(), "fmi2ExitInitializationMode", "after fmi2Terminate"),
    ]
    for stage, call, function, text in cases:
        f = fresh(stage)
        try:
            _refused(f, lambda: call(f), function, text)
        finally:
            _discard(f)
    # after an error (a step other than Ts), only reset or free
    f = fresh("stepping")
    try:
        with pytest.raises(fmpy.fmi1.FMICallException):
            f.fmu.doStep(0.0, 3e-4)
        _refused(f, lambda: f.fmu.doStep(0.0, 1e-4), "fmi2DoStep", "not allowed after an error")
        _refused(f, lambda: f.fmu.getReal([0]), "fmi2GetReal", "not allowed after an error")
        f.fmu.reset()                       # back to instantiated: a whole run again
        f.start(0.0)
        f.fmu.doStep(0.0, 1e-4)
    finally:
        _discard(f)


def test_the_plant_fmu_refuses_a_bad_step_and_point_too(fmus, section4):
    f = FmuRunner(fmus.plant, "plant")
    try:
        f.start(0.0)
        _refused(f, lambda: f.fmu.doStep(0.0, float("nan")), "fmi2DoStep", "communication step size nan")
        f.fmu.doStep(0.0, 2.5e-4)                                  # variable steps: any h > 0
        _refused(f, lambda: f.fmu.doStep(2e-4, 1e-4), "fmi2DoStep", "is not the previous one plus its step")
        f.fmu.doStep(2.5e-4, 1e-4)
    finally:
        f.close()
