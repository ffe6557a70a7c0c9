"""The paper's Figs 3-12 (tracking, position and velocity errors, torques) from runs
(docs/study.md "Figures").

Errors and torques are drawn from every integration step, reduced to a min/max envelope per
pixel column (:class:`~fjrm_cg.run.metrics.Envelope`), so every peak shows and files stay
small.  A run whose peak is far above the others' (NN-TSMD's 1e8 N m torques) gets its own
panel instead of flattening them; each error figure has an enlarged, labelled view of the
second half with a range taken from the data it shows, and the +-ka bounds; each
controller keeps its colour (the registry's, colour-blind safe) in every figure; SVG beside
each PNG.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from symbolic import CONTROLLERS

from ..run.metrics import Envelope, SimulationResult
from ..io.outputs import save_figure
from .plotting import pyplot

__all__ = ["FigureSpec", "FigureJob", "StyledRun", "PAPER_FIGURES", "figure_filename", "figure_specs", "plot_paper_figures", "plot_reproduce_figures",
           "reproduce_figure_jobs", "draw_figures",
           "OUTLIER_FACTOR", "SETTING_STYLES"]

#: Pixels per inch of the written PNG files.
DPI = 120
#: A run whose peak exceeds this many times the median of the others' peaks goes to its own panel.
OUTLIER_FACTOR = 20.0
#: Line styles and markers of the gain settings in Figs 11 and 12 (the curves nearly coincide).
SETTING_STYLES = (("-", None), ("--", "o"), (":", "s"), ("-.", "^"))
#: Colours of runs that are not the registry's controllers (gain settings), colour-blind safe.
_SETTING_COLORS = ("#0072B2", "#E69F00", "#D55E00", "#009E73")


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

_SIGNAL = {"position_error": "e", "velocity_error": "de", "torque": "tau"}
_YLABEL = {
    "position": "link angle q [rad]",
    "position_error": "position error e = q - q_d [rad]",
    "velocity_error": "velocity error de = dq - dq_d [rad/s]",
    "torque": "motor torque tau [N m]",
}
_SHORT = {"position_error": "e [rad]", "velocity_error": "de [rad/s]", "torque": "tau [N m]"}


def figure_filename(number: int, joint: int | None = None) -> str:
    """The file name of every figure of a run, one rule for any number of joints.

    Parameters
    ----------
    number : the paper's figure number (3-12).
    joint : None for the paper's Fig. ``number`` itself; for a joint beyond the paper's two,
        that joint, ``number`` being the joint-1 figure of the quantity drawn (3 position,
        5 position error, 7 velocity error, 9 torque).

    Returns
    -------
    str : ``figNN.png`` (Fig. NN, e.g. ``fig05.png``), or ``figNN_jointJ.png`` (the quantity
        of Fig. NN for joint J, e.g. ``fig05_joint3.png``: the position error of joint 3).
    """
    return f"fig{number:02d}" + ("" if joint is None else f"_joint{joint}") + ".png"


def figure_specs(n: int) -> list[FigureSpec]:
    """The figures of an ``n``-joint run (:func:`figure_filename`): Figs 3-10 for joints 1-2,
    then for each joint j >= 3 the four quantities, named after the quantity's joint-1 figure."""
    titles = dict(_QUANTITIES)
    specs = [FigureSpec(filename=figure_filename(num), quantity=q, joint=j,
                        title=f"Fig. {num}: " + titles[q].format(j=j))
             for num, q, j in PAPER_FIGURES if j <= n]
    first = {q: num for num, q, j in PAPER_FIGURES if j == 1}
    for j in range(3, n + 1):
        specs += [FigureSpec(filename=figure_filename(first[q], j), quantity=q, joint=j,
                             title=f"As Fig. {first[q]}: " + t.format(j=j))
                  for q, t in _QUANTITIES]
    return specs


@dataclass(frozen=True)
class StyledRun:
    """A run as a figure draws it: its legend label, colour, line style and marker."""
    label: str
    result: SimulationResult
    color: str
    style: str = "-"
    marker: str | None = None


Labelled = Sequence[tuple[str, SimulationResult]]


def _styled(runs: Labelled, *, settings: bool) -> list[StyledRun]:
    """Colours by controller (the registry's), or for gain settings by position, with styles."""
    out = []
    for k, (label, r) in enumerate(runs):
        if settings:
            style, marker = SETTING_STYLES[k % len(SETTING_STYLES)]
            out.append(StyledRun(label, r, _SETTING_COLORS[k % len(_SETTING_COLORS)], style, marker))
        else:
            entry = CONTROLLERS.get(r.controller)
            out.append(StyledRun(label, r, entry.color if entry is not None else "#000000"))
    return out


