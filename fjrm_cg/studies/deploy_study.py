"""Deployment study: the sampled-data DNISMCO over a range of controller sample times Ts, and
at one Ts over its sensors as they are (encoder resolution, measurement noise, a computation
delay, differenced velocities; docs/deployment.md "Sensors and timing")."""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence


from symbolic import HOLDS, ParameterError, ScenarioParams, controller_entry
from symbolic.params import MAX_STEPS

from .claim_rules import format_metric
from ..report.plotting import pyplot
from ..run.pool import study_pool
from ..run.progress import SILENT, Reporter, collect
from ..io.outputs import save_figure, write_json_atomic, write_text_atomic
from ..run.sampled import SampledDataSimulator
from ..run.sensors import SENSOR_VELOCITIES, SensorModel
from ..run.simulate import SimulationError

__all__ = ["DEFAULT_TS_GRID", "TAIL_BOUND", "DeployRow", "run_deploy_study", "largest_ts_within",
           "write_deploy_study", "DEFAULT_COUNTS_GRID", "DEFAULT_NOISE_GRID", "DEFAULT_SENSOR_SEED", "SensorRow",
           "SensorStudy", "run_sensor_study", "coarsest_counts", "largest_noise"]

#: Sample times of the study [s], 1e-5 to 2e-3.
DEFAULT_TS_GRID = (1e-5, 2e-5, 5e-5, 1e-4, 1.5e-4, 2e-4, 3e-4, 4e-4, 5e-4, 7e-4, 1e-3, 1.5e-3, 2e-3)
#: The tracking requirement the study reports against [rad] (the paper's order of 1e-4).
TAIL_BOUND = 1e-4


#: Encoder counts per revolution of the sensor study, both sides and every joint: 2^24 (a
#: 24-bit absolute encoder) down to 2^4 (a resolution of 0.39 rad, four times Section 4's ka),
#: finest first.
DEFAULT_COUNTS_GRID = tuple(2**b for b in range(24, 3, -2))
#: Standard deviations of the position noise of the sensor study, on q and qm [rad], smallest
#: first, up to Section 4's ka.
DEFAULT_NOISE_GRID = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1)
#: The noise seed of the sensor study (stated in its outputs).
DEFAULT_SENSOR_SEED = 1


@dataclass(frozen=True, kw_only=True)
class RunOutcome:
    """What a study row records of one sampled-data run (the fields :class:`DeployRow` and
    :class:`SensorRow` share)."""

    status: str                                 # "ok", "constraint" or "non-finite"
    tail_max_abs_e: tuple[float, ...] | None    # [rad], per joint
    max_abs_tau: tuple[float, ...] | None       # [N m], per joint
    failed_at: float | None                     # [s]
    failed_joint: int | None
    message: str

    @property
    def held(self) -> bool:
        """The run reached T with |e_i| < ka_i throughout (the tail error below the output constraint)."""
        return self.status == "ok"

    @property
    def within_bound(self) -> bool:
        """Held, and tail max |e_i| <= :data:`TAIL_BOUND`."""
        return self.held and max(self.tail_max_abs_e or (float("inf"),)) <= TAIL_BOUND


@dataclass(frozen=True, kw_only=True)
class DeployRow(RunOutcome):
    """One sampled-data run."""

    Ts: float                                   # [s]
    hold: str                                   # update input model, "foh" or "zoh"
    wall_s: float


def _run_one(name: str, scenario: ScenarioParams, Ts: float, hold: str, cache_dir: str | None) -> DeployRow:
    entry = controller_entry(name)
    controller = entry.build(scenario, hold=hold)
    sim = SampledDataSimulator(scenario, controller, Ts, cache_dir=cache_dir)
    outcome, wall_s = _run_outcome(sim, entry.stops_at_constraint)
    return DeployRow(Ts=Ts, hold=hold, **outcome, wall_s=wall_s)


def _run_outcome(sim: SampledDataSimulator, stop_at_constraint: bool) -> tuple[dict, float]:
    """What a study row records of one run (status, tail and peak, where it failed, the
    message: the fields of :class:`RunOutcome`) and its wall time [s]."""
    try:
        m = sim.run(stop_at_constraint=stop_at_constraint).metrics
    except SimulationError as exc:
        return dict(status=exc.kind, tail_max_abs_e=None, max_abs_tau=None, failed_at=exc.time,
                    failed_joint=exc.joint, message=str(exc)), 0.0
    return dict(status="ok", tail_max_abs_e=m.tail_max_abs_e, max_abs_tau=m.max_abs_tau, failed_at=None,
                failed_joint=None, message=""), m.wall_s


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


