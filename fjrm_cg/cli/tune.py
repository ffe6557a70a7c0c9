"""``fjrm-cg tune``: a controller's gains chosen by simulation for the scenario's plant (DNISMCO's,
or a real-arm baseline's: ``--controller``), written as a scenario file with, for DNISMCO, the
condition report for them, and figures (docs/robot.md "Tuning")."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from symbolic import ParameterError, ScenarioParams

from ..errors import SimulationError
from ..report.figures import plot_paper_figures
from ..io.outputs import write_json_atomic, write_text_atomic
from ..report.render_json import jsonable
from ..report.render_md import to_markdown
from ..io.scenario_file import portable, read_scenario, scenario_text
from ..run.sensors import sensor_variants
from ..studies.tune import (OBJECTIVES, SEARCHES, TUNE_SPACES, ContinuousScoring, SampledScoring, TuneResult,
                            TuneSettings, tune, tune_space, tuned_run)
from ..controllers import canonical_name
from ..studies.verify import run_verify
from ..studies.verify_report import verify_document
from .context import Context, executor
from .scenario import check_task
from .sensor_options import add_sensor_options, sampled_loop, sensor_model
from .parser import add_out, add_scheduler, bounded_int
from .status import EXIT_FAILED, EXIT_OK


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", type=Path, required=True,
                   help="scenario TOML file: the plant, the run and the actuator limits ([actuators]); its [gains] "
                        "give ka and what is not tuned (default the paper's)")
    add_out(p, "tune")
    p.add_argument("--controller", default=None,
                   help=f"whose gains: {', '.join(TUNE_SPACES)} (default the scenario's controller; the paper's "
                        "baselines keep their papers' gains)")
    p.add_argument("--plants", type=bounded_int(0, 64), default=TuneSettings().plants,
                   help=f"uncertain plants besides the scenario's actual one (default {TuneSettings().plants}; "
                        "the sweep's sampler)")
    p.add_argument("--seed", type=bounded_int(0, 2**31 - 1), default=0, help="seed of the uncertain plants (default 0)")
    p.add_argument("--evaluations", type=bounded_int(2, 100_000), default=TuneSettings().evaluations,
                   help=f"candidate gain sets at most (default {TuneSettings().evaluations}; each runs every plant)")
    p.add_argument("--workers", type=bounded_int(1, 256), default=None, help="worker processes (default one per core)")
    p.add_argument("--search", choices=list(SEARCHES), default=TuneSettings().search,
                   help="how the gains are searched: " + "; ".join(f"{k}: {v.doc}" for k, v in SEARCHES.items())
                        + f" (default {TuneSettings().search}; docs/robot.md \"Tuning\" compares them)")
    p.add_argument("--objective", choices=list(OBJECTIVES), default=TuneSettings().objective,
                   help="what a run's score counts: " + "; ".join(f"{k}: {v.doc}" for k, v in OBJECTIVES.items())
                        + f" (default {TuneSettings().objective})")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    add_scheduler(p)
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_sensor_options(p, default="the sampled-data loop when the scenario's Ts is coarser than its dt, else the "
                                  "continuous one", variants=True)


def _scoring(args: argparse.Namespace, scenario: ScenarioParams):
    """The loop the candidates run in: ``--sampled`` or ``--continuous``, by default the sampled
    one when the scenario's controller samples slower than the simulation steps (issue 30 item
    3: gains tuned in the continuous loop failed the sampled one), with the sensor options."""
    sampled = sampled_loop(args, default=scenario.Ts > scenario.dt)
    sensors = sensor_model(args, scenario.n, "tune", sampled=sampled, declared=scenario.sensors)
    variants = getattr(args, "sensor_variants", False)
    if variants and not sampled:
        raise ParameterError("tune: --sensor-variants describe the sensors of the sampled-data loop; add --sampled")
    if not sampled:
        return ContinuousScoring()
    return SampledScoring(sensors=sensors, variants=sensor_variants(sensors) if variants else ())


def _scores_table(result: TuneResult) -> str:
    lines = ["| gains | plant | status | score | tail max abs e [rad] | max abs tau [N m] | at the limit [s] | "
             "tail tau variation [N m/s] |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for label, scores in (("start", result.start_scores), ("tuned", result.scores)):
        for s in scores:
            fmt = lambda v, f: "-" if v is None else ", ".join(format(x, f) for x in v)  # noqa: E731
            lines.append(f"| {label} | {s.plant} | {s.status} | {s.score:.3f} | {fmt(s.tail_max_abs_e, '.3e')} | "
                         f"{fmt(s.max_abs_tau, '.3g')} | {fmt(s.saturated_s, '.4g')} | "
                         f"{fmt(s.tail_tv_tau_per_s, '.3g')} |")
    return "\n".join(lines)


def _figures(result: TuneResult, out: Path, cache: Path | None) -> list[Path]:
    """The paper's figures of the tuned gains' run on the scenario's plant; none, with one
    warning line, when that run stops (every candidate diverged): the record above is written
    whatever the figures do (issue 36 item 1: a failed tune exited 3 and wrote nothing)."""
    try:
        run = tuned_run(result, cache_dir=cache)
    except SimulationError as exc:
        print(f"fjrm-cg: warning: tune: no figures: the tuned gains' run on the scenario's plant stopped ({exc})",
              file=sys.stderr)
        return []
    return plot_paper_figures([run], out)


def run(args: argparse.Namespace, ctx: Context) -> int:
    scenario = read_scenario(args.scenario)
    controller = canonical_name(args.controller if args.controller is not None else scenario.controller,
                                owner="tune: --controller")
    space = tune_space(controller, "--controller" if args.controller is not None else f"{args.scenario}: controller")
    settings = TuneSettings(plants=args.plants, seed=args.seed, evaluations=args.evaluations, workers=args.workers,
                            scoring=_scoring(args, scenario), search=args.search, objective=args.objective)
    # no gains can make a task fit that the arm cannot give (exit 2 before the budget is spent)
    check_task(scenario, str(args.scenario), controller)
    with executor(args) as ex:
        result = tune(scenario, settings, cache_dir=args.cache, reporter=ctx.reporter, controller=controller,
                      executor=ex)
    out = ctx.out
    tuned = portable(result.scenario, args.scenario.parent)
    write_text_atomic(out / "tuned.toml", scenario_text(
        dataclasses.replace(tuned, name=f"{scenario.name}-tuned", controller=controller),
        title=f"{scenario.name} with {controller}'s gains tuned by fjrm-cg tune ({result.evaluations} candidates, "
              f"{len(result.scores)} plants)"))
    text = ("# Tuned gains\n\n" + f"The gains of {controller} ([{result.space.section}]). Every candidate ran in "
            f"{settings.scoring.describe(scenario)}.\n\n" + _scores_table(result) + "\n\n"
            f"The tuner minimises, over every plant, {OBJECTIVES[settings.objective].doc} (docs/robot.md "
            "\"Tuning\"), the torque saturated at the limits")
    report = None
    if space.paper_conditions:
        label = f"tuned ({scenario.name})"
        report = run_verify({label: result.gains}, scenario=result.scenario, cache_dir=args.cache,
                            reporter=ctx.reporter, only=("conditions",))
        doc = verify_document(report, {label: result.gains}, [])
        text += ("; the paper's sufficient conditions for these gains follow. A condition that does not hold means "
                 "the theorem's proof does not cover the gains, not that the runs above fail.\n\n" + to_markdown(doc))
    else:
        text += (f". The paper's gain conditions are DNISMCO's: they do not apply to {controller} "
                 "(docs/robot.md \"What you would pick instead\").\n")
    write_text_atomic(out / "tune.md", text)
    write_json_atomic(out / "tune.json", jsonable({
        "scenario": scenario.name, "controller": controller, "evaluations": result.evaluations, "wall_s": result.wall_s,
        "loop": settings.scoring.name, "objective": settings.objective, "search": settings.search,
        "loop_described": settings.scoring.describe(scenario),
        "passed": result.passed, "history": list(result.history),
        "start": dataclasses.asdict(result.start), "gains": dataclasses.asdict(result.gains),
        "start_scores": [dataclasses.asdict(s) for s in result.start_scores],
        "scores": [dataclasses.asdict(s) for s in result.scores],
        "conditions_passed": None if report is None else report.conditions_passed}))
    figures = [] if args.no_figures else _figures(result, out, args.cache)
    print(f"tune: {scenario.name} ({controller}): {result.evaluations} candidates over {len(result.scores)} plants in "
          f"{result.wall_s:.1f} s, in {settings.scoring.describe(scenario)}")
    for s in result.scores:
        tail = "-" if s.tail_max_abs_e is None else ", ".join(f"{v:.3e}" for v in s.tail_max_abs_e)
        print(f"  {s.plant}: {s.status}; tail max|e| {tail} rad{'' if s.message == '' else '; ' + s.message}")
    if report is not None:
        # the distinct conditions, as verify counts them: a repeated one (82.1 is 28.1) once
        distinct = [r for rows in report.conditions.values() for r in rows if r.duplicate_of is None]
        held = sum(r.passed is True for r in distinct)
        total = sum(r.passed is not None for r in distinct)
        print(f"  the paper's sufficient conditions for the tuned gains: {held} of {total} distinct evaluable hold "
              f"(tune.md lists them)")
    print(f"  wrote {ctx.shown(out / 'tuned.toml')}, {ctx.shown(out / 'tune.md')}, "
          f"{ctx.shown(out / 'tune.json')} and {len(figures)} figures")
    return EXIT_OK if result.passed else EXIT_FAILED
