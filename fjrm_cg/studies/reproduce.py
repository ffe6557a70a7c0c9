"""``fjrm-cg reproduce``: every simulation of Section 4, Figs 3-12, the comparison table,
the claims table, and the C controller regenerated and cross-checked.

Runs go through a ``concurrent.futures.Executor`` (a process pool by default); any
executor with ``submit`` returning futures works (e.g. a Dask ``distributed.Client``'s
``get_executor()`` or Ray's ``ray.util.ActorPool``-backed executors).
"""

from __future__ import annotations

from types import MappingProxyType

import dataclasses
import tempfile
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence


from codegen.module import compare_dirs, module_files
from symbolic import DnismcoGains, ScenarioParams, paper_gain_sets

from .cmodule import SHIPPED_REFERENCE, controller_module_spec, generated_root, generate_controller_module
from ..controllers import BASELINES, CONTROLLERS, build_controller, stops_at_constraint
from .crosscheck import run_crosscheck
from ..report.figures import draw_figures, reproduce_figure_jobs
from ..run.metrics import SETTLE_THRESHOLD, run_metrics
from .claim_rules import claim_verdicts, claims_document, format_metric
from ..io.outputs import write_json_atomic, write_text_atomic
from ..run.pool import study_pool, worker_count
from ..report.render_md import to_markdown
from ..report.report_html import write_report_html
from ..run.progress import SILENT, Reporter, collect
from ..run.simulate import SimulationError, SimulationResult, Simulator

__all__ = ["RunSpec", "RunOutcome", "RunTiming", "ReproduceTiming", "ReproduceOutcome", "reproduce_specs",
           "run_reproduce", "SETTLE_THRESHOLD", "run_metrics"]

#: Display names of the controllers (from the registry).
LABELS = MappingProxyType({k: e.label for k, e in CONTROLLERS.items()})


@dataclass(frozen=True)
class RunSpec:
    """One simulation of the study: a controller and a gain set on the Section 4 scenario."""

    key: str                 # e.g. "dnismco", "table1-first"
    label: str
    controller: str
    gains: DnismcoGains
    T: float
    dt: float


@dataclass(frozen=True)
class RunOutcome:
    """One run of the study: its spec, its result (None when it stopped early, with the error),
    compile and wall time [s]."""
    spec: RunSpec
    result: SimulationResult | None
    error: str | None
    compile_s: float
    wall_s: float


def reproduce_specs(T: float = 10.0, dt: float = 1e-4) -> list[RunSpec]:
    """The 10 runs of Section 4: DNISMCO and the five baselines, and the resettings of Tables 1, 2."""
    original, *resettings = paper_gain_sets()
    specs = [RunSpec(original.key, LABELS["dnismco"], "dnismco", original.gains, T, dt)]
    specs += [RunSpec(b, LABELS[b], b, original.gains, T, dt) for b in BASELINES]
    specs += [RunSpec(s.key, s.label, "dnismco", s.gains, T, dt) for s in resettings]
    return specs


def _run(spec: RunSpec, cache_dir: str | None) -> RunOutcome:
    sc = dataclasses.replace(ScenarioParams.section4(T=spec.T, dt=spec.dt), gains=spec.gains)
    started = time.perf_counter()
    # Gains as runtime inputs: the Table 1 and 2 runs share DNISMCO's library (compiled once).
    sim = Simulator(sc, build_controller(spec.controller, sc), cache_dir=cache_dir, runtime_gains=True)
    try:
        result = sim.run(stop_at_constraint=stops_at_constraint(spec.controller))
        error = None
    except SimulationError as exc:
        result, error = None, str(exc)
    return RunOutcome(spec=spec, result=result, error=error, compile_s=sim.compile_s,
                      wall_s=time.perf_counter() - started)