@dataclass(frozen=True, kw_only=True)
class SensorRow(RunOutcome):
    """One sampled-data run of the sensor study.

    ``counts`` is the encoder of both sides of every joint (None: exact), ``noise`` the
    standard deviation of the noise on q and qm [rad] (the velocities' own noise is 0:
    measured velocities are the plant's, differenced ones carry the positions' noise).
    """

    delay: int                                  # computation delay [samples]
    velocity: str                               # "measured" or "differenced"
    counts: int | None                          # counts per revolution, both sides
    noise: float                                # [rad]


@dataclass(frozen=True)
class SensorStudy:
    """The sensor study at one sample time: every (delay, velocity) with exact sensors, then
    each encoder of the counts grid (no noise), then each noise level (exact encoders)."""

    Ts: float                                   # [s]
    hold: str
    seed: int
    counts_grid: tuple[int, ...]
    noise_grid: tuple[float, ...]               # [rad]
    rows: tuple[SensorRow, ...]

    def coarsest(self, delay: int, velocity: str, *, bound: bool = False) -> int | None:
        """:func:`coarsest_counts` of this study's rows."""
        return coarsest_counts(self.rows, delay, velocity, bound=bound)

    def largest(self, delay: int, velocity: str, *, bound: bool = False) -> float | None:
        """:func:`largest_noise` of this study's rows."""
        return largest_noise(self.rows, delay, velocity, bound=bound)

    @property
    def modes(self) -> list[tuple[int, str]]:
        """The (delay, velocity) pairs studied, in order."""
        return list(dict.fromkeys((r.delay, r.velocity) for r in self.rows))


def _meets(row: SensorRow, bound: bool) -> bool:
    return row.within_bound if bound else row.held


def coarsest_counts(rows: Sequence[SensorRow], delay: int, velocity: str, *, bound: bool = False) -> int | None:
    """The fewest counts per revolution at which the run, and the runs with every finer
    encoder of the study, keep the tail error below the output constraint ka (``bound``:
    below :data:`TAIL_BOUND`); None when the finest already fails."""
    best = None
    for r in sorted((r for r in rows if (r.delay, r.velocity) == (delay, velocity) and r.counts is not None
                     and r.noise == 0), key=lambda r: -r.counts):
        if not _meets(r, bound):
            break
        best = r.counts
    return best


def largest_noise(rows: Sequence[SensorRow], delay: int, velocity: str, *, bound: bool = False) -> float | None:
    """The largest position noise [rad] at which the run, and the runs with every smaller
    noise of the study, keep the tail error below ka (``bound``: below :data:`TAIL_BOUND`);
    None when the smallest already fails."""
    best = None
    for r in sorted((r for r in rows if (r.delay, r.velocity) == (delay, velocity) and r.counts is None
                     and r.noise > 0), key=lambda r: r.noise):
        if not _meets(r, bound):
            break
        best = r.noise
    return best


def _sensor_models(delay: int, velocity: str, seed: int, n: int, counts_grid: Sequence[int],
                   noise_grid: Sequence[float]) -> list[SensorModel]:
    base = dict(delay=delay, velocity=velocity, seed=seed)
    return ([SensorModel(**base)] + [SensorModel(counts_q=(c,) * n, counts_qm=(c,) * n, **base) for c in counts_grid]
            + [SensorModel(noise_q=sd, noise_qm=sd, **base) for sd in noise_grid])


def _run_sensors(name: str, scenario: ScenarioParams, Ts: float, hold: str, delay: int, velocity: str, seed: int,
                 counts_grid: tuple[int, ...], noise_grid: tuple[float, ...], cache_dir: str | None) -> list[SensorRow]:
    """The runs of one (delay, velocity): one compiled library, its counts and noise changed at run time."""
    entry = controller_entry(name)
    controller = entry.build(scenario, hold=hold)
    models = _sensor_models(delay, velocity, seed, scenario.n, counts_grid, noise_grid)
    # built on a model that is not ideal, so that every model of the list runs on the sensor library
    first = next((m for m in models if not m.ideal), models[0])
    sim = SampledDataSimulator(scenario, controller, Ts, cache_dir=cache_dir, sensors=first)
    rows = []
    for model in models:
        run = sim.with_sensors(model) if sim.sensors is not None else sim
        counts = None if model.counts_q is None else model.counts_q[0]
        outcome, _ = _run_outcome(run, entry.stops_at_constraint)
        rows.append(SensorRow(delay=delay, velocity=velocity, counts=counts, noise=model.noise_q, **outcome))
    return rows


