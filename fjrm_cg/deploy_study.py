"""Deployment study: the sampled-data DNISMCO over a range of controller sample times Ts."""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence


from symbolic import HOLDS, ParameterError, ScenarioParams, controller_entry
from symbolic.params import MAX_STEPS

from .claim_rules import format_metric
from .plotting import pyplot
from .pool import study_pool
from .progress import SILENT, Reporter, collect
from .outputs import save_figure, write_json_atomic, write_text_atomic
from .sampled import SampledDataSimulator
from .simulate import SimulationError

__all__ = ["DEFAULT_TS_GRID", "TAIL_BOUND", "DeployRow", "run_deploy_study", "largest_ts_within",
           "write_deploy_study"]

#: Sample times of the study [s], 1e-5 to 2e-3.
DEFAULT_TS_GRID = (1e-5, 2e-5, 5e-5, 1e-4, 1.5e-4, 2e-4, 3e-4, 4e-4, 5e-4, 7e-4, 1e-3, 1.5e-3, 2e-3)
#: The tracking requirement the study reports against [rad] (the paper's order of 1e-4).
TAIL_BOUND = 1e-4


@dataclass(frozen=True)
class DeployRow:
    """One sampled-data run."""

    Ts: float                                   # [s]
    hold: str                                   # update input model, "foh" or "zoh"
    status: str                                 # "ok", "constraint" or "non-finite"
    tail_max_abs_e: tuple[float, ...] | None    # [rad], per joint
    max_abs_tau: tuple[float, ...] | None       # [N m], per joint
    failed_at: float | None                     # [s]
    failed_joint: int | None
    message: str
    wall_s: float

    @property
    def within_bound(self) -> bool:
        return self.status == "ok" and max(self.tail_max_abs_e or (float("inf"),)) <= TAIL_BOUND


def _run_one(name: str, scenario: ScenarioParams, Ts: float, hold: str, cache_dir: str | None) -> DeployRow:
    entry = controller_entry(name)
    controller = entry.build(scenario, hold=hold)
    sim = SampledDataSimulator(scenario, controller, Ts, cache_dir=cache_dir)
    try:
        m = sim.run(stop_at_constraint=entry.stops_at_constraint).metrics
    except SimulationError as exc:
        return DeployRow(Ts=Ts, hold=hold, status=exc.kind, tail_max_abs_e=None, max_abs_tau=None,
                         failed_at=exc.time, failed_joint=exc.joint, message=str(exc), wall_s=0.0)
    return DeployRow(Ts=Ts, hold=hold, status="ok", tail_max_abs_e=m.tail_max_abs_e,
                     max_abs_tau=m.max_abs_tau, failed_at=None, failed_joint=None, message="",
                     wall_s=m.wall_s)


def run_deploy_study(scenario: ScenarioParams, *, Ts_grid: Sequence[float] = DEFAULT_TS_GRID,
                     holds: Sequence[str] | None = None, cache_dir: Path | str | None = None,
                     executor: Executor | None = None, controller: str = "dnismco",
                     reporter: Reporter = SILENT) -> list[DeployRow]:
    """Run the sampled-data loop of ``controller`` for every (hold, Ts); runs go through
    ``executor`` (default: a process pool with one worker per core).  ``holds`` defaults to
    every update input model the controller's registry entry offers (DSC: ``foh`` alone)."""
    entry = controller_entry(controller)
    name = entry.name
    holds = tuple(holds) if holds is not None else entry.holds
    for hold in holds:
        if hold not in HOLDS:
            raise ParameterError(f"deploy study: hold = {hold!r}: must be one of {', '.join(HOLDS)}")
        if hold not in entry.holds:
            raise ParameterError(f"deploy study: hold = {hold!r}: {name} offers only {', '.join(entry.holds)}")
    for Ts in Ts_grid:
        if not Ts > 0:
            raise ParameterError(f"deploy study: Ts = {Ts}: must be > 0")
        if Ts > scenario.T:
            raise ParameterError(f"deploy study: Ts = {Ts}: must be <= T = {scenario.T}")
        if scenario.T / Ts > MAX_STEPS:
            raise ParameterError(f"deploy study: Ts = {Ts}: T/Ts = {scenario.T / Ts:.3g} samples, at most "
                                 f"{MAX_STEPS:.0e} allowed")
    cache = None if cache_dir is None else str(cache_dir)
    jobs = [(hold, Ts) for hold in holds for Ts in Ts_grid]
    with study_pool(executor, len(jobs)) as pool:
        futures = [pool.submit(_run_one, name, scenario, Ts, hold, cache) for hold, Ts in jobs]
        return collect(futures, reporter.runs("sampled-data runs", len(futures)))