def _envelope_line(env: Envelope, signal: str, joint: int) -> tuple[np.ndarray, np.ndarray]:
    """A polyline through each column's min and max: a line where they coincide, a band where
    the signal chatters; every peak of every step is on it."""
    lo, hi = env.signal(signal, joint)
    t = env.centres
    keep = np.isfinite(lo)
    t, lo, hi = t[keep], lo[keep], hi[keep]
    x = np.repeat(t, 2)
    y = np.empty(2 * t.size)
    y[0::4], y[1::4] = lo[0::2], hi[0::2]       # lo, hi, hi, lo, ...: no long diagonals
    y[2::4], y[3::4] = hi[1::2], lo[1::2]
    return x, y


def _peak(run: StyledRun, spec: FigureSpec, tail: bool) -> float:
    env = run.result.tail_envelope if tail else run.result.envelope
    lo, hi = env.signal(_SIGNAL[spec.quantity], spec.joint)
    return float(np.nanmax(np.abs(np.concatenate([lo, hi]))))


def _outliers(runs: list[StyledRun], spec: FigureSpec) -> set[str]:
    """Runs whose tail peak is far above the median of the others' (their own panel)."""
    if len(runs) < 3:
        return set()
    peaks = {r.label: _peak(r, spec, tail=True) for r in runs}
    out = set()
    for label, p in peaks.items():
        others = [v for k, v in peaks.items() if k != label]
        if p > OUTLIER_FACTOR * float(np.median(others)):
            out.add(label)
    return out