def run_sensor_study(scenario: ScenarioParams, *, Ts: float | None = None, hold: str | None = None,
                     counts_grid: Sequence[int] = DEFAULT_COUNTS_GRID, noise_grid: Sequence[float] = DEFAULT_NOISE_GRID,
                     delays: Sequence[int] = (0, 1), velocities: Sequence[str] = SENSOR_VELOCITIES,
                     seed: int = DEFAULT_SENSOR_SEED, cache_dir: Path | str | None = None,
                     executor: Executor | None = None, controller: str = "dnismco",
                     reporter: Reporter = SILENT) -> SensorStudy:
    """The sampled-data loop of ``controller`` at ``Ts`` (default the scenario's) with its
    sensors as they are: for every (delay, velocity), exact sensors, each encoder of
    ``counts_grid`` (counts per revolution, both sides, every joint) and each position noise
    of ``noise_grid`` [rad] (on q and qm, seeded by ``seed``).  One job per (delay, velocity)
    through ``executor``; ``hold`` defaults to ``foh`` if the controller offers it."""
    entry = controller_entry(controller)
    Ts = scenario.Ts if Ts is None else Ts
    hold = hold if hold is not None else ("foh" if "foh" in entry.holds else entry.holds[0])
    if hold not in entry.holds:
        raise ParameterError(f"sensor study: hold = {hold!r}: {entry.name} offers only {', '.join(entry.holds)}")
    if not (Ts > 0 and Ts <= scenario.T and scenario.T / Ts <= MAX_STEPS):
        raise ParameterError(f"sensor study: Ts = {Ts}: must be > 0, <= T = {scenario.T} and give at most "
                             f"{MAX_STEPS:.0e} samples")
    # the records check every value (counts >= 1, noise >= 0, delay 0 or 1, a known velocity mode)
    for delay in delays:
        for velocity in velocities:
            _sensor_models(delay, velocity, seed, scenario.n, counts_grid, noise_grid)
    counts, noise = tuple(int(c) for c in counts_grid), tuple(float(v) for v in noise_grid)
    jobs = [(d, v) for d in dict.fromkeys(delays) for v in dict.fromkeys(velocities)]
    cache = None if cache_dir is None else str(cache_dir)
    with study_pool(executor, len(jobs)) as pool:
        futures = [pool.submit(_run_sensors, entry.name, scenario, Ts, hold, d, v, seed, counts, noise, cache)
                   for d, v in jobs]
        done = collect(futures, reporter.runs("sensor runs", len(futures) * (1 + len(counts) + len(noise))),
                       weights=[1 + len(counts) + len(noise)] * len(futures))
    return SensorStudy(Ts=Ts, hold=hold, seed=seed, counts_grid=counts, noise_grid=noise,
                       rows=tuple(r for rows in done for r in rows))


def _fmt(values: tuple[float, ...] | None) -> str:
    return "-" if values is None else ", ".join(format_metric(v) for v in values)