def largest_ts_within(rows: Sequence[DeployRow], hold: str = "foh") -> float | None:
    """The largest Ts such that it and every smaller Ts of the study meet :data:`TAIL_BOUND`."""
    best = None
    for row in sorted((r for r in rows if r.hold == hold), key=lambda r: r.Ts):
        if not row.within_bound:
            break
        best = row.Ts
    return best


def _fmt(values: tuple[float, ...] | None) -> str:
    return "-" if values is None else ", ".join(format_metric(v) for v in values)


def write_deploy_study(rows: Sequence[DeployRow], out_dir: Path | str, *, scenario: ScenarioParams,
                       controller: str = "dnismco") -> list[Path]:
    """``deploy.json``, ``deploy.md`` (table) and ``deploy.png`` (tail error and peak torque vs Ts)."""
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    holds = sorted({r.hold for r in rows})
    largest = {h: largest_ts_within(rows, h) for h in holds}
    # passed: every sampled-data run went to its horizon (the study itself has no pass mark)
    data = {"passed": all(r.status == "ok" for r in rows), "controller": controller, "scenario": scenario.name,
            "T": scenario.T, "tail_bound": TAIL_BOUND,
            "largest_Ts_within_bound": largest, "rows": [asdict(r) for r in rows]}
    paths = [write_json_atomic(out / "deploy.json", data)]
    lines = [
        f"# Deployment study: sampled-data {controller}, {scenario.name}, T = {scenario.T:g} s",
        "",
        "Plant integrated by RK4 (sub-steps <= 1e-4 s) between samples with the torque held;",
        "the controller's internal state advances by its sampled-data update (`hold` = input",
        "model of the DO and filter update). The run stops when |e_i| reaches ka_i.",
        "",
        "| hold | Ts [s] | status | tail max abs e [rad] | max abs tau [N m] | within 1e-4 |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in sorted(rows, key=lambda r: (r.hold, r.Ts)):
        status = r.status if r.status == "ok" else f"{r.status} at t = {r.failed_at:.4g} s (joint {r.failed_joint})"
        lines.append(f"| {r.hold} | {r.Ts:g} | {status} | {_fmt(r.tail_max_abs_e)} | {_fmt(r.max_abs_tau)} | "
                     f"{'yes' if r.within_bound else 'no'} |")
    lines.append("")
    for h in holds:
        lines.append(f"- `{h}`: largest Ts with tail max abs e <= {TAIL_BOUND:g} rad at it and every smaller "
                     f"Ts: {'none' if largest[h] is None else f'{largest[h]:g} s'}")
    lines.append("")
    paths.append(write_text_atomic(out / "deploy.md", "\n".join(lines)))

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, h in enumerate(holds):
        ok = sorted((r for r in rows if r.hold == h and r.status == "ok"), key=lambda r: r.Ts)
        bad = [r for r in rows if r.hold == h and r.status != "ok"]
        line = None
        if ok:
            line, = ax1.loglog([r.Ts for r in ok], [max(r.tail_max_abs_e) for r in ok], "o-", label=f"{h}")
            ax2.loglog([r.Ts for r in ok], [max(r.max_abs_tau) for r in ok], "o-", label=f"{h}")
        if bad:
            color = line.get_color() if line is not None else None
            ax1.scatter([r.Ts for r in bad], [TAIL_BOUND * 30 * 2 ** k] * len(bad), marker="x", color=color,
                        label=f"{h}: |e| reached ka (run stopped)")
    ax1.axhline(TAIL_BOUND, color="k", ls="--", lw=0.8, label="1e-4 rad")
    ax1.set_xlabel("controller sample time Ts [s]")
    ax1.set_ylabel("tail max |e_i| over joints [rad]")
    ax1.set_title("Tracking error (second half of the run)")
    ax2.set_xlabel("controller sample time Ts [s]")
    ax2.set_ylabel("max |tau_i| over joints [N m]")
    ax2.set_title("Peak torque")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(save_figure(fig, out / "deploy.png"))
    return paths
