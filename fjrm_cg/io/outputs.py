"""Files a run writes: trajectory CSV and metrics JSON, each written atomically."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ..run.simulate import SimulationError, SimulationResult

__all__ = ["save_figure", "TRAJECTORY_SIGNALS", "trajectory_columns", "trajectory_values", "write_trajectory_csv", "write_metrics_json", "write_failure_json",
           "write_json_atomic", "write_text_atomic"]


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename (the temporary file is
    removed if the write fails)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def save_figure(fig, path: Path, *, dpi: int = 120, svg: bool = False) -> Path:
    """Save a matplotlib figure atomically (temporary file, then rename) and close it; with
    ``svg`` also as ``<stem>.svg`` beside the PNG."""
    import matplotlib.pyplot as plt     # lazy: heavy, and only the commands that draw figures need it

    path.parent.mkdir(parents=True, exist_ok=True)
    targets = [path] + ([path.with_suffix(".svg")] if svg else [])
    for target in targets:
        tmp = target.with_name(f".{target.stem}.{os.getpid()}.tmp{target.suffix}")
        # a fixed date keeps the SVG the same from run to run
        fig.savefig(tmp, dpi=dpi, metadata={"Date": None} if target.suffix == ".svg" else None)
        os.replace(tmp, target)
    plt.close(fig)
    return path


def _json_safe(obj):
    """Strict JSON: non-finite floats become null (JSON has no NaN or Infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def write_json_atomic(path: Path, data: dict) -> Path:
    """Write ``data`` as strict JSON (non-finite numbers as null) through a rename."""
    return write_text_atomic(path, json.dumps(_json_safe(data), indent=2, sort_keys=False, allow_nan=False) + "\n")


#: The signals of a trajectory CSV, in column order, each with one column per joint (after t):
#: q [rad], q_d [rad], e = q - q_d [rad], dq [rad/s], dq_d [rad/s], qm [rad], dqm [rad/s],
#: tau [N m] (docs/getting-started.md "Outputs").  simulate's trajectory.csv and the generated
#: demo's CSV both have these columns.
TRAJECTORY_SIGNALS = ("q", "q_d", "e", "dq", "dq_d", "qm", "dqm", "tau")


def trajectory_columns(n: int) -> list[str]:
    """The header of a trajectory CSV of an ``n``-joint arm: ``t``, then ``<signal><joint>``
    (joints from 1) for each of :data:`TRAJECTORY_SIGNALS`: ``t,q1..qn,q_d1..q_dn,e1..en,
    dq1..dqn,dq_d1..dq_dn,qm1..qmn,dqm1..dqmn,tau1..taun``."""
    return ["t"] + [f"{signal}{i + 1}" for signal in TRAJECTORY_SIGNALS for i in range(n)]


def trajectory_values(t, y, q_d, dq_d, tau, n: int) -> list:
    """The blocks of a trajectory CSV row in :func:`trajectory_columns` order, from the time,
    the plant state ``y = [q; dq; qm; dqm]``, the reference and the torque: numpy rows
    (``y`` of shape (rows, 4n), stacked by ``np.column_stack``) or CasADi column vectors
    (stacked by ``vertcat``, the generated demo's row kernel), so that both CSVs compute their
    columns here."""
    q, dq, qm, dqm = (y[:, k * n:(k + 1) * n] if isinstance(y, np.ndarray) else y[k * n:(k + 1) * n]
                      for k in range(4))
    return [t, q, q_d, q - q_d, dq, dq_d, qm, dqm, tau]


#: Rows of trajectory.csv formatted at a time.
_CSV_BLOCK = 50_000


def write_trajectory_csv(result: SimulationResult, path: Path) -> Path:
    """One row per recorded sample (every millisecond, t = 0 and T included) with
    :func:`trajectory_columns` columns."""
    n = result.n
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w") as fh:      # streamed in blocks: memory does not grow with the run
        fh.write(",".join(trajectory_columns(n)) + "\n")
        for a in range(0, result.t.size, _CSV_BLOCK):
            b = a + _CSV_BLOCK
            data = np.column_stack(trajectory_values(result.t[a:b], result.y[a:b], result.qd[a:b],
                                                     result.dqd[a:b], result.tau[a:b], n))
            np.savetxt(fh, data, delimiter=",", fmt="%.12g")
    os.replace(tmp, path)
    return path


def _run_info(result_or_scenario_name: str, controller: str, links: int) -> dict:
    return {"controller": controller, "scenario": result_or_scenario_name, "links": links}


def write_metrics_json(result: SimulationResult, path: Path, *, extra: dict | None = None) -> Path:
    """``metrics.json``: per-joint lists of the metrics plus run information (and ``extra``
    keys: the torque split of ``simulate``)."""
    data = _run_info(result.scenario.name, result.controller, result.n)
    data.update(result.metrics.as_dict())
    data.update(extra or {})
    data["passed"] = bool(result.metrics.constraint_held)     # the run ended, |e_i| < ka_i throughout
    return write_json_atomic(path, data)


def write_failure_json(error: SimulationError, *, scenario_name: str, controller: str, links: int,
                       path: Path, T: float | None = None, dt: float | None = None,
                       command: str | None = None, extra: dict | None = None) -> Path:
    """A ``metrics.json`` that records a failed run (what was run, where it stopped) and
    claims no metrics."""
    data = _run_info(scenario_name, controller, links)
    data.update({"status": "failed", "passed": False, "command": command, "T": T, "dt": dt, "error": str(error),
                 "kind": error.kind, "time": error.time, "joint": error.joint})
    data.update(extra or {})
    return write_json_atomic(path, data)