def _crosscheck(out: str, cache_dir: str | None, T: float) -> dict:
    started = time.perf_counter()
    sc = ScenarioParams.section4(T=T)
    controller = build_controller("dnismco", sc, reference=SHIPPED_REFERENCE)     # as codegen ships it
    standard = ScenarioParams.section4()        # the committed module's demo runs the 10 s case
    fresh = generate_controller_module(controller, standard, Path(out) / "codegen" / "dnismco")
    committed = generated_root() / "dnismco"
    # The fresh generation against the committed files, byte for byte but for the manifest's
    # cross-target sizes (re-measured by `fjrm-cg codegen --check`, which CI runs).
    differs = (compare_dirs(committed, fresh, module_files(controller_module_spec(controller, standard)),
                            target_sizes=False) if (committed / "manifest.json").is_file() else None)
    with tempfile.TemporaryDirectory() as tmp:
        records = run_crosscheck(controller, sc, work=Path(tmp), count=10_000,
                                 cache_dir=Path(cache_dir) if cache_dir else None)
    # relative to the run's folder: ``out`` is the staging folder, renamed when the run completes
    return {"generated": fresh.relative_to(out).as_posix(), "committed_differs": differs,
            "checks": [r.as_dict() for r in records], "passed": all(r.passed for r in records),
            "wall_s": time.perf_counter() - started}


