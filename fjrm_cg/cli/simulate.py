"""``fjrm-cg simulate``: one closed-loop run of a scenario -> trajectory.csv, metrics.json, figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..controllers import build_controller, stops_at_constraint
from ..report.figures import plot_paper_figures
from ..io.outputs import write_failure_json, write_metrics_json, write_trajectory_csv
from ..errors import divergence_hint
from ..run.sampled import SampledDataSimulator
from ..run.simulate import RECORD_PERIOD, SimulationError, Simulator
from ..report.torque_split import SPLIT_MAX_VALUES, split_figure, stopped_run_figure, torque_split
from .context import Context, add_scenario_options, controller_name, load_scenario
from .sensor_options import add_sensor_options, sampled_loop, sensor_model
from .parser import add_out
from .status import EXIT_OK, EXIT_RUN_FAILED



def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_options(p, dt=True)
    p.add_argument("--links", type=int, default=None,
                   help="without --scenario: 2 (Section 4, default) or 3 (the built-in three-link arm)")
    add_out(p, "simulate")
    p.add_argument("--cache", type=Path, default=None,
                   help="directory for compiled simulators (default $FJRM_CG_CACHE or ~/.cache/fjrm-cg)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures (PNG and SVG)")
    add_sensor_options(p, default="the continuous closed loop")


def _split(controller, run, scenario, out, *, figures: bool, with_split: bool):
    """The torque's terms of a whole or a stopped run (None without them), and their figure's
    path in a list (empty without figures)."""
    split = torque_split(controller, run) if with_split and run.xi is not None else None
    drawn = [split_figure(split, scenario.torque_limit, out / "torque_split.png")] if figures and split else []
    return split, drawn


def _extra(split) -> dict | None:
    """metrics.json's torque split (None without one)."""
    return {"torque_split": split.as_dict()} if split is not None else None


def _write_stopped(exc: SimulationError, controller, scenario, out, *, figures: bool, with_split: bool) -> dict:
    """What a stopped run leaves to diagnose it (issue 30 item 6: nothing before): its rows up
    to the stop (trajectory.csv), the torque's terms there and the figures of both."""
    partial = getattr(exc, "partial", None)
    if partial is None or partial.t.size == 0:
        return {"files": [], "extra": None}
    files = [write_trajectory_csv(partial, out / "trajectory.csv")]
    if figures:
        files.append(stopped_run_figure(partial, scenario.gains.ka, scenario.torque_limit, str(exc),
                                        out / "stopped_run.png"))
    split, drawn = _split(controller, partial, scenario, out, figures=figures, with_split=with_split)
    return {"files": files + drawn, "extra": _extra(split)}


def run(args: argparse.Namespace, ctx: Context) -> int:
    scenario = load_scenario(args)
    controller = build_controller(controller_name(args, scenario), scenario)
    # the sampled-data loop with its sensors as a trajectory and figures (issue 30 item 6: no
    # command gave it), or the continuous one
    sampled = sampled_loop(args, default=False)
    sensors = sensor_model(args, scenario.n, "simulate", sampled=sampled, declared=scenario.sensors)
    sim = (SampledDataSimulator(scenario, controller, scenario.Ts, cache_dir=args.cache, sensors=sensors) if sampled
           else Simulator(scenario, controller, cache_dir=args.cache))
    out = ctx.out
    # the law's torque terms need the controller state of every recorded row (bounded: SPLIT_MAX_VALUES)
    rows = int(round(scenario.T / RECORD_PERIOD)) + 1
    # (with sensors the controller saw measured values, not the recorded plant state: no split)
    with_split = (controller.torque_split is not None and rows * controller.nx <= SPLIT_MAX_VALUES
                  and not (sampled and sensors is not None))
    try:
        result = sim.run(progress=ctx.reporter.clock(f"simulate {controller.name}"),
                         stop_at_constraint=stops_at_constraint(controller.name), record_xi=with_split)
    except SimulationError as exc:
        written = _write_stopped(exc, controller, scenario, out, figures=not args.no_figures, with_split=with_split)
        write_failure_json(exc, scenario_name=scenario.name, controller=controller.name, links=scenario.n,
                           path=out / "metrics.json", T=scenario.T, dt=scenario.dt, command="simulate",
                           extra=written["extra"])
        files = ", ".join(str(ctx.shown(p)) for p in [out / "metrics.json", *written["files"]])
        print(f"fjrm-cg: run failed: {exc}{divergence_hint(exc.kind)} (recorded in {files})", file=sys.stderr)
        return EXIT_RUN_FAILED
    write_trajectory_csv(result, out / "trajectory.csv")
    split, drawn = _split(controller, result, scenario, out, figures=not args.no_figures, with_split=with_split)
    write_metrics_json(result, out / "metrics.json", extra=_extra(split))
    figures = ([] if args.no_figures else plot_paper_figures([result], out)) + drawn
    m = result.metrics
    loop = "" if not sampled else (f", the sampled-data loop at Ts = {scenario.Ts:g} s"
                                   + ("" if sensors is None else f" with {sensors.describe()}"))
    print(f"simulate {controller.name}: {scenario.name}, {scenario.n} links{loop}, T = {m.T:g} s, dt = {m.dt:g} s, "
          f"{m.steps} steps in {m.wall_s:.3f} s ({m.steps / m.wall_s:,.0f} steps/s; "
          f"compile {m.compile_s:.2f} s)")
    limit = scenario.torque_limit
    for i in range(scenario.n):
        saturated = ("" if m.saturated_s is None else
                     f" (limit {limit[i]:g} N m, at it {m.saturated_s[i]:.4g} s, {m.tail_saturated_s[i]:.4g} s in the tail)")
        print(f"  joint {i + 1}: max|e| = {m.max_abs_e[i]:.3e} rad, tail max|e| = "
              f"{m.tail_max_abs_e[i]:.3e} rad, tail rms e = {m.tail_rms_e[i]:.3e} rad, "
              f"max|tau| = {m.max_abs_tau[i]:.3e} N m{saturated}")
    rate = scenario.actuators.torque_rate_limit
    if rate is not None:      # a continuous-time run has no previous sample to slew-limit from
        print(f"  peak torque rate {', '.join(f'{v:.4g}' for v in m.max_rate_tau_per_s)} N m/s against the rate limit "
              f"{', '.join(f'{v:g}' for v in rate)} N m/s (which the sampled step applies, not this continuous run: "
              "deploy-study and crosscheck run it)")
    if split is not None:        # the term that asks for the most, per joint (docs/robot.md "Where the torque goes")
        peaks = split.peak()
        for i in range(scenario.n):
            top = sorted(split.terms, key=lambda k: -peaks[k][i])[:3]
            print(f"  joint {i + 1} torque terms, peak: " + ", ".join(f"{k} {peaks[k][i]:.4g}" for k in top) + " N m")
    elif controller.torque_split is not None:
        why = ("the controller saw the sensors' measurements, not the recorded plant state" if sampled and sensors
               else f"{rows:,} rows of {controller.nx} states are more than the {SPLIT_MAX_VALUES:,} values kept for it")
        print(f"  torque terms not split: {why}")
    print(f"  constraint held: {m.constraint_held}; wrote {ctx.shown(out / 'trajectory.csv')}, "
          f"{ctx.shown(out / 'metrics.json')} and {len(figures)} figures")
    return EXIT_OK