def _draw(ax, runs: list[StyledRun], spec: FigureSpec, *, tail: bool, lw: float, first_on_top: bool = False) -> None:
    # The first run (the paper's controller, or the original setting) is a wide, light band
    # underneath; the others are thin lines on top: where the traces coincide each stays
    # visible.  The legend keeps the given order.
    for k, run in enumerate(runs):
        env = run.result.tail_envelope if tail else run.result.envelope
        x, y = _envelope_line(env, _SIGNAL[spec.quantity], spec.joint)
        first = k == 0 and len(runs) > 1
        band = first and not first_on_top      # on the outliers' axis the first run is a line on top
        ax.plot(x, y, lw=lw * (3.0 if band else (1.6 if first else 0.8)), color=run.color, ls=run.style,
                label=run.label, alpha=0.45 if band else 1.0, marker=run.marker, markersize=3.5,
                # markers of different runs at different places, so coinciding curves show
                markevery=(k * max(1, x.size // 12) // max(1, len(runs)), max(1, x.size // 12)),
                zorder=(1 if band else 10) if first else 2 + k)
    handles, labels = ax.get_legend_handles_labels()
    order = {run.label: k for k, run in enumerate(runs)}
    pairs = sorted(zip(handles, labels), key=lambda hl: order.get(hl[1], len(order)))
    ax._fjrm_legend = pairs         # read by _legend


def _legend(ax) -> None:
    pairs = getattr(ax, "_fjrm_legend", [])
    handles, labels = ax.get_legend_handles_labels()
    extra = [(h, lab) for h, lab in zip(handles, labels) if lab not in {p[1] for p in pairs}]
    items = pairs + extra
    ax.legend([h for h, _ in items], [lab for _, lab in items], loc="lower left", fontsize=7, ncol=2)


def _clip_transient(ax, runs: list[StyledRun], spec: FigureSpec) -> None:
    """Limit the main axes to the run after its first 2% when the t = 0 transient is far
    larger, and say how large it was."""
    sig = _SIGNAL[spec.quantity]
    full = max(_peak(r, spec, tail=False) for r in runs)
    later = 0.0
    for r in runs:
        env = r.result.envelope
        lo, hi = env.signal(sig, spec.joint)
        keep = env.centres >= env.t0 + 0.02 * (env.t1 - env.t0)
        later = max(later, float(np.nanmax(np.abs(np.concatenate([lo[keep], hi[keep]])))))
    if later > 0 and full > 1.5 * later:
        ax.set_ylim(-1.3 * later, 1.3 * later)
        ax.text(0.01, 0.97, f"axes clipped: the start reaches |{_SHORT[spec.quantity].split()[0]}| = {full:.3g}",
                transform=ax.transAxes, fontsize=7, va="top", color="0.3")


def _ka_bounds(ax, runs: list[StyledRun], spec: FigureSpec) -> None:
    ka = runs[0].result.scenario.gains.ka[spec.joint - 1]
    for sign in (-1, 1):
        ax.axhline(sign * ka, color="0.35", ls="--", lw=0.8, label="+-ka (output constraint)" if sign > 0 else None)


def _torque_limit(ax, runs: list[StyledRun], spec: FigureSpec) -> None:
    """+-torque_limit of the joint (the actuators' limit the plant's input saturates at), when
    the scenario has one, and the time the first run spent there."""
    r0 = runs[0].result
    limit = r0.scenario.torque_limit
    if limit is None:
        return
    L = limit[spec.joint - 1]
    at = r0.metrics.saturated_s[spec.joint - 1] if r0.metrics.saturated_s is not None else 0.0
    for sign in (-1, 1):
        ax.axhline(sign * L, color="#CC79A7", ls=":", lw=1.0,
                   label=f"+-torque limit {L:g} N m ({runs[0].label}: {at:.3g} s at it)" if sign > 0 else None)


def _inset(ax, runs: list[StyledRun], spec: FigureSpec) -> None:
    """The second half enlarged, its range from the data it shows, axes labelled."""
    T = runs[0].result.metrics.T
    inset = ax.inset_axes((0.50, 0.56, 0.47, 0.38))
    _draw(inset, runs, spec, tail=True, lw=0.6)
    peak = max(_peak(r, spec, tail=True) for r in runs)
    inset.set_ylim(-1.1 * peak, 1.1 * peak)
    inset.set_xlim(0.5 * T, T)
    inset.set_xlabel("t [s]", fontsize=7, labelpad=1)
    inset.set_ylabel(_SHORT[spec.quantity], fontsize=7, labelpad=1)
    inset.set_title(f"second half, t in [{0.5 * T:g}, {T:g}] s", fontsize=7)
    inset.tick_params(labelsize=6)
    inset.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
    inset.yaxis.get_offset_text().set_fontsize(6)
    inset.grid(True, alpha=0.3)


def _position(spec: FigureSpec, runs: list[StyledRun], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    i = spec.joint - 1
    r0 = runs[0].result
    for run in runs:
        ax.plot(run.result.t, run.result.y[:, i], lw=1.0, color=run.color, ls=run.style, label=run.label)
    ax.plot(r0.t, r0.qd[:, i], color="k", ls="--", lw=0.9, label="reference q_d")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(_YLABEL["position"])
    ax.set_title(spec.title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    # Enlarged view where q and q_d differ: the start, until |e| falls below a tenth of its
    # initial size.
    e = np.abs(r0.e[:, i])
    below = np.flatnonzero(e < 0.1 * max(e[0], 1e-12))
    t_end = float(r0.t[below[0]]) * 1.5 if below.size and below[0] > 0 else 0.05 * r0.metrics.T
    t_end = min(max(t_end, 10 * (r0.t[1] - r0.t[0]) if r0.t.size > 1 else 1e-3), r0.metrics.T)
    # room above the curves for the enlarged view
    ys = np.concatenate([r0.qd[:, i]] + [run.result.y[:, i] for run in runs])
    lo, hi = float(ys.min()), float(ys.max())
    ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.95 * (hi - lo))
    inset = ax.inset_axes((0.30, 0.60, 0.42, 0.32))
    win = r0.t <= t_end
    for run in runs:
        inset.plot(run.result.t[win], run.result.y[win, i], lw=0.9, color=run.color, ls=run.style)
    inset.plot(r0.t[win], r0.qd[win, i], color="k", ls="--", lw=0.8)
    inset.set_title(f"start, t in [0, {t_end:.3g}] s", fontsize=7)
    inset.set_xlabel("t [s]", fontsize=7, labelpad=1)
    inset.set_ylabel("q [rad]", fontsize=7, labelpad=1)
    inset.tick_params(labelsize=6)
    inset.grid(True, alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path, dpi=DPI, svg=True)


def _errors_or_torque(spec: FigureSpec, runs: list[StyledRun], path: Path) -> Path:
    plt = pyplot()
    loud = _outliers(runs, spec)
    quiet = [r for r in runs if r.label not in loud]
    # the outliers' own axis also shows the first run, for scale (a line near zero there)
    scale = [runs[0]] if runs[0].label not in loud else []
    panels = [quiet] + ([scale + [r for r in runs if r.label in loud]] if loud else [])
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 4.2 if len(panels) == 1 else 6.6), sharex=True,
                             squeeze=False, gridspec_kw={"height_ratios": [2.2, 1][:len(panels)]})
    for k, (ax, group) in enumerate(zip(axes[:, 0], panels)):
        _draw(ax, group, spec, tail=False, lw=0.9, first_on_top=k > 0)
        if spec.quantity == "position_error":
            _ka_bounds(ax, group, spec)
        if spec.quantity == "torque":
            _torque_limit(ax, group, spec)
        if k == 0:
            # the main axes show the run; the t = 0 transient is clipped to the error bound
            # (or the second-largest peak for torques) so the rest of the run stays readable
            if spec.quantity == "position_error":
                ka = group[0].result.scenario.gains.ka[spec.joint - 1]
                ax.set_ylim(-1.15 * ka, 1.15 * ka)
            else:
                _clip_transient(ax, group, spec)
            _inset(ax, group, spec)
        else:
            ax.set_title("runs whose peaks are over "
                         f"{OUTLIER_FACTOR:g}x the others' (own axis"
                         + (f", with {scale[0].label} for scale" if scale else "") + "): "
                         + ", ".join(r.label for r in group if r.label in loud), fontsize=8)
        ax.set_ylabel(_YLABEL[spec.quantity] if k == 0 else _SHORT[spec.quantity])
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1, 0].set_xlabel("time t [s] (every integration step: min/max per pixel column)")
    axes[0, 0].set_title(spec.title)
    fig.tight_layout()
    return save_figure(fig, path, dpi=DPI, svg=True)