def _comparison_md(rows: dict[str, dict], outcomes: list[RunOutcome]) -> str:
    lines = ["# Comparison of the Section 4 runs", "",
             f"T = {outcomes[0].spec.T:g} s, dt = {outcomes[0].spec.dt:g} s; tail = second half of the run; "
             "tau TV/s = total variation of the torque per second in the tail (the paper's \"jumps\"); "
             f"settle = time after which |e| stays below {SETTLE_THRESHOLD:g} rad. Two values: joints 1, 2.", "",
             "| run | controller | tail max abs e [rad] | tail RMS e [rad] | tail RMS de [rad/s] | max abs tau [N m] "
             "| tail tau TV/s [N m/s] | settle [s] | constraint held |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for o in outcomes:
        r = rows.get(o.spec.key)
        if r is None:
            lines.append(f"| {o.spec.key} | {o.spec.label} | failed: {o.error} | | | | | | no |")
            continue
        lines.append(" | ".join([f"| {o.spec.key}", o.spec.label] + [
            ", ".join(format_metric(v) for v in r[k]) for k in ("tail_max_abs_e", "tail_rms_e", "tail_rms_de", "max_abs_tau",
                                                       "tail_tv_tau_per_s", "settle_time")]
            + [("yes" if r["constraint_held"] else "no") + " |"]))
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class RunTiming:
    """Where a run's time went [s]."""

    compile_s: float
    wall_s: float


@dataclass(frozen=True)
class ReproduceTiming:
    """Wall times of the study [s] (``timing.json``)."""

    total_s: float
    simulations_s: float
    figures_s: float
    per_run: dict[str, RunTiming]
    crosscheck_s: float | None      # None: not run
    workers: int | None             # None: the caller's executor


@dataclass(frozen=True)
class ReproduceOutcome:
    """What :func:`run_reproduce` did."""

    timing: ReproduceTiming
    figures: tuple[str, ...]                  # file names written
    failed: tuple[str, ...]                   # keys of runs that stopped early
    crosscheck_passed: bool | None            # None: not run
    committed_differs: tuple[str, ...] | None  # None: not run, or no committed module here


def run_reproduce(out_dir: Path | str, *, T: float = 10.0, dt: float = 1e-4, executor: Executor | None = None,
                  cache_dir: Path | str | None = None, crosscheck: bool = True,
                  workers: int | None = None, reporter: Reporter = SILENT,
                  arguments: Sequence[str] | None = None) -> ReproduceOutcome:
    """Run the study and write every file; returns the timing and the file list.

    Parameters
    ----------
    executor : concurrent.futures.Executor, optional
        Runs the simulations (and the C cross-check); default a process pool with
        ``workers`` workers (default one per core, at most one per run).  Results are collected in submission order, so the output does
        not depend on the executor.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    cache = None if cache_dir is None else str(cache_dir)
    ScenarioParams.section4(T=T, dt=dt)       # bad T, dt: a ParameterError now, not in every worker
    specs = reproduce_specs(T, dt)
    own = executor is None
    tasks = len(specs) + (1 if crosscheck else 0)
    with study_pool(executor, tasks, workers) as pool:
        xc_future = pool.submit(_crosscheck, str(out), cache, T) if crosscheck else None
        futures = [pool.submit(_run, s, cache) for s in specs]
        outcomes = collect(futures, reporter.runs("Section 4 runs", len(futures)))
        sims_done = time.perf_counter()
        # The figures are drawn here while the cross-check is still running in the pool.
        results = {o.spec.key: o.result for o in outcomes if o.result is not None}
        rows = {k: run_metrics(r) for k, r in results.items()}
        t_fig = time.perf_counter()
        comp = [(LABELS[k], results[k]) for k in ("dnismco",) + BASELINES if k in results]
        t1 = [(lab, results[k]) for k, lab in (("dnismco", "original setting"), ("table1-first", "first resetting"),
                                               ("table1-second", "second resetting")) if k in results]
        t2 = [(lab, results[k]) for k, lab in (("dnismco", "original setting"), ("table2-first", "first resetting"),
                                               ("table2-second", "second resetting")) if k in results]
        reporter.stage("figures and tables")
        jobs = reproduce_figure_jobs(comp, t1, t2, out) if comp else []
        # Every other figure is drawn in our own pool (a worker is free once the runs are done),
        # the rest here: the figures' matplotlib time is the main job's last stretch
        # (docs/performance.md "Speed").  A caller's executor may run on other machines, which
        # would write the files there: its figures are all drawn here.
        far = pool.submit(draw_figures, jobs[1::2]) if own and len(jobs) > 1 else None
        draw_figures(jobs[0::2] if far is not None else jobs)
        if far is not None:
            far.result()
        figures = [j.path for j in jobs]
        fig_s = time.perf_counter() - t_fig
        if xc_future is not None:
            reporter.stage("waiting for the C regeneration and cross-check")
        xc = xc_future.result() if xc_future is not None else None
    write_json_atomic(out / "comparison.json", {
        "passed": all(o.result is not None for o in outcomes),      # every run reached its horizon
        "T": T, "dt": dt, "settle_threshold": SETTLE_THRESHOLD,
        "runs": [{"key": o.spec.key, "label": o.spec.label, "controller": o.spec.controller,
                  "gains": dataclasses.asdict(o.spec.gains), "error": o.error, "metrics": rows.get(o.spec.key)}
                 for o in outcomes]})
    write_text_atomic(out / "comparison.md", _comparison_md(rows, outcomes))
    write_text_atomic(out / "claims.md", to_markdown(claims_document(claim_verdicts(rows))))
    if xc is not None:
        write_json_atomic(out / "crosscheck.json", xc)
    timing = ReproduceTiming(total_s=time.perf_counter() - started, simulations_s=sims_done - started,
                             figures_s=fig_s,
                             per_run={o.spec.key: RunTiming(compile_s=o.compile_s, wall_s=o.wall_s) for o in outcomes},
                             crosscheck_s=xc["wall_s"] if xc else None,
                             workers=worker_count(tasks, workers) if own else None)
    write_json_atomic(out / "timing.json", dataclasses.asdict(timing))
    write_report_html(out, figures=[p.name for p in figures], arguments=arguments)
    differs = None if xc is None or xc["committed_differs"] is None else tuple(xc["committed_differs"])
    return ReproduceOutcome(timing=timing, figures=tuple(p.name for p in figures),
                            failed=tuple(o.spec.key for o in outcomes if o.result is None),
                            crosscheck_passed=None if xc is None else xc["passed"], committed_differs=differs)



