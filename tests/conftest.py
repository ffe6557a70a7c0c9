"""Session fixtures: compiled simulators are built once per test session; and the suite's
parallel default (every core, work stealing) when pytest-xdist is there and no ``-n`` is given,
so that ``python -m pytest -p no:xdist`` (a packager's or a debugger's serial run) works too."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fjrm_cg import Simulator, build_controller
from symbolic import ScenarioParams


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """``-n auto --dist worksteal`` unless ``-n``/``--dist`` were given, xdist is disabled or
    absent, or this is a worker (docs/verification.md "Verification in the test suite")."""
    option = config.option
    if os.environ.get("PYTEST_XDIST_WORKER") is not None or not hasattr(option, "numprocesses"):
        return None
    if option.numprocesses is None and getattr(option, "dist", "no") == "no":
        option.numprocesses = "auto"
        option.dist = "worksteal"
    return None


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    """A fresh compile cache for the session, so tests never reuse stale libraries; under
    pytest-xdist one for all the session's workers (beside their own temporary folders), so
    each library is compiled once, not once per worker (the cache's writes are atomic)."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        return tmp_path_factory.mktemp("fjrm_cache")
    shared = tmp_path_factory.getbasetemp().parent / "fjrm_cache"
    shared.mkdir(mode=0o700, exist_ok=True)
    return shared


@pytest.fixture(scope="session")
def section4():
    return ScenarioParams.section4()


def _run(scenario, cache_dir):
    sim = Simulator(scenario, build_controller("dnismco", scenario), cache_dir=cache_dir)
    return sim.run(record_xi=True)


@pytest.fixture(scope="session")
def section4_run(section4, cache_dir):
    """The Section 4 run: T = 10 s, dt = 1e-4 s."""
    return _run(section4, cache_dir)


@pytest.fixture(scope="session")
def section4_run_half_dt(cache_dir):
    """The Section 4 run with dt halved to 5e-5 s."""
    return _run(ScenarioParams.section4(dt=5e-5), cache_dir)


@pytest.fixture(scope="session")
def three_link_run(cache_dir):
    return _run(ScenarioParams.section4(links=3, T=4.0), cache_dir)


REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def dnismco():
    sc = ScenarioParams.section4()
    return build_controller("dnismco", sc)


@pytest.fixture(scope="session")
def shipped_dnismco():
    """DNISMCO in the form the committed modules have (``SHIPPED_REFERENCE``: the reference
    at run time)."""
    from fjrm_cg.studies.cmodule import SHIPPED_REFERENCE
    return build_controller("dnismco", ScenarioParams.section4(), reference=SHIPPED_REFERENCE)


@pytest.fixture(scope="session")
def committed_module_dir():
    return REPO / "codegen" / "generated" / "dnismco"


@pytest.fixture(scope="session")
def module_build(dnismco, section4, tmp_path_factory):
    """The module freshly generated, compiled (shared library) and built with its Makefile."""
    from fjrm_cg.studies.crosscheck import prepare_module
    return prepare_module(dnismco, section4, tmp_path_factory.mktemp("module"))


#: The smallest scenario of a two-joint URDF arm with joints j1, j2 ({urdf}: the URDF's path,
#: relative to the scenario's folder).
ARM_SCENARIO = """name = "arm"
[robot]
urdf = "{urdf}"
joints = ["j1", "j2"]
stiffness = [100.0, 100.0]
motor_inertias = [0.1, 0.1]
[actual]
[reference]
terms = [[{{ amplitude = 0.1, frequency = 1.0, phase = 0.0 }}], [{{ amplitude = 0.1, frequency = 1.0, phase = 0.0 }}]]
[disturbance]
terms = [[], []]
[initial]
q = [0.0, 0.0]
dq = [0.1, 0.1]
qm = [0.0, 0.0]
dqm = [0.1, 0.1]
"""


@pytest.fixture(scope="session")
def arm_scenario_text():
    """:data:`ARM_SCENARIO`, to ``.format(urdf=...)``."""
    return ARM_SCENARIO