def _plot_one(spec: FigureSpec, runs: list[StyledRun], path: Path) -> Path:
    if spec.quantity == "position":
        return _position(spec, runs, path)
    return _errors_or_torque(spec, runs, path)


def plot_paper_figures(results: Sequence[SimulationResult], out_dir: Path | str) -> list[Path]:
    """Write Figs 3-10 (and the extra joints' figures) for one or more runs.

    All runs must share the scenario's number of joints and horizon; each run is one line,
    labelled by its controller's registry label.
    """
    if not results:
        raise ValueError("plot_paper_figures: no results")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = results[0].n
    runs = _styled([(CONTROLLERS[r.controller].label if r.controller in CONTROLLERS else r.controller, r)
                    for r in results], settings=False)
    return [_plot_one(spec, runs, out / spec.filename) for spec in figure_specs(n)]


@dataclass(frozen=True)
class FigureJob:
    """One figure to draw: its spec, its styled runs and its file (picklable, so that a pool
    worker can draw it)."""

    spec: FigureSpec
    runs: tuple[StyledRun, ...]
    path: Path


def draw_figures(jobs: Sequence[FigureJob]) -> list[Path]:
    """Draw ``jobs`` in order; the written paths."""
    return [_plot_one(j.spec, list(j.runs), j.path) for j in jobs]


def reproduce_figure_jobs(comparison: Labelled, table1: Labelled, table2: Labelled,
                          out_dir: Path | str) -> list[FigureJob]:
    """The jobs of :func:`plot_reproduce_figures`, in figure order."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = {s.filename: s for s in figure_specs(2)}
    comp = tuple(_styled(comparison, settings=False))
    jobs = [FigureJob(specs[figure_filename(k)], comp[:1], out / figure_filename(k)) for k in (3, 4)]
    jobs += [FigureJob(specs[figure_filename(k)], comp, out / figure_filename(k)) for k in range(5, 11)]
    for num, runs, what in ((11, table1, "V: gain settings of Table 1"), (12, table2, "VI: RBFNN settings of Table 2")):
        spec = FigureSpec(filename=figure_filename(num), quantity="position_error", joint=1,
                          title=f"Fig. {num}: Position tracking error of joint 1 in {what}")
        jobs.append(FigureJob(spec, tuple(_styled(runs, settings=True)), out / spec.filename))
    return jobs


def plot_reproduce_figures(comparison: Labelled, table1: Labelled, table2: Labelled,
                           out_dir: Path | str) -> list[Path]:
    """Figs 3-12 of the paper: 3-4 DNISMCO's tracking, 5-10 every controller of comparisons
    I-IV, 11 the gain sets of Table 1 and 12 the RBFNN sets of Table 2 (position error of
    joint 1), each error and torque figure with an enlarged view of the second half."""
    return draw_figures(reproduce_figure_jobs(comparison, table1, table2, out_dir))
