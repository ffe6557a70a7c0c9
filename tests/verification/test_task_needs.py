"""What a task asks of an arm (verification/task_needs.py, issue 30 item 1): the feedforward
torque through the springs against an independent numpy computation, the torque and start
refusals, and the examples' verdicts."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fjrm_cg.io.scenario_file import read_scenario
from symbolic import ScenarioParams
from symbolic.params import ActuatorParams
from verification import numpy_oracle as ref
from verification.task_needs import task_needs

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: Central second differences of qm_d at step H: a truncation error of H^2 |d4 qm_d / dt4| / 12
#: (1.6e-3 N m of 97 N m at H = 1e-4, measured: the fourth derivative is large through M(q_d))
#: and a rounding error of about 4 eps |qm_d| / H^2 (1e-6 N m): 1.7e-7 relative at H = 1e-5.
H = 1e-5
FD_RTOL = 1e-6


def _tau_ff_numpy(sc: ScenarioParams, t: float) -> np.ndarray:
    """tau_ff = Jm ddqm_d + K (qm_d - q_d), qm_d by the numpy oracle's plant and reference,
    ddqm_d by central differences."""
    p = sc.actual
    K, Jm = np.array(p.stiffness), np.array(p.motor_inertias)

    def link(tt):
        qd, dqd, ddqd = ref.reference(sc.reference, tt)
        return (ref.mass_matrix(p, qd) @ ddqd + ref.coriolis_matrix(p, qd, dqd) @ dqd + ref.gravity_vector(p, qd)
                + p.friction * np.sign(dqd) - ref.disturbance(sc.disturbance, tt))

    qmd = lambda tt: ref.reference(sc.reference, tt)[0] + link(tt) / K      # noqa: E731
    ddqmd = (qmd(t + H) - 2 * qmd(t) + qmd(t - H)) / H ** 2
    return Jm * ddqmd + link(t)


def test_feedforward_torque_is_the_independent_one():
    """Section 4 with its Section 4 plant: the peaks and the times they occur at match the numpy
    oracle's tau_ff on the same 1 ms grid."""
    sc = ScenarioParams.section4(T=2.0)
    needs = task_needs(sc)
    ts = np.arange(0, 2.0 + 1e-9, 1e-3)[1:]          # t > 0: the central difference needs t - H
    ff = np.array([_tau_ff_numpy(sc, t) for t in ts])
    for i, j in enumerate(needs.joints):
        k = int(np.argmax(np.abs(ff[:, i])))
        assert j.tau_peak == pytest.approx(abs(ff[k, i]), rel=FD_RTOL) and j.tau_peak_t == pytest.approx(ts[k])


def test_a_limit_under_the_task_is_refused_by_joint_time_and_numbers():
    sc = dataclasses.replace(ScenarioParams.section4(T=2.0), actuators=ActuatorParams(torque_limit=(60.0, 200.0)))
    needs = task_needs(sc)
    assert not needs.fits
    (problem,) = [p for p in needs.problems if "the task needs" in p]
    j = needs.joints[0]
    assert problem.startswith("joint1: the task needs ") and f"at t = {j.tau_peak_t:.4g} s" in problem
    assert "over its limit 60 N m" in problem and not j.torque_fits and needs.joints[1].torque_fits


@pytest.mark.parametrize("name, fits", [("vertical_2link.toml", True), ("vertical_2link_full_speed.toml", False),
                                        ("quanser_like.toml", True), ("panda.toml", True)])
def test_the_examples_fit_or_not(name, fits):
    """The vertical arm at rest fits (18.3 of 20 N m); given 0.5 sin(pi t) at rest, joint 1 must
    catch up 1.57 rad/s against 14 N m of gravity: about 0.15 rad > ka. (The tuned DNISMCO of
    the at-rest file breaks the constraint on it: docs/robot.md "Does your arm fit?".)"""
    needs = task_needs(read_scenario(EXAMPLES / name))
    assert needs.fits == fits, needs.problems
    if not fits:
        assert [p.split(":")[0] for p in needs.problems] == ["joint1"]
        assert needs.joints[0].forced_error > needs.joints[0].ka > needs.joints[1].forced_error


def test_a_sampled_reference_gives_the_sinusoids_needs():
    """A CSV-like trajectory (Section 4's q_d every millisecond, a cubic spline through it) is
    evaluated without CasADi's MX derivatives of the B-spline (whose double Jacobian aborted the
    process): the peaks within 0.2% of the sinusoid's, at the same times (the spline's fourth
    derivative is 0, the sinusoid's is not: measured 0.14%)."""
    from symbolic import build_reference
    from symbolic.params import ReferenceParams
    sc = ScenarioParams.section4(T=2.0)
    ts = np.arange(0, 2.0005, 1e-3)
    qd = np.asarray(build_reference(sc.reference).map(ts.size)(ts[None, :])[0]).T
    sampled = dataclasses.replace(sc, reference=ReferenceParams(
        samples=tuple((float(t), *map(float, q)) for t, q in zip(ts, qd))))
    for a, b in zip(task_needs(sc).joints, task_needs(sampled).joints):
        assert b.tau_peak == pytest.approx(a.tau_peak, rel=2e-3) and b.tau_peak_t == a.tau_peak_t