def _sensor_lines(study: SensorStudy) -> list[str]:
    """The sensor study's section of deploy.md."""
    lines = [
        f"## Sensors and timing (Ts = {study.Ts:g} s, hold `{study.hold}`, noise seed {study.seed})",
        "",
        "Encoders quantise q and qm to 2 pi / counts (both sides, every joint; no noise); the noise",
        "rows add white noise of that standard deviation to q and qm (exact encoders). Delay 1: the",
        "torque computed from sample k is applied over sample k + 1. Velocities `measured`: the",
        "plant's; `differenced`: (q_k - q_{k-1}) / Ts of the measured positions.",
        "",
        "| delay | velocities | counts per rev | noise [rad] | status | tail max abs e [rad] | max abs tau [N m] "
        f"| within {TAIL_BOUND:g} |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in study.rows:
        status = r.status if r.held else f"{r.status} at t = {r.failed_at:.4g} s (joint {r.failed_joint})"
        lines.append(f"| {r.delay} | {r.velocity} | {'exact' if r.counts is None else f'{r.counts:,}'} | "
                     f"{r.noise:g} | {status} | {_fmt(r.tail_max_abs_e)} | {_fmt(r.max_abs_tau)} | "
                     f"{'yes' if r.within_bound else 'no'} |")
    lines += ["", "| delay | velocities | coarsest encoder, tail below ka [counts/rev] | largest noise, tail below ka "
              f"[rad] | coarsest encoder, tail <= {TAIL_BOUND:g} rad | largest noise, tail <= {TAIL_BOUND:g} rad |",
              "| --- | --- | --- | --- | --- | --- |"]
    none = lambda v, f: "none of the grid" if v is None else format(v, f)  # noqa: E731
    for d, v in study.modes:
        lines.append(f"| {d} | {v} | {none(study.coarsest(d, v), ',')} | {none(study.largest(d, v), 'g')} | "
                     f"{none(study.coarsest(d, v, bound=True), ',')} | {none(study.largest(d, v, bound=True), 'g')} |")
    lines += ["", "(coarsest and largest: with that value and every finer encoder or smaller noise of the grid)", ""]
    return lines


def _sensor_figure(study: SensorStudy, path: Path) -> Path:
    """``sensors.png``: tail max |e| against the counts and against the noise, one line per (delay, velocity)."""
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for d, v in study.modes:
        label = f"delay {d}, {v}"
        mine = [r for r in study.rows if (r.delay, r.velocity) == (d, v)]
        enc = sorted((r for r in mine if r.counts is not None and r.held), key=lambda r: r.counts)
        noi = sorted((r for r in mine if r.counts is None and r.noise > 0 and r.held), key=lambda r: r.noise)
        line, = ax1.loglog([r.counts for r in enc], [max(r.tail_max_abs_e) for r in enc], "o-", label=label)
        ax2.loglog([r.noise for r in noi], [max(r.tail_max_abs_e) for r in noi], "o-", color=line.get_color(),
                   label=label)
    for ax in (ax1, ax2):
        ax.axhline(TAIL_BOUND, color="k", ls="--", lw=0.8, label=f"{TAIL_BOUND:g} rad")
        ax.set_ylabel("tail max |e_i| over joints [rad]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    ax1.set_xlabel("encoder counts per revolution (both sides)")
    ax1.set_title("Quantisation (runs that reached T)")
    ax2.set_xlabel("noise standard deviation on q and qm [rad]")
    ax2.set_title("Measurement noise (runs that reached T)")
    fig.tight_layout()
    return save_figure(fig, path)


def write_deploy_study(rows: Sequence[DeployRow], out_dir: Path | str, *, scenario: ScenarioParams,
                       controller: str = "dnismco", sensors: SensorStudy | None = None) -> list[Path]:
    """``deploy.json``, ``deploy.md`` (table) and ``deploy.png`` (tail error and peak torque vs Ts);
    with ``sensors``, their section in both and ``sensors.png``."""
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    holds = sorted({r.hold for r in rows})
    largest = {h: largest_ts_within(rows, h) for h in holds}
    # passed: every sampled-data run went to its horizon (the study itself has no pass mark)
    data = {"passed": all(r.status == "ok" for r in rows), "controller": controller, "scenario": scenario.name,
            "T": scenario.T, "tail_bound": TAIL_BOUND,
            "largest_Ts_within_bound": largest, "rows": [asdict(r) for r in rows]}
    if sensors is not None:
        data["sensors"] = {
            **{k: v for k, v in asdict(sensors).items() if k != "rows"},
            "summary": [{"delay": d, "velocity": v, "coarsest_counts_below_ka": sensors.coarsest(d, v),
                         "largest_noise_below_ka": sensors.largest(d, v),
                         "coarsest_counts_within_bound": sensors.coarsest(d, v, bound=True),
                         "largest_noise_within_bound": sensors.largest(d, v, bound=True)} for d, v in sensors.modes],
            "rows": [asdict(r) for r in sensors.rows]}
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
    if sensors is not None:
        lines += _sensor_lines(sensors)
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
    if sensors is not None:
        paths.append(_sensor_figure(sensors, out / "sensors.png"))
    return paths
