"""Bad parameters are rejected with an error naming the field and the allowed range."""

from __future__ import annotations

import dataclasses
import math

import pytest

from symbolic import (DnismcoGains, InitialState, ParameterError, PlantParams, ReferenceParams,
                      ScenarioParams, build_dnismco)


def _gains(**change):
    return dataclasses.replace(DnismcoGains.section4(), **change)


@pytest.mark.parametrize("make, pattern", [
    (lambda: dataclasses.replace(PlantParams.section4_nominal(), masses=(0.5, 0.0)),
     r"PlantParams\.masses\[1\] \(joint 2\) = 0\.0: must be > 0"),
    (lambda: dataclasses.replace(PlantParams.section4_nominal(), masses=(-1.0, 1.5)),
     r"PlantParams\.masses\[0\] \(joint 1\) = -1\.0: must be > 0"),
    (lambda: dataclasses.replace(PlantParams.section4_nominal(), lengths=(1.0, math.nan)),
     r"PlantParams\.lengths\[1\] \(joint 2\) = nan: must be finite"),
    (lambda: dataclasses.replace(PlantParams.section4_nominal(), stiffness=(400.0,)),
     r"PlantParams\.stiffness: has 1 entries, expected 2"),
    (lambda: dataclasses.replace(PlantParams.section4_nominal(), friction=-0.1),
     r"PlantParams\.friction = -0\.1: must be >= 0"),
    (lambda: _gains(k1=0.0), r"DnismcoGains\.k1 = 0\.0: must be > 0"),
    (lambda: _gains(K1=(500.0, -1.0)), r"DnismcoGains\.K1\[1\] \(joint 2\) = -1\.0: must be > 0"),
    (lambda: _gains(zeta1=0.0), r"DnismcoGains\.zeta1 = 0\.0: must be > 0"),
    (lambda: _gains(zeta2=-1e-4), r"DnismcoGains\.zeta2 = -0\.0001: must be > 0"),
    (lambda: _gains(Ko=(500.0, 500.0, 500.0)), r"DnismcoGains\.Ko: has 3 entries, expected 2"),
    (lambda: _gains(nodes=0), r"DnismcoGains\.nodes = 0: must be an integer >= 1"),
    (lambda: _gains(b=math.inf), r"DnismcoGains\.b = inf: must be finite"),
    (lambda: InitialState(q=(0.0, 0.0), dq=(0.0,), qm=(0.0, 0.0), dqm=(0.0, 0.0)),
     r"InitialState\.dq: has 1 entries, expected 2"),
    (lambda: dataclasses.replace(ScenarioParams.section4(), gains=_gains(ka=(0.02, 0.1))),
     r"ScenarioParams\.gains\.ka\[0\] \(joint 1\) = 0\.02: must be > \|e_1\(0\)\| = 0\.02"),
    (lambda: dataclasses.replace(ScenarioParams.section4(), gains=DnismcoGains.section4(3)),
     r"ScenarioParams\.gains: has 3 joints, expected 2"),
    (lambda: dataclasses.replace(ScenarioParams.section4(), dt=0.0), r"ScenarioParams\.dt = 0\.0: must be > 0"),
    (lambda: dataclasses.replace(ScenarioParams.section4(), T=-1.0), r"ScenarioParams\.T = -1\.0: must be > 0"),
    (lambda: ScenarioParams.section4(links=4), r"links = 4: must be 2 or 3"),
    (lambda: build_dnismco(PlantParams.section4_nominal(), DnismcoGains.section4(3),
                           ReferenceParams.section4(2)), r"DnismcoGains: has 3 joints, expected 2"),
])
def test_bad_parameters_are_named(make, pattern):
    with pytest.raises(ParameterError, match=pattern):
        make()


def test_parameters_are_frozen():
    p = PlantParams.section4_nominal()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.masses = (1.0, 1.0)  # type: ignore[misc]


def test_section4_values():
    sc = ScenarioParams.section4()
    assert sc.actual.masses == pytest.approx((0.6, 1.8))
    assert sc.actual.link_inertias == pytest.approx((6.0, 6.0))
    assert sc.actual.lengths == sc.nominal.lengths
    assert sc.steps == 100_000
