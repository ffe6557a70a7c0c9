"""Files a run writes: trajectory CSV and metrics JSON, each written atomically."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from .simulate import SimulationError, SimulationResult

__all__ = ["save_figure", "trajectory_header", "write_trajectory_csv", "write_metrics_json", "write_failure_json",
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


def trajectory_header(n: int) -> list[str]:
    """``t,q1..qn,qd1..qdn,dq1..dqn,dqd1..dqdn,qm1..qmn,tau1..taun``."""
    cols = ["t"]
    for stem in ("q", "qd", "dq", "dqd", "qm", "tau"):
        cols += [f"{stem}{i + 1}" for i in range(n)]
    return cols


#: Rows of trajectory.csv formatted at a time.
_CSV_BLOCK = 50_000


def write_trajectory_csv(result: SimulationResult, path: Path) -> Path:
    """One row per recorded sample (every millisecond) with :func:`trajectory_header` columns."""
    n = result.n
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w") as fh:      # streamed in blocks: memory does not grow with the run
        fh.write(",".join(trajectory_header(n)) + "\n")
        for a in range(0, result.t.size, _CSV_BLOCK):
            b = a + _CSV_BLOCK
            data = np.column_stack([result.t[a:b], result.y[a:b, :n], result.qd[a:b], result.y[a:b, n:2 * n],
                                    result.dqd[a:b], result.y[a:b, 2 * n:3 * n], result.tau[a:b]])
            np.savetxt(fh, data, delimiter=",", fmt="%.12g")
    os.replace(tmp, path)
    return path


def _run_info(result_or_scenario_name: str, controller: str, links: int) -> dict:
    return {"controller": controller, "scenario": result_or_scenario_name, "links": links}


def write_metrics_json(result: SimulationResult, path: Path) -> Path:
    """``metrics.json``: per-joint lists of the metrics plus run information."""
    data = _run_info(result.scenario.name, result.controller, result.n)
    data.update(result.metrics.as_dict())
    data["passed"] = bool(result.metrics.constraint_held)     # the run ended, |e_i| < ka_i throughout
    return write_json_atomic(path, data)


def write_failure_json(error: SimulationError, *, scenario_name: str, controller: str, links: int,
                       path: Path, T: float | None = None, dt: float | None = None,
                       command: str | None = None) -> Path:
    """A ``metrics.json`` that records a failed run (what was run, where it stopped) and
    claims no metrics."""
    data = _run_info(scenario_name, controller, links)
    data.update({"status": "failed", "passed": False, "command": command, "T": T, "dt": dt, "error": str(error),
                 "kind": error.kind, "time": error.time, "joint": error.joint})
    return write_json_atomic(path, data)
