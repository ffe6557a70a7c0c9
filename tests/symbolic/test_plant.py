"""The symbolic plant: Section 4 formulas, skew symmetry, energy conservation."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from fjrm_cg import Simulator
from symbolic import (DisturbanceParams, PlantParams, ScenarioParams, build_plant,
                      build_zero_torque)
from verification.identities import skew_symmetry_check
from verification.numpy_oracle import section4_C, section4_G, section4_M

#: The printed formulas and the kinematic construction agree to rounding: |M| ~ 10, so
#: 1e-12 absolute is ~100 ulp.
FORMULA_TOL = 1e-12
#: RK4 at dt = 1e-4 s drifts the energy by ~1e-10 relative over 2 s; the bound is 1e-6 (docs/verification.md "Verification in the test suite").
ENERGY_TOL = 1e-6


@pytest.mark.parametrize("params", [PlantParams.section4_nominal(),
                                    PlantParams.section4_nominal().scaled(mass_factor=1.2,
                                                                          inertia_factor=1.2)],
                         ids=["nominal", "actual"])
def test_two_link_matches_section4_formulas(params):
    plant = build_plant(params)
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 2)
        dq = rng.uniform(-5, 5, 2)
        np.testing.assert_allclose(np.array(plant.M(q)), section4_M(params, q), rtol=0, atol=FORMULA_TOL)
        np.testing.assert_allclose(np.array(plant.C(q, dq)), section4_C(params, q, dq), rtol=0,
                                   atol=FORMULA_TOL)
        np.testing.assert_allclose(np.array(plant.G(q)).ravel(), section4_G(params, q), rtol=0,
                                   atol=FORMULA_TOL)


@pytest.mark.parametrize("params", [PlantParams.section4_nominal(), PlantParams.three_link_nominal()],
                         ids=["n2", "n3"])
def test_skew_symmetry(params):
    result = skew_symmetry_check(build_plant(params))
    assert result.passed, result


def test_skew_symmetry_check_can_fail():
    """With C scaled by 0.9 the identity no longer holds and the check says so.

    (C^T would not do: C + C^T = dM/dt, so C^T passes too.)"""
    plant = build_plant(PlantParams.three_link_nominal())
    q, dq = ca.SX.sym("q", 3), ca.SX.sym("dq", 3)
    wrong = dataclasses.replace(plant, C=ca.Function("fjrm_plant_C", [q, dq], [0.9 * plant.C(q, dq)]))
    result = skew_symmetry_check(wrong)
    assert not result.passed
    assert result.residual > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("links", [2, 3])
def test_energy_conserved_without_input(links, cache_dir):
    sc = ScenarioParams.section4(links=links, T=2.0)
    sc = dataclasses.replace(sc, actual=sc.actual.without_friction(),
                             disturbance=DisturbanceParams.zero(links))
    result = Simulator(sc, build_zero_torque(links), cache_dir=cache_dir).run(stop_at_constraint=False)
    energy_fn = build_plant(sc.actual).energy.map(result.t.size)
    energy = np.asarray(energy_fn(result.y.T)).ravel()
    drift = np.abs(energy - energy[0]).max() / abs(energy[0])
    # The arm falls under gravity, so energy moves between forms: the check is not vacuous.
    at_rest = result.y.copy()
    at_rest[:, links:2 * links] = 0.0
    at_rest[:, 3 * links:] = 0.0
    kinetic = energy - np.asarray(energy_fn(at_rest.T)).ravel()
    assert kinetic.max() > 10 * abs(energy[0])
    assert drift < ENERGY_TOL, drift
