"""python-control and Dask for real: the sampled loop as interconnected nlsys, and the
studies on a local Dask cluster (loopback only) give what the default pool gives."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fjrm_cg import build_controller
from fjrm_cg.cli import EXIT_OK, main
from fjrm_cg.run.interop import closed_loop_nlsys
from fjrm_cg.studies.reproduce import run_reproduce
from fjrm_cg.run.sampled import SampledDataSimulator
from fjrm_cg.studies.sweep import run_sweep
from symbolic import ScenarioParams

#: The nlsys loop and the compiled loop evaluate the same CasADi expressions in the same
#: order (CasADi's VM and generated C): agreement to rounding.
NLSYS_RTOL = 1e-9


@pytest.mark.slow
def test_nlsys_loop_reproduces_the_compiled_sampled_loop(cache_dir):
    control = pytest.importorskip("control")
    sc = ScenarioParams.section4(T=0.2)
    c = build_controller("dnismco", sc)
    Ts = 1e-4
    loop, x0 = closed_loop_nlsys(c, sc, Ts)
    T = np.arange(int(round(sc.T / Ts)) + 1) * Ts
    resp = control.input_output_response(loop, T, 0, x0)
    ref = SampledDataSimulator(sc, c, Ts, cache_dir=cache_dir).run()
    rows = np.round(ref.t / Ts).astype(int)
    q = resp.outputs[:sc.n, rows].T
    assert np.abs(q - ref.y[:, :sc.n]).max() <= NLSYS_RTOL * np.abs(ref.y[:, :sc.n]).max()
    assert loop.nstates == c.sampled_state_size + 4 * sc.n and loop.dt == Ts


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None, silence_logs=50)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


@pytest.mark.slow
def test_sweep_on_a_dask_cluster_equals_the_default_pool(dask_client, cache_dir):
    kwargs = dict(T=0.1, cache_dir=cache_dir)
    default = run_sweep(["dnismco", "lss"], 2, 7, **kwargs)
    on_dask = run_sweep(["dnismco", "lss"], 2, 7, executor=dask_client.get_executor(), **kwargs)
    assert on_dask == default


@pytest.mark.slow
def test_reproduce_on_a_dask_cluster_equals_the_default_pool(dask_client, cache_dir, tmp_path):
    run_reproduce(tmp_path / "a", T=0.1, cache_dir=cache_dir, crosscheck=False)
    run_reproduce(tmp_path / "b", T=0.1, cache_dir=cache_dir, crosscheck=False, executor=dask_client.get_executor())
    a, b = (json.loads((tmp_path / d / "comparison.json").read_text()) for d in ("a", "b"))
    assert a == b and a["passed"] is True


@pytest.mark.slow
def test_sweep_cli_takes_a_scheduler_address(dask_client, cache_dir, tmp_path):
    out = tmp_path / "s"
    assert main(["sweep", "--n", "1", "--seed", "3", "--T", "0.05", "--scheduler", dask_client.scheduler.address,
                 "--out", str(out), "--cache", str(cache_dir), "--quiet"]) == EXIT_OK
    assert json.loads((out / "sweep.json").read_text())["passed"] is True


def test_ray_executor_runs_a_sweep(cache_dir):
    pytest.importorskip("ray", reason="ray is an optional extra (pip install 'fjrm-cg[ray]')")
    from fjrm_cg.run.executors import RayExecutor
    ex = RayExecutor(num_cpus=2, include_dashboard=False)
    try:
        rows = run_sweep(["dnismco"], 1, 3, T=0.05, cache_dir=cache_dir, executor=ex)
    finally:
        ex.shutdown()
    assert rows == run_sweep(["dnismco"], 1, 3, T=0.05, cache_dir=cache_dir)


@pytest.mark.slow
def test_scheduler_that_does_not_answer_is_exit_2(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("fjrm_cg.run.executors.DASK_CONNECT_TIMEOUT", 1.0)
    assert main(["sweep", "--n", "1", "--seed", "0", "--T", "0.05", "--scheduler", "tcp://127.0.0.1:9",
                 "--out", str(tmp_path / "s")]) == 2
    assert "no Dask scheduler answers" in capsys.readouterr().err


@pytest.mark.slow
def test_tune_on_a_dask_cluster_equals_the_default_pool(dask_client, cache_dir, tmp_path):
    """issue 30 item 3: a tune's candidates leave the machine on a Dask scheduler, with the
    same search history and gains as the local process pool (the runs are deterministic)."""
    from pathlib import Path
    example = Path(__file__).resolve().parents[2] / "examples" / "vertical_2link.toml"
    records = []
    for name, extra in (("pool", []), ("dask", ["--scheduler", dask_client.scheduler.address])):
        out = tmp_path / name
        main(["tune", "--scenario", str(example), "--controller", "fsf", "--evaluations", "6", "--plants", "1",
              "--out", str(out), "--cache", str(cache_dir), "--no-figures", "--quiet", *extra])
        records.append(json.loads((out / "tune.json").read_text()))
    a, b = records
    assert a["history"] == b["history"] and a["gains"] == b["gains"] and a["scores"] == b["scores"]
