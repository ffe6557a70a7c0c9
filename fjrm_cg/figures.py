"""The paper's Figs 3-10 (tracking, position and velocity errors, torques) from runs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .plotting import pyplot
from .outputs import save_figure
from .simulate import SimulationResult

__all__ = ["FigureSpec", "PAPER_FIGURES", "figure_specs", "plot_paper_figures", "plot_reproduce_figures"]

#: Pixels per inch of the written PNG files.
DPI = 120
#: Torque axes are symmetric-log, linear within this band [N m].
TORQUE_LINTHRESH = 100.0


@dataclass(frozen=True)
class FigureSpec:
    """One figure: a quantity of one joint."""

    filename: str
    quantity: str        # "position", "position_error", "velocity_error", "torque"
    joint: int           # 1-based
    title: str


_QUANTITIES = (
    ("position", "Position tracking of joint {j}"),
    ("position_error", "Position tracking error of joint {j}"),
    ("velocity_error", "Velocity tracking error of joint {j}"),
    ("torque", "Control torque of joint {j}"),
)

#: Figures 3-10 of the paper: (number, quantity, joint).
PAPER_FIGURES = tuple((3 + 2 * k + (j - 1), q, j) for k, (q, _) in enumerate(_QUANTITIES) for j in (1, 2))


def figure_specs(n: int) -> list[FigureSpec]:
    """Figs 3-10 for joints 1-2 named ``figNN.png``; joints 3.. named ``<quantity>_joint<j>.png``."""
    titles = dict(_QUANTITIES)
    specs = [FigureSpec(filename=f"fig{num:02d}.png", quantity=q, joint=j,
                        title=f"Fig. {num}: " + titles[q].format(j=j))
             for num, q, j in PAPER_FIGURES if j <= n]
    for j in range(3, n + 1):
        specs += [FigureSpec(filename=f"{q}_joint{j}.png", quantity=q, joint=j, title=t.format(j=j))
                  for q, t in _QUANTITIES]
    return specs


_YLABEL = {
    "position": "link angle q [rad]",
    "position_error": "position error e = q - q_d [rad]",
    "velocity_error": "velocity error de = dq - dq_d [rad/s]",
    "torque": "motor torque tau [N m]",
}


def _series(r: SimulationResult, quantity: str, joint: int) -> np.ndarray:
    i = joint - 1
    if quantity == "position":
        return r.y[:, i]
    if quantity == "position_error":
        return r.e[:, i]
    if quantity == "velocity_error":
        return r.de[:, i]
    return r.tau[:, i]


Labelled = Sequence[tuple[str, SimulationResult]]


def _plot_one(spec: FigureSpec, runs: Labelled, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    # Largest excursions first, so that a chattering run does not hide the others.
    colors = {label: f"C{k}" for k, (label, _) in enumerate(runs)}
    order = sorted(runs, key=lambda lr: -float(np.abs(_series(lr[1], spec.quantity, spec.joint)).max()))
    for label, r in order:
        ax.plot(r.t, _series(r, spec.quantity, spec.joint), lw=0.9, label=label, color=colors[label])
    handles, labels = ax.get_legend_handles_labels()
    by_label = dict(zip(labels, handles))
    results = [r for _, r in runs]
    if spec.quantity == "position":
        r0 = results[0]
        ax.plot(r0.t, r0.qd[:, spec.joint - 1], "k--", lw=0.9, label="reference q_d")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(_YLABEL[spec.quantity])
    if spec.quantity == "torque":
        # Peaks span 1e2 to 1e8 N m across the controllers: a symmetric log axis keeps every
        # line readable (linear within +-100 N m).
        ax.set_yscale("symlog", linthresh=TORQUE_LINTHRESH)
        ax.set_ylabel(_YLABEL[spec.quantity] + f" (symlog, linear within +-{TORQUE_LINTHRESH:g})")
    ax.set_title(spec.title)
    ax.grid(True, alpha=0.3)
    if spec.quantity == "position":
        ax.legend(loc="upper right", fontsize=8)
    else:
        ax.legend([by_label[lab] for lab, _ in runs], [lab for lab, _ in runs], loc="upper right", fontsize=8)
    if spec.quantity != "position":
        # Enlarged view of the second half, where the steady-state behaviour shows.
        T = results[0].t[-1]
        inset = ax.inset_axes((0.42, 0.10, 0.40, 0.36))
        for label, r in order:
            tail = r.t >= 0.5 * T
            inset.plot(r.t[tail], _series(r, spec.quantity, spec.joint)[tail], lw=0.6, color=colors[label])
        if spec.quantity == "torque":
            inset.set_yscale("symlog", linthresh=TORQUE_LINTHRESH)
        inset.set_title(f"t in [{0.5 * T:g}, {T:g}] s", fontsize=7)
        inset.tick_params(labelsize=6)
        inset.grid(True, alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path, dpi=DPI)


def plot_paper_figures(results: Sequence[SimulationResult], out_dir: Path | str) -> list[Path]:
    """Write Figs 3-10 (and the extra joints' figures) for one or more runs.

    All runs must share the scenario's number of joints and horizon; each run is one line,
    labelled by its controller name.
    """
    if not results:
        raise ValueError("plot_paper_figures: no results")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = results[0].n
    runs = [(r.controller.upper(), r) for r in results]
    return [_plot_one(spec, runs, out / spec.filename) for spec in figure_specs(n)]


def plot_reproduce_figures(comparison: Labelled, table1: Labelled, table2: Labelled,
                           out_dir: Path | str) -> list[Path]:
    """Figs 3-12 of the paper: 3-4 DNISMCO's tracking, 5-10 every controller of comparisons
    I-IV, 11 the gain sets of Table 1 and 12 the RBFNN sets of Table 2 (position error of
    joint 1), each error and torque figure with an enlarged view of the second half."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = {s.filename: s for s in figure_specs(2)}
    paths = [_plot_one(specs[f"fig{k:02d}.png"], comparison[:1], out / f"fig{k:02d}.png") for k in (3, 4)]
    paths += [_plot_one(specs[f"fig{k:02d}.png"], comparison, out / f"fig{k:02d}.png") for k in range(5, 11)]
    for num, runs, what in ((11, table1, "V: gain settings of Table 1"), (12, table2, "VI: RBFNN settings of Table 2")):
        spec = FigureSpec(filename=f"fig{num:02d}.png", quantity="position_error", joint=1,
                          title=f"Fig. {num}: Position tracking error of joint 1 in {what}")
        paths.append(_plot_one(spec, runs, out / spec.filename))
    return paths
