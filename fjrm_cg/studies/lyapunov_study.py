"""The theorem's conclusion along real trajectories (issue 11, docs/verification.md "Verification"): the terms
of V3 (52) and its exact derivative along the Section 4 run of DNISMCO and of each baseline of
its family, the frontier of (81) (for each vartheta the smallest N with dV3/dt <= -vartheta V3 + N
over the run and over its second half t >= T/2), and the bound on |e| that the second half's N
implies, against the measured tail error.  There is no check of (81) at points of a box: on any
compact box inside |e| < ka some finite N covers it, so such a check is decided by the choice of
box and of N, not by the controller (docs/verification.md "The theorem's conclusion along real
runs is vacuous")."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from symbolic import Controller, ScenarioParams
from verification.lyapunov_chain import TERM_NAMES, least_squares_weights, lyapunov_terms

from ..controllers import build_controller
from ..io.outputs import save_figure
from ..report.plotting import pyplot
from ..run.metrics import SimulationResult
from ..run.simulate import SimulationError, Simulator

__all__ = ["FAMILY", "VARTHETAS", "LyapunovRun", "lyapunov_runs", "plot_lyapunov",
           "implied_bound"]

#: The controllers of the study: DNISMCO and the baselines of its family.
FAMILY = ("dnismco", "lss", "nnc", "nn_tsmd", "snnc")
#: The vartheta of the frontier [1/s]; 1 is the paper's for Section 4 (min(2 k1 - k2, 1, ...)).
VARTHETAS = (0.01, 0.1, 1.0, 10.0, 50.0)


def implied_bound(V3_0: float, N: float, vartheta: float, T_tail: float, ka: tuple[float, ...]) -> tuple[float, ...]:
    """|e_i| on t >= T_tail implied by dV3/dt <= -vartheta V3 + N: V3 <= V3(0) e^(-vartheta T_tail)
    + N/vartheta, and 1/2 ln(ka_i^2/(ka_i^2 - e_i^2)) <= V3 (the BLF term (16) is part of V3):
    |e_i| <= ka_i sqrt(1 - exp(-2 V3_bound)) [rad]."""
    bound = V3_0 * math.exp(-vartheta * T_tail) + max(N, 0.0) / vartheta
    return tuple(k * math.sqrt(-math.expm1(-2.0 * bound)) for k in ka)


@dataclass(frozen=True)
class LyapunovRun:
    """One controller's run: the V3 terms and dV3/dt at the recorded samples, the frontier and
    the implied bounds."""

    controller: str
    t: np.ndarray
    terms: dict[str, np.ndarray]           # TERM_NAMES -> (K,)
    dV3: np.ndarray
    frontier: tuple[tuple[float, float], ...]   # (vartheta, N) over the whole run
    tail_frontier: tuple[tuple[float, float], ...]   # (vartheta, N) over t >= T/2
    implied: tuple[tuple[float, tuple[float, ...]], ...]   # (vartheta, bound per joint) on t >= T/2
    measured_tail: tuple[float, ...]
    ls_residual: float
    W_star: dict[str, np.ndarray]          # the ideal weights of (53) the terms use
    status: str = "ok"
    nonfinite: int = 0                     # samples where dV3/dt is not finite (left out of N)


def _simulate(scenario: ScenarioParams, name: str, cache_dir: Path | None):
    controller = build_controller(name, scenario)
    return controller, Simulator(scenario, controller, cache_dir=cache_dir).run(record_xi=True)


def _terms_along(scenario: ScenarioParams, controller, res, W_star: dict) -> list[np.ndarray]:
    F = lyapunov_terms(scenario, controller, W_star).function
    X = np.hstack([res.y, res.xi])
    return [np.asarray(v).ravel() for v in F.map(len(res.t))(res.t[None, :], X.T)]


def _max(v: np.ndarray, keep: np.ndarray) -> float:
    return float(np.max(v[keep])) if keep.any() else float("nan")


def lyapunov_runs(scenario: ScenarioParams, *, names: tuple[str, ...] = FAMILY,
                  cache_dir: Path | None = None, dnismco_run: tuple[Controller, SimulationResult] | None = None
                  ) -> list[LyapunovRun]:
    """The study over ``names`` (W* fitted once, on the DNISMCO run's states; that run is
    simulated once and serves both).

    Parameters
    ----------
    scenario : the plant, gains, reference and horizon of every run.
    names : the controllers (registry names), DNISMCO's family by default.
    cache_dir : the compile cache of the simulators.
    dnismco_run : (controller, result recorded with ``record_xi=True``) of the scenario's
        DNISMCO run when the caller has it (``fjrm-cg verify`` simulates it for the
        linearisation), so that it is not simulated again.

    Returns
    -------
    list of LyapunovRun : one per name, in order; a failed run has ``status`` saying why.

    Raises
    ------
    ValueError
        ``dnismco_run`` is not a DNISMCO run with its controller state recorded.
    """
    if dnismco_run is not None and (dnismco_run[1].xi is None or dnismco_run[0].name != "dnismco"):
        raise ValueError("lyapunov_runs: dnismco_run must be a DNISMCO run recorded with record_xi=True")
    dnismco = dnismco_run if dnismco_run is not None else _simulate(scenario, "dnismco", cache_dir)
    W_star, ls_residual = least_squares_weights(scenario, dnismco[1].y)
    runs = []
    for name in names:
        try:
            controller, res = dnismco if name == "dnismco" else _simulate(scenario, name, cache_dir)
        except SimulationError as exc:
            runs.append(LyapunovRun(controller=name, t=np.zeros(0), terms={}, dV3=np.zeros(0), frontier=(),
                                    tail_frontier=(), implied=(), measured_tail=(), ls_residual=ls_residual,
                                    W_star=W_star, status=f"run failed: {exc}"))
            continue
        out = _terms_along(scenario, controller, res, W_star)
        V3, dV3 = out[5], out[6]
        tail = res.t >= scenario.T / 2
        finite = np.isfinite(dV3) & np.isfinite(V3)     # NN-TSMD's fractional powers: no derivative at 0
        frontier = tuple((th, _max(dV3 + th * V3, finite)) for th in VARTHETAS)
        tail_frontier = tuple((th, _max(dV3 + th * V3, finite & tail)) for th in VARTHETAS)
        i_half = int(np.argmax(tail))
        implied = tuple((th, implied_bound(float(V3[i_half]), N, th, 0.0, scenario.gains.ka))
                        for th, N in tail_frontier)
        runs.append(LyapunovRun(controller=name, t=res.t, terms=dict(zip(TERM_NAMES, out[:6])), dV3=dV3,
                                frontier=frontier, tail_frontier=tail_frontier, implied=implied,
                                measured_tail=tuple(float(v) for v in res.metrics.tail_max_abs_e),
                                ls_residual=ls_residual, W_star=W_star, nonfinite=int(np.sum(~finite))))
    return runs


def plot_lyapunov(runs: list[LyapunovRun], path: Path) -> Path:
    """``lyapunov.png``: the terms of V3 against time, log scale, one panel per controller."""
    plt = pyplot()
    ok = [r for r in runs if r.status == "ok"]
    fig, axes = plt.subplots(len(ok), 1, figsize=(8, 2.4 * len(ok)), sharex=True, squeeze=False)
    for ax, r in zip(axes[:, 0], ok):
        for k, name in enumerate(TERM_NAMES):      # a fixed colour per term, absent terms left out
            v = np.abs(r.terms[name])
            if np.any(v > 0):
                ax.semilogy(r.t, np.maximum(v, 1e-300), color=f"C{k}", lw=1.8 if name == "V3" else 1.0,
                            ls="--" if name == "V3" else "-", label=name)
        ax.set_ylim(bottom=max(1e-14, min(np.abs(r.terms["V1 (BLF)"]).min() * 0.1, 1e-3)))
        ax.set_title(r.controller, fontsize=9)
        ax.set_ylabel("value")
    axes[0, 0].legend(fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return save_figure(fig, Path(path))
