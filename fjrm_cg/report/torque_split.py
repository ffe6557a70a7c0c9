"""Where the torque goes (docs/robot.md "Where the torque goes"): a recorded run's commanded
torque split into its law's terms (:attr:`symbolic.Controller.torque_split`; DNISMCO's
``TORQUE_TERMS``: feedback, integral, barrier, feedforward, nn, do, filters), each term's peak
and RMS per joint, and its figure.  The terms sum to the commanded torque before the limit,
so the one that asks for the excess is the one to change.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from symbolic import Controller, build_reference

from ..run.metrics import PartialRun, SimulationResult
from ..io.outputs import save_figure
from .plotting import pyplot

__all__ = ["SPLIT_MAX_VALUES", "TorqueSplit", "torque_split", "split_figure", "stopped_run_figure"]

#: The most controller-state values a run records for the split (rows x nx; 8e6 doubles are
#: 64 MB: a 7-joint DNISMCO, nx = 651, over 10 s at 1 ms is 6.5e6); a longer run skips the
#: split, saying so.
SPLIT_MAX_VALUES = 8_000_000


@dataclass(frozen=True)
class TorqueSplit:
    """The commanded torque's terms over a run.

    Attributes
    ----------
    terms : tuple of str
        Their names, in the law's order.
    t : (rows,) [s]
    values : (terms, rows, n) [N m]
    """

    terms: tuple[str, ...]
    t: np.ndarray
    values: np.ndarray

    def peak(self) -> dict[str, list[float]]:
        """max |term| per joint [N m], by term."""
        return {k: np.abs(self.values[i]).max(axis=0).tolist() for i, k in enumerate(self.terms)}

    def rms(self) -> dict[str, list[float]]:
        """RMS of each term per joint [N m], by term."""
        return {k: np.sqrt(np.mean(self.values[i] ** 2, axis=0)).tolist() for i, k in enumerate(self.terms)}

    def as_dict(self) -> dict:
        return {"terms": list(self.terms), "peak": self.peak(), "rms": self.rms()}


def torque_split(controller: Controller, result: SimulationResult | PartialRun) -> TorqueSplit | None:
    """The split of ``result``'s recorded rows (which must hold the controller state:
    ``run(record_xi=True)``), or None when the controller names no terms."""
    if controller.torque_split is None:
        return None
    if result.xi is None:
        raise ValueError("torque_split: the run recorded no controller state (run(record_xi=True))")
    f = controller.torque_split
    rows = result.t.size
    y = result.y.T
    if controller.reference_inputs:        # a runtime reference: q_d, dq_d, ddq_d after the plant state
        ref = build_reference(result.scenario.reference).map(rows)(result.t[None, :])
        y = np.vstack([y, *(np.asarray(v, dtype=float) for v in ref)])
    # the sampled-data loop records xs = [xi; history; sensor memory]: xi leads
    out = f.map(rows)(result.t[None, :], y, result.xi[:, :controller.nx].T)
    out = out if isinstance(out, (list, tuple)) else [out]
    values = np.stack([np.asarray(v, dtype=float).T for v in out])
    return TorqueSplit(terms=tuple(f.name_out()), t=result.t, values=values)


def split_figure(split: TorqueSplit, limit, path: Path) -> Path:
    """One panel per joint: each term over time, the torque limit dashed (when there is one)."""
    plt = pyplot()
    n = split.values.shape[2]
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.9 * n + 0.8), sharex=True, squeeze=False)
    for j in range(n):
        ax = axes[j, 0]
        for i, name in enumerate(split.terms):
            ax.plot(split.t, split.values[i, :, j], lw=0.9, label=name)
        if limit is not None:
            for sign in (1, -1):
                ax.axhline(sign * limit[j], color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"joint {j + 1} [N m]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(ncol=4, fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Where the torque goes: the commanded torque's terms (their sum, before the limit)")
    fig.tight_layout()
    return save_figure(fig, path)


def stopped_run_figure(run: PartialRun, ka, limit, why: str, path: Path) -> Path:
    """A stopped run's rows: e per joint against +-ka, and tau against the limit, up to the
    stop (the paper's figures need a whole run's envelopes)."""
    plt = pyplot()
    n = run.n
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for j in range(n):
        axes[0].plot(run.t, run.e[:, j], lw=0.9, label=f"joint {j + 1}")
        axes[1].plot(run.t, run.tau[:, j], lw=0.9, label=f"joint {j + 1}")
    for sign in (1, -1):
        for j in range(n):
            axes[0].axhline(sign * ka[j], color="k", ls="--", lw=0.6)
            if limit is not None:
                axes[1].axhline(sign * limit[j], color="k", ls="--", lw=0.6)
    axes[0].set_ylabel("e = q - q_d [rad]")
    axes[1].set_ylabel("tau [N m]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(ncol=min(n, 7), fontsize=7)
    fig.suptitle(f"The run up to its stop: {why}"[:110], fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
