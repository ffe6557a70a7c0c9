"""The ``fjrm-cg`` command line."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import logging
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from codegen import CodegenError
from codegen.cross import TARGETS, zig_command
from codegen.fmu import FMU_PLATFORM
from codegen.precision import REALS
from codegen.writer import manifest_targets, module_folder_problem, read_manifest
from symbolic import HOLDS, ParameterError, ScenarioParams, paper_gain_sets

from .cmodule import generated_root, check_controller_module, generate_controller_module, module_prefix
from .controllers import (CONTROLLER_NAMES, UnknownControllerError, build_controller, canonical_name,
                          stops_at_constraint)
from .crosscheck import run_crosscheck
from .horizon import run_horizon_study, write_horizon_study
from .fmu_cosim import COSIM_TAIL, cosim_against_sampled, export_fmus, replay_against_c_api, validate
from .float_study import (FLOAT_LOOP_TAIL, FLOAT_STATE_BOUND, FLOAT_STUDY_TS, FLOAT_TAU_BOUND, float_closed_loop,
                          float_pointwise, measurement_rounding)
from .deploy_study import DEFAULT_TS_GRID, largest_ts_within, run_deploy_study, write_deploy_study
from .figures import plot_paper_figures
from .reproduce import run_reproduce
from .sweep import run_sweep, write_sweep
from .executors import dask_executor
from .progress import Reporter, Stages, make_reporter
from .rundir import RunFolder
from .scenario_file import BUILTIN_SCENARIOS, builtin_scenario, read_scenario, scenario_parameter_table, scenario_text
from .verify import load_gains_toml, run_design, run_verify, write_report
from verification.conditions import CONDITIONS
from .outputs import write_failure_json, write_json_atomic, write_metrics_json, write_trajectory_csv
from .simulate import SimulationError, Simulator

__all__ = ["main", "build_parser"]

#: Exit codes.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_RUN_FAILED = 0, 1, 2, 3


class _Progress:
    """Prints ``t = ... s of T`` to stderr at most every ``period`` seconds of wall time,
    starting once the run has taken ``after`` seconds (short runs stay quiet)."""

    def __init__(self, label: str, *, after: float = 2.0, period: float = 1.0) -> None:
        self.label = label
        self.start = time.perf_counter()
        self.last = self.start
        self.after = after
        self.period = period
        self.shown = False

    def __call__(self, t: float, T: float) -> None:
        now = time.perf_counter()
        if now - self.start < self.after or now - self.last < self.period:
            return
        self.last = now
        self.shown = True
        print(f"{self.label}: t = {t:.3f} s of {T:g} s ({100.0 * t / T:3.0f}%), "
              f"{now - self.start:.1f} s elapsed", file=sys.stderr, flush=True)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad command line is one line on stderr and exit 2 (docs/reliability.md),
    not the usage block: ``fjrm-cg <command> --help`` prints that."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} ('{self.prog} --help' lists the options)\n")


def _add_scenario(p: argparse.ArgumentParser, *, horizon: bool = True, dt: bool = False,
                  controller: bool = True) -> None:
    """The options every command shares: the scenario file and what may override it."""
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario TOML file (default: the paper's Section 4; see 'fjrm-cg scenario --show section4')")
    if controller:
        p.add_argument("--controller", default=None,
                       help=f"controller name (one of: {', '.join(CONTROLLER_NAMES)}; default: the scenario's)")
    if horizon:
        p.add_argument("--T", type=_positive_float, default=None, help="horizon [s] (default: the scenario's, 10)")
    if dt:
        p.add_argument("--dt", type=_positive_float, default=None,
                       help="RK4 step [s] (default: the scenario's, 1e-4)")


def build_parser() -> argparse.ArgumentParser:
    """The ``fjrm-cg`` argument parser: one sub-command per study (``--help`` lists them)."""
    parser = _Parser(
        prog="fjrm-cg",
        description="DNISMCO for flexible-joint robots: symbolic models, simulation, C code.")
    sub = parser.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", action="store_true",
                        help="no progress on stderr (errors and warnings still are)")

    sc = sub.add_parser("scenario", parents=[common], help="print a built-in scenario file, or check one")
    what = sc.add_mutually_exclusive_group(required=True)
    what.add_argument("--show", metavar="NAME", help=f"print a built-in scenario ({', '.join(BUILTIN_SCENARIOS)})")
    what.add_argument("--check", metavar="FILE", type=Path, help="validate a scenario file")
    what.add_argument("--parameters", action="store_true",
                      help="print every key of a scenario file as a Markdown table (units, equations, ranges)")

    sim = sub.add_parser("simulate", parents=[common], help="simulate a scenario and write CSV, JSON, figures")
    _add_scenario(sim, dt=True)
    sim.add_argument("--links", type=int, default=None,
                     help="without --scenario: 2 (Section 4, default) or 3 (the built-in three-link arm)")
    sim.add_argument("--out", type=Path, default=Path("out/simulate"), help="output folder (default out/simulate)")
    sim.add_argument("--cache", type=Path, default=None,
                     help="directory for compiled simulators (default $FJRM_CG_CACHE or ~/.cache/fjrm-cg)")
    sim.add_argument("--no-figures", action="store_true", help="skip the figures (PNG and SVG)")

    gen = sub.add_parser("codegen", parents=[common], help="generate the C controller module (or check the committed one)")
    _add_scenario(gen, horizon=False)
    gen.add_argument("--out", type=Path, default=None,
                     help="output folder (default codegen/generated/<controller>[_baked]; with --scenario "
                          "out/codegen/<controller>[_baked])")
    gen.add_argument("--baked", action="store_true",
                     help="compile the parameters in as constants (the C API then takes no p)")
    gen.add_argument("--check", action="store_true",
                     help="do not write: exit 1 if the folder differs from a fresh generation")
    gen.add_argument("--targets", default="",
                     help="also cross-compile with zig cc and record sizes and the worst stack frame in the "
                          f"manifest: 'all' or a comma list of {', '.join(TARGETS)} (needs the cross extra)")
    gen.add_argument("--real", choices=tuple(REALS), default="double",
                     help="floating-point type of storage and arithmetic (float: single precision, prefix "
                          "fjrm_<controller>_f32, folder <controller>_f32; docs/deployment.md)")

    fm = sub.add_parser("fmu", parents=[common],
                        help="export the controller and its plant as FMI 2.0 co-simulation FMUs, validate them with "
                             "fmpy, replay the controller FMU against the C API and co-simulate the two")
    _add_scenario(fm)
    fm.add_argument("--out", type=Path, default=Path("out/fmu"), help="output folder (default out/fmu)")
    fm.add_argument("--no-checks", action="store_true", help="only export (no validation, replay or co-simulation)")
    fm.add_argument("--cache", type=Path, default=None, help="compile cache folder (the sampled-data reference run)")

    cl = sub.add_parser("claims", parents=[common],
                        help="every claim of comparisons I-VI on the paper's window, on later windows of a longer run "
                             "and over uncertain plants")
    cl.add_argument("--T", type=_positive_float, default=30.0, help="horizon of the long run [s] (default 30)")
    cl.add_argument("--windows", default="5-10,10-15,15-30",
                    help="comma list of start-end windows of the long run [s] (default 5-10,10-15,15-30)")
    cl.add_argument("--plants", type=int, default=10, help="uncertain plants (the sweep's sampling; 0: none)")
    cl.add_argument("--seed", type=int, default=7, help="seed of the plants")
    cl.add_argument("--out", type=Path, default=Path("out/claims"), help="output folder (default out/claims)")
    cl.add_argument("--cache", type=Path, default=None, help="compile cache folder")

    xc = sub.add_parser("crosscheck", parents=[common], help="cross-check the generated C against the CasADi Functions")
    _add_scenario(xc)
    xc.add_argument("--out", type=Path, default=Path("out/crosscheck"), help="output folder (default out/crosscheck)")
    xc.add_argument("--count", type=int, default=10_000, help="random points of the pointwise check")
    xc.add_argument("--module", type=Path, default=None,
                    help="the generated module you ship (a codegen --out folder): first checked byte for byte "
                         "against this scenario's generation, which the checks then run")
    xc.add_argument("--real", choices=tuple(REALS), default="double",
                    help="float: the single-precision module against the double one instead (pointwise drift, "
                         "closed loops at each --float-ts, the share of the measurement's rounding; docs/deployment.md \"float32\")")
    xc.add_argument("--float-ts", default=f"{FLOAT_STUDY_TS[0]:g},{FLOAT_STUDY_TS[1]:g}",
                    help="with --real float: comma list of sample times of the closed loops [s] (default: the "
                         "scenario's Ts and the deployment study's largest, 3e-4 s)")
    xc.add_argument("--cache", type=Path, default=None, help="compile cache folder")

    dep = sub.add_parser("deploy-study", parents=[common], help="sampled-data runs over controller sample times Ts")
    _add_scenario(dep)
    dep.add_argument("--out", type=Path, default=Path("out/deploy-study"), help="output folder (default out/deploy-study)")
    dep.add_argument("--Ts", type=_positive_float, nargs="+", default=None,
                     help="sample times [s] (default 1e-5 ... 2e-3)")
    dep.add_argument("--hold", nargs="+", default=None, choices=list(HOLDS),
                     help="update input models to compare (default: all the controller offers)")
    dep.add_argument("--cache", type=Path, default=None, help="compile cache folder")

    rep = sub.add_parser("reproduce", parents=[common], help="the main job: every Section 4 run, Figs 3-12, comparison, claims, C check")
    rep.add_argument("--out", type=Path, default=Path("out/reproduce"), help="output folder (default out/reproduce)")
    rep.add_argument("--T", type=_positive_float, default=10.0, help="horizon [s] (default 10)")
    rep.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    rep.add_argument("--no-crosscheck", action="store_true", help="skip regenerating and cross-checking the C")
    rep.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    rep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on a Dask scheduler (tcp://host:port) instead of a local process pool")

    sw = sub.add_parser("sweep", parents=[common], help="Monte Carlo over plant uncertainty (masses, inertias, disturbance)")
    _add_scenario(sw, controller=False)
    sw.add_argument("--controller", default=None,
                    help=f"controller name(s), comma-separated, or 'all' ({', '.join(CONTROLLER_NAMES)}; "
                         "default: the scenario's)")
    sw.add_argument("--n", type=int, required=True, help="number of uncertain plants (>= 1)")
    sw.add_argument("--seed", type=int, required=True, help="random seed (>= 0)")
    sw.add_argument("--out", type=Path, default=Path("out/sweep"), help="output folder (default out/sweep)")
    sw.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on a Dask scheduler (tcp://host:port) instead of a local process pool")

    ver = sub.add_parser("verify", parents=[common], help="Lyapunov identities, gain conditions, feasibility, linear analysis")
    _add_scenario(ver, horizon=False, controller=False)
    ver.add_argument("--params", type=Path, default=None,
                     help="TOML file of gains (DnismcoGains field names); default: the scenario's gains, "
                          "or without --scenario the paper's five sets")
    ver.add_argument("--out", type=Path, default=Path("out/verify"), help="output folder (default out/verify)")
    ver.add_argument("--strict", action="store_true", help="exit 1 also when a gain condition is violated")
    ver.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    ver.add_argument("--design", action="store_true",
                     help="instead of the report: search (IPOPT) the gains that maximise the smallest normalised "
                          "margin of the evaluable conditions, then simulate them (docs/verification.md)")
    ver.add_argument("--drop", action="append", default=[], metavar="KEY",
                     help="with --design: leave condition KEY out (repeatable), e.g. --drop 71.1")
    return parser


def _load_scenario(args: argparse.Namespace) -> ScenarioParams:
    """The scenario of ``--scenario`` (default Section 4), with ``--T``/``--dt`` applied."""
    links = getattr(args, "links", None)
    if args.scenario is not None:
        if links is not None:
            raise ParameterError("--links: not with --scenario (the scenario file sets the number of links)")
        scenario = read_scenario(args.scenario)
    else:
        try:
            scenario = ScenarioParams.section4(links=2 if links is None else links)
        except ParameterError as exc:
            raise ParameterError(f"--links: {str(exc).removeprefix('ScenarioParams.section4: ')}") from None
    change = {k: getattr(args, k) for k in ("T", "dt") if getattr(args, k, None) is not None}
    if change:
        try:
            scenario = dataclasses.replace(scenario, **change)
        except ParameterError as exc:
            raise ParameterError(f"--{', --'.join(change)}: {str(exc).removeprefix('ScenarioParams.')}") from None
    return scenario


@contextlib.contextmanager
def _executor(args: argparse.Namespace):
    """``--scheduler``'s Dask executor, or None (the default process pool)."""
    if getattr(args, "scheduler", None) is None:
        yield None
        return
    with dask_executor(args.scheduler) as executor:
        yield executor


def _reporter(args: argparse.Namespace) -> Reporter:
    """Progress on stderr: a bar on a terminal, plain lines otherwise, nothing with --quiet."""
    return make_reporter(getattr(args, "quiet", False))


def _controller_name(args: argparse.Namespace, scenario: ScenarioParams) -> str:
    if args.controller is None:
        return scenario.controller
    try:
        return canonical_name(args.controller)
    except UnknownControllerError as exc:
        raise ParameterError(f"--controller: {exc}") from None


def _reproduce(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers}: must be >= 1")
    with _executor(args) as executor:
        info = run_reproduce(args.out, T=args.T, cache_dir=args.cache, crosscheck=not args.no_crosscheck,
                             workers=args.workers, reporter=_reporter(args), executor=executor,
                             arguments=getattr(args, "argv", None))
    t = info.timing
    print(f"reproduce: {len(info.figures)} figures, comparison.md, claims.md, report.html in {_final(args, args.out)}; "
          f"{t.total_s:.1f} s wall (simulations {t.simulations_s:.1f} s, figures {t.figures_s:.1f} s"
          + (f", C cross-check {t.crosscheck_s:.1f} s in parallel" if t.crosscheck_s else "") + ")")
    if info.failed:
        print(f"runs that stopped early (recorded in comparison.md): {', '.join(info.failed)}")
    if info.crosscheck_passed is not None:
        differs = info.committed_differs
        committed = ("not found here (run from the repository root to compare them)" if differs is None
                     else "match" if not differs else "DIFFER: " + ", ".join(differs))
        print(f"C controller regenerated in {_final(args, args.out / 'codegen')}; cross-check "
              f"{'passed' if info.crosscheck_passed else 'FAILED'}; committed files {committed}")
        if not info.crosscheck_passed or info.committed_differs:
            return EXIT_FAILED
    return EXIT_OK


def _scenario_cmd(args: argparse.Namespace) -> int:
    if args.parameters:
        print(scenario_parameter_table())
        return EXIT_OK
    if args.show is not None:
        sys.stdout.write(scenario_text(builtin_scenario(args.show)))
        return EXIT_OK
    sc = read_scenario(args.check, option="--check")
    print(f"{args.check}: valid scenario \"{sc.name}\": {sc.n} links, controller {sc.controller}, "
          f"T = {sc.T:g} s, dt = {sc.dt:g} s, Ts = {sc.Ts:g} s")
    return EXIT_OK


def _sweep(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args)
    text = args.controller if args.controller is not None else scenario.controller
    names = list(CONTROLLER_NAMES) if text.strip().lower() == "all" else \
        [c for c in text.split(",") if c.strip()]
    with _executor(args) as executor:
        rows = run_sweep(names, args.n, args.seed, T=scenario.T, cache_dir=args.cache, base=scenario,
                         reporter=_reporter(args), executor=executor)
    paths = write_sweep(rows, args.out, n=args.n, seed=args.seed, T=scenario.T, scenario=scenario)
    print((args.out / "sweep.md").read_text())
    print(f"wrote {', '.join(str(_final(args, p)) for p in paths)}")
    return EXIT_OK


def _verify_design(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args)
    start = load_gains_toml(args.params, n=scenario.n) if args.params is not None else scenario.gains
    known = {c.key for c in CONDITIONS}
    unknown = [k for k in args.drop if k not in known]
    if unknown:
        raise ParameterError(f"--drop {', '.join(unknown)}: not a condition; allowed: {', '.join(sorted(known))}")
    d = run_design(scenario, start, drop=tuple(args.drop), cache_dir=args.cache)
    write_json_atomic(args.out / "design.json", d)
    r = d["design"]
    print(f"design over {len(r['conditions'])} conditions" + (f" (dropped: {', '.join(args.drop)})" if args.drop else "")
          + f", each gain within a factor {r['span']:g} of the start:")
    print("  " + ", ".join(f"{k} = {v:.4g}" for k, v in r["gains"].items()))
    if r["exists"]:
        print(f"  every imposed condition holds: smallest normalised margin {r['smallest_margin']:.4g} ({r['hardest']})")
    else:
        print(f"  NO gain set meets every imposed condition: the best smallest normalised margin found is "
              f"{r['smallest_margin']:.4g} ({r['hardest']}) at the gains above")
    for row in d["conditions"]:
        if row["passed"] is not None and row["duplicate_of"] is None:
            print(f"  {'holds   ' if row['passed'] else 'VIOLATED'} {row['key']:5s} margin {row['margin']:.4g}")
    for label in ("start", "designed"):
        tr = d["tracking"][label]
        text = (", ".join(f"{v:.3e}" for v in tr["tail_max_abs_e"]) + " rad tail max|e|, max|tau| "
                + ", ".join(f"{v:.3e}" for v in tr["max_abs_tau"]) + " N m") if tr["status"] == "ok" else \
            f"{tr['status']}: {tr['error']}"
        print(f"  {label} gains, simulated over {scenario.T:g} s: {text}")
    print(f"wrote {_final(args, args.out / 'design.json')}")
    return EXIT_OK if r["exists"] else EXIT_FAILED


def _verify(args: argparse.Namespace) -> int:
    if args.design:
        return _verify_design(args)
    if args.drop:
        raise ParameterError("--drop: only with --design")
    scenario = _load_scenario(args) if args.scenario is not None else None
    n = scenario.n if scenario is not None else 2
    if args.params is not None:
        gain_sets = {f"user ({args.params.name})": load_gains_toml(args.params, n=n)}
    elif scenario is not None:
        gain_sets = {f"{scenario.name} ({args.scenario.name})": scenario.gains}
    else:
        gain_sets = {s.label: s.gains for s in paper_gain_sets()}
    report = run_verify(gain_sets, scenario=scenario, cache_dir=args.cache, reporter=_reporter(args))
    paths = write_report(report, gain_sets, args.out)
    for r in report.identities:
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name} {r.equation}: residual {r.residual:.2e} "
              f"(tol {r.tolerance:g})")
    ia = report.inertia_actual
    print(f"lambda(M) over all q, actual plant: min {ia.lambda_min:.6g}, max {ia.lambda_max:.6g} kg m^2 "
          f"({ia.method})")
    for name, rows in report.conditions.items():
        distinct = [r for r in rows if r.duplicate_of is None]     # the same inequality counted once
        bad = [r.key for r in distinct if r.passed is False]
        print(f"conditions, {name}: {len(distinct)} distinct ({len(rows) - len(distinct)} repeat an earlier one): "
              f"{sum(r.passed is True for r in distinct)} hold, {len(bad)} violated ({', '.join(bad) or 'none'}), "
              f"{sum(r.passed is None for r in distinct)} not evaluable")
        for r in rows:
            if r.passed is None:
                print(f"  n/a      {r.key:5s} not evaluable: {r.printed}"
                      + (f" ({r.uncertain})" if r.uncertain else " (a quantity in it has no value in the paper)"))
                continue
            if r.duplicate_of is not None:
                print(f"  {'holds   ' if r.passed else 'VIOLATED'} {r.key:5s} the same inequality as {r.duplicate_of}")
                continue
            where = f", joint {r.entry}" if r.entry else ""
            used = f", uses {' and '.join(r.extremes)}" if r.extremes else ""
            print(f"  {'holds   ' if r.passed else 'VIOLATED'} {r.key:5s} margin {r.margin:.4g}{where}{used}")
    print(f"feasible gain set: {'yes' if report.feasibility.feasible else 'no'}")
    print(f"wrote {', '.join(str(_final(args, p)) for p in paths[:2])} and {len(paths) - 2} plots")
    if not report.identities_passed:
        return EXIT_FAILED
    if args.strict and not report.conditions_passed:
        return EXIT_FAILED
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args)
    name = _controller_name(args, scenario)
    controller = build_controller(name, scenario)
    sim = Simulator(scenario, controller, cache_dir=args.cache)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    try:
        result = sim.run(progress=None if args.quiet else _Progress(f"simulate {controller.name}"),
                         stop_at_constraint=stops_at_constraint(controller.name))
    except SimulationError as exc:
        write_failure_json(exc, scenario_name=scenario.name, controller=controller.name, links=scenario.n,
                           path=out / "metrics.json", T=scenario.T, dt=scenario.dt, command="simulate")
        print(f"fjrm-cg: run failed: {exc} (recorded in {_final(args, out / 'metrics.json')})", file=sys.stderr)
        return EXIT_RUN_FAILED
    write_trajectory_csv(result, out / "trajectory.csv")
    write_metrics_json(result, out / "metrics.json")
    figures = [] if args.no_figures else plot_paper_figures([result], out)
    m = result.metrics
    print(f"simulate {controller.name}: {scenario.name}, {scenario.n} links, T = {m.T:g} s, dt = {m.dt:g} s, "
          f"{m.steps} steps in {m.wall_s:.3f} s ({m.steps / m.wall_s:,.0f} steps/s; "
          f"compile {m.compile_s:.2f} s)")
    for i in range(scenario.n):
        print(f"  joint {i + 1}: max|e| = {m.max_abs_e[i]:.3e} rad, tail max|e| = "
              f"{m.tail_max_abs_e[i]:.3e} rad, tail rms e = {m.tail_rms_e[i]:.3e} rad, "
              f"max|tau| = {m.max_abs_tau[i]:.3e} N m")
    print(f"  constraint held: {m.constraint_held}; wrote {_final(args, out / 'trajectory.csv')}, "
          f"{_final(args, out / 'metrics.json')} and {len(figures)} figures")
    return EXIT_OK


def _targets(text: str) -> tuple:
    """The cross targets of ``--targets``: none, ``all``, or a comma list of names."""
    if not text:
        return ()
    names = list(TARGETS) if text == "all" else [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in names if t not in TARGETS]
    if unknown:
        raise ParameterError(f"--targets: {', '.join(unknown)} unknown; allowed: all, {', '.join(TARGETS)}")
    if zig_command() is None:
        raise ParameterError("--targets: zig cc is not installed (pip install 'fjrm-cg[cross]', the ziglang package)")
    return tuple(TARGETS[t] for t in names)


def _codegen(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args)
    name = _controller_name(args, scenario)
    controller = build_controller(name, scenario)
    folder = module_prefix(controller, args.real).removeprefix("fjrm_") + ("_baked" if args.baked else "")
    flag = (" --baked" if args.baked else "") + ("" if args.real == "double" else f" --real {args.real}")
    # A user's scenario never overwrites the committed Section 4 module by default.
    default_root = generated_root() if args.scenario is None else Path("out") / "codegen"
    out = args.out if args.out is not None else default_root / folder
    if args.check:
        if not (out / "manifest.json").is_file():
            raise ParameterError(f"codegen --check: {out.resolve()} holds no generated module (looked for its "
                                 "manifest.json; name the folder with --out)")
    problem = module_folder_problem(out)
    if problem is not None:
        raise ParameterError(f"--out {problem}")
    if args.check:
        recorded = manifest_targets(out)
        if recorded:
            flag += " --targets " + ",".join(t.name for t in recorded)
            if zig_command() is None:
                raise ParameterError(f"codegen --check: {out} records cross targets; checking them needs zig cc "
                                     "(pip install 'fjrm-cg[cross]')")
        differ = check_controller_module(controller, scenario, out, baked=args.baked, real=args.real)
        if differ:
            print(f"fjrm-cg: codegen --check: {out} differs from a fresh generation in: "
                  f"{', '.join(differ)} (run 'fjrm-cg codegen{flag}')", file=sys.stderr)
            return EXIT_FAILED
        print(f"codegen --check: {out} matches a fresh generation byte for byte")
        return EXIT_OK
    generate_controller_module(controller, scenario, out, baked=args.baked, real=args.real,
                               targets=_targets(args.targets))
    print(f"codegen {controller.name}: {scenario.name}, {scenario.n} links; wrote {out} "
          f"({'baked' if args.baked else 'runtime'} parameters, {args.real}; build with 'make -C {out}')")
    return EXIT_OK


def _crosscheck(args: argparse.Namespace) -> int:
    if args.count < 1:
        raise ParameterError(f"--count = {args.count}: must be >= 1")
    scenario = _load_scenario(args)
    controller = build_controller(_controller_name(args, scenario), scenario)
    module = _shipped_module(args, scenario, controller)
    if module is not None and not module["matches"]:
        write_json_atomic(args.out / "crosscheck.json", {"controller": controller.name, "scenario": scenario.name,
                                                         "passed": False, "module": module, "checks": []})
        return EXIT_FAILED
    if args.real == "float":
        return _float_crosscheck(args, scenario, controller)
    # Every horizon follows --T when it is given; else the closed loops run the scenario's T
    # and the sampled-vs-continuous criterion a 10 s run (docs/c-module.md "Cross-checks").
    records = run_crosscheck(controller, scenario, work=args.out / "build", count=args.count,
                             cache_dir=args.cache, reporter=_reporter(args),
                             full_horizon=args.T if args.T is not None else 10.0)
    write_json_atomic(args.out / "crosscheck.json", {"controller": controller.name, "scenario": scenario.name,
                                                     "passed": all(r.passed for r in records), "module": module,
                                                     "checks": [r.as_dict() for r in records]})
    for r in records:
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name}: max abs {r.max_abs:.3e}, max rel {r.max_rel:.3e}"
              f" (tol {r.tolerance:g}), max ulp {r.max_ulp:g}")
    print(f"wrote {_final(args, args.out / 'crosscheck.json')}")
    return EXIT_OK if all(r.passed for r in records) else EXIT_FAILED


def _shipped_module(args: argparse.Namespace, scenario: ScenarioParams, controller) -> dict | None:
    """``--module DIR``: the module a user ships, compared byte for byte (the manifest without
    its cross-target sizes) with what this scenario generates; the checks then run that
    generation, so they hold for DIR.  None without ``--module``."""
    if args.module is None:
        return None
    folder = args.module
    manifest = read_manifest(folder) or {}
    try:
        baked, real = bool(manifest["baked"]), str(manifest["real"])
    except KeyError:
        raise ParameterError(f"--module {folder}: holds no generated module (no readable manifest.json with "
                             "'baked' and 'real'; name a codegen --out folder)") from None
    if real not in REALS:
        raise ParameterError(f"--module {folder}: manifest.json has real = {real!r}, not one of {', '.join(REALS)}")
    if real != args.real:
        raise ParameterError(f"--module {folder}: a {real} module; cross-check it with --real {real}")
    expected = module_prefix(controller, real)
    if manifest.get("prefix") != expected:
        raise ParameterError(f"--module {folder}: a module with prefix {manifest.get('prefix')!r}, not {expected!r}; "
                             "name its controller with --controller")
    # against the scenario as codegen generates it: --T of the cross-check sets the checks' horizon,
    # which is not part of the shipped module (it would change the demo's default horizon)
    as_generated = _load_scenario(argparse.Namespace(**{**vars(args), "T": None, "dt": None}))
    differ = check_controller_module(build_controller(controller.name, as_generated), as_generated, folder,
                                     baked=baked, real=real, target_sizes=False)
    digest = hashlib.sha256((folder / "manifest.json").read_bytes()).hexdigest()
    if differ:
        print(f"FAIL  --module {folder}: differs from this scenario's generation in {', '.join(differ)} (regenerate "
              f"it with fjrm-cg codegen{' --scenario ' + str(args.scenario) if args.scenario else ''}"
              f"{' --controller ' + controller.name if args.controller else ''}"
              f"{' --baked' if baked else ''}{'' if real == 'double' else ' --real ' + real} --out {folder})")
    else:
        print(f"PASS  --module {folder}: byte-identical to this scenario's generation ({'baked' if baked else 'runtime'} "
              f"parameters, {real}; manifest.json sha256 {digest[:16]}), which the checks below run"
              + ("; the baked step equals the runtime step at the defaults bit for bit (tests)" if baked else ""))
    return {"path": str(folder.resolve()), "baked": baked, "real": real, "manifest_sha256": digest,
            "matches": not differ, "differs": differ}


def _float_crosscheck(args: argparse.Namespace, scenario: ScenarioParams, controller) -> int:
    try:
        ts_list = [float(v) for v in args.float_ts.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(f"--float-ts {args.float_ts!r}: expected a comma list of sample times in seconds") from None
    if not ts_list or not all(0 < v <= scenario.T for v in ts_list):
        raise ParameterError(f"--float-ts {args.float_ts!r}: each sample time must be in (0, T = {scenario.T:g}] s")
    work = args.out / "build"
    stages = Stages(_reporter(args), "float crosscheck stages", 2 + len(ts_list))
    stages.begin(f"{args.count} seeded points, float module against double")
    point = float_pointwise(controller, scenario, work, count=args.count)
    loops = []
    for Ts in ts_list:
        stages.begin(f"closed loop at Ts = {Ts:g} s, float and double controllers")
        loops.append(float_closed_loop(controller.name, scenario, Ts, work))
    stages.begin("the double controller on float-rounded measurements")
    share = measurement_rounding(controller, scenario, work)
    stages.close()
    passed = point.passed and all(loop.passed for loop in loops)
    write_json_atomic(args.out / "float.json", {
        "controller": controller.name, "scenario": scenario.name, "passed": passed,
        "bounds": {"tau": FLOAT_TAU_BOUND, "state": FLOAT_STATE_BOUND, "loop_tail": FLOAT_LOOP_TAIL},
        "pointwise": dataclasses.asdict(point), "loops": [dataclasses.asdict(v) for v in loops],
        "measurement_rounding": dataclasses.asdict(share)})
    print(f"{'PASS' if point.passed else 'FAIL'}  pointwise, {point.count} points (seed {point.seed}): torque rel. "
          f"error max {point.tau_max:.2e} (bound {FLOAT_TAU_BOUND:g}), median {point.tau_median:.2e}; next state "
          f"max {point.state_max:.2e} (bound {FLOAT_STATE_BOUND:g}), median {point.state_median:.2e}")
    for v in loops:
        e_d = ", ".join(f"{x:.3e}" for x in v.tail_max_e_double)
        e_f = ", ".join(f"{x:.3e}" for x in v.tail_max_e_float)
        print(f"{'PASS' if v.passed else 'FAIL'}  closed loop Ts = {v.Ts:g} s: tail max|e| double ({e_d}) float "
              f"({e_f}) rad; tail max|tau| {v.tail_tau_double:.3e}, tail max|tau diff| {v.tail_tau_difference:.3e} N m")
    print(f"      the double controller on float-rounded measurements: tail max|tau diff| "
          f"{share.tail_tau_difference:.3e} N m (of tail max|tau| {share.tail_tau:.3e})")
    print(f"wrote {_final(args, args.out / 'float.json')}")
    return EXIT_OK if passed else EXIT_FAILED


def _fmu(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args)
    controller = build_controller(_controller_name(args, scenario), scenario)
    if scenario.Ts > scenario.T:
        raise ParameterError(f"fmu: Ts = {scenario.Ts:g} s: must be <= T = {scenario.T:g} s")
    stages = Stages(_reporter(args), "fmu stages", 1 if args.no_checks else 4)
    stages.begin("generating the module and building the two FMUs")
    files = export_fmus(controller, scenario, args.out)
    report: dict = {"controller": controller.name, "scenario": scenario.name, "Ts": scenario.Ts, "T": scenario.T,
                    "controller_fmu": files.controller.name, "plant_fmu": files.plant.name}
    passed = True
    if not args.no_checks:
        stages.begin("fmpy validation of both FMUs")
        problems = {f.name: validate(f) for f in (files.controller, files.plant)}
        stages.begin(f"co-simulating the two FMUs over {scenario.T:g} s, and the sampled-data reference")
        co, co_tail, ref_tail = cosim_against_sampled(files, controller, scenario, cache_dir=args.cache)
        stages.begin("replaying the co-simulation's measurements into the controller FMU and the C API")
        tau_f, tau_c = replay_against_c_api(files, controller, scenario, args.out / "build", co.y, scenario.Ts)
        shutil.rmtree(args.out / "build", ignore_errors=True)
        identical = bool(np.array_equal(tau_f, tau_c))
        within = all(abs(a - b) <= COSIM_TAIL * b for a, b in zip(co_tail, ref_tail))
        passed = not any(problems.values()) and identical and within
        report.update({"validation": problems, "replay_bit_identical": identical,
                       "replay_max_abs_difference": float(np.abs(tau_f - tau_c).max()),
                       "replay_samples": int(len(tau_f)), "cosim_tail_max_abs_e": list(co_tail),
                       "sampled_tail_max_abs_e": list(ref_tail), "cosim_within": COSIM_TAIL})
    stages.close()
    report["passed"] = passed
    write_json_atomic(args.out / "fmu.json", report)
    print(f"fmu {controller.name}: wrote {_final(args, files.controller)} and {_final(args, files.plant)} "
          f"(FMI 2.0 co-simulation, {FMU_PLATFORM}, Ts = {scenario.Ts:g} s)")
    if not args.no_checks:
        for name, probs in report["validation"].items():
            print(f"{'PASS' if not probs else 'FAIL'}  fmpy validation of {name}: "
                  + ("no problem" if not probs else "; ".join(probs)))
        print(f"{'PASS' if report['replay_bit_identical'] else 'FAIL'}  controller FMU vs C API on the recorded "
              f"{report['replay_samples']} measurements: max |tau difference| {report['replay_max_abs_difference']:g} N m")
        tails = ", ".join(f"{a:.4e} vs {b:.4e}" for a, b in zip(co_tail, ref_tail))
        print(f"{'PASS' if within else 'FAIL'}  two FMUs co-simulated by fmpy: tail max|e| per joint {tails} rad "
              f"(sampled-data run; within {COSIM_TAIL:.0%})")
    print(f"wrote {_final(args, args.out / 'fmu.json')}")
    return EXIT_OK if passed else EXIT_FAILED


def _claims(args: argparse.Namespace) -> int:
    windows = []
    for part in (p for p in args.windows.split(",") if p.strip()):
        try:
            a, b = (float(v) for v in part.split("-"))
        except ValueError:
            raise ParameterError(f"--windows {args.windows!r}: expected start-end pairs in seconds, e.g. 5-10,10-15") \
                from None
        windows.append((a, b))
    if not windows:
        raise ParameterError("--windows: name at least one window")
    if args.plants < 0 or args.seed < 0:
        raise ParameterError(f"--plants {args.plants}, --seed {args.seed}: must be >= 0")
    study = run_horizon_study(T_long=args.T, windows=tuple(windows), plants=args.plants, seed=args.seed,
                              cache_dir=args.cache, reporter=_reporter(args))
    paths = write_horizon_study(study, args.out)
    for (comp, claim), v in study.verdicts.items():
        s, n = study.plants[(comp, claim)]
        print(f"{comp:>4}  {claim[:70]:<70}  " + " ".join(f"{'yes' if x else ('no' if x is False else '-'):>3}" for x in v)
              + f"  plants {s}/{n}")
    print(f"columns: {'; '.join(study.columns)}")
    print(f"wrote {', '.join(str(_final(args, p)) for p in paths)}")
    return EXIT_OK if not study.failed else EXIT_RUN_FAILED


def _deploy_study(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args)
    grid = tuple(args.Ts) if args.Ts else DEFAULT_TS_GRID
    name = _controller_name(args, scenario)
    rows = run_deploy_study(scenario, Ts_grid=grid, holds=args.hold, cache_dir=args.cache, controller=name,
                            reporter=_reporter(args))
    paths = write_deploy_study(rows, args.out, scenario=scenario, controller=name)
    for h in sorted({r.hold for r in rows}):
        best = largest_ts_within(rows, h)
        print(f"deploy-study {h}: largest Ts with tail max |e| <= 1e-4 rad (and at every smaller Ts): "
              f"{'none' if best is None else f'{best:g} s'}")
    print(f"wrote {', '.join(str(_final(args, p)) for p in paths)}")
    return EXIT_OK


#: The handler of each command.
_COMMANDS = {"scenario": _scenario_cmd, "simulate": _simulate, "codegen": _codegen, "crosscheck": _crosscheck,
             "fmu": _fmu, "claims": _claims,
             "deploy-study": _deploy_study, "verify": _verify, "reproduce": _reproduce, "sweep": _sweep}
#: Commands whose --out folder holds one whole run (docs/reliability.md "Faults tried").
_RUN_FOLDER_COMMANDS = frozenset({"simulate", "crosscheck", "fmu", "claims", "deploy-study", "verify", "reproduce", "sweep"})
#: Exit status after SIGINT (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130


def _final(args: argparse.Namespace, path: Path) -> Path:
    """Where a file written into the staging folder will be once the run is committed."""
    staging = getattr(args, "staging", None)
    if staging is None:
        return path
    try:
        return args.final_out / Path(path).relative_to(staging)
    except ValueError:
        return path


def _scenario_source(args: argparse.Namespace) -> str | None:
    """The scenario file's text for the run manifest (None: the built-in Section 4)."""
    path = getattr(args, "scenario", None)
    if path is None:
        return None
    try:
        return Path(path).read_text()
    except (OSError, UnicodeDecodeError):
        return None


class _StderrLines(logging.Handler):
    """Library warnings (a cache rebuilt or replaced) as one line each on the current stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"fjrm-cg: warning: {record.getMessage()}", file=sys.stderr)


def _log_to_stderr() -> None:
    logger = logging.getLogger("fjrm_cg")
    if not any(isinstance(h, _StderrLines) for h in logger.handlers):
        logger.addHandler(_StderrLines())
        logger.propagate = False


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fjrm-cg``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    _log_to_stderr()
    handler = _COMMANDS[args.command]
    run: RunFolder | None = None
    try:
        if args.command in _RUN_FOLDER_COMMANDS:
            run = RunFolder(out=args.out, command=args.command, argv=argv, scenario_text=_scenario_source(args))
            args.final_out, args.staging = args.out, run.open()
            args.out = args.staging
        status = handler(args)
        if run is not None:
            run.commit(status={EXIT_OK: "ok", EXIT_FAILED: "check failed", EXIT_RUN_FAILED: "run failed"}
                       .get(status, str(status)))
            run = None
        return status
    except (ParameterError, UnknownControllerError) as exc:
        print(f"fjrm-cg: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CodegenError as exc:
        print(f"fjrm-cg: code generation failed: {str(exc).splitlines()[0]}", file=sys.stderr)
        return EXIT_FAILED
    except SimulationError as exc:      # a run inside a check (crosscheck's continuous run) failed
        print(f"fjrm-cg: run failed: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except OSError as exc:      # a disk full, a folder gone mid-run: the previous run stays
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"fjrm-cg: error: a file could not be read or written: {exc.strerror or exc}{where}; the previous "
              "run in --out, if any, is untouched", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("fjrm-cg: interrupted; no output written (the previous run, if any, is untouched)", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if run is not None:
            run.discard()


if __name__ == "__main__":
    sys.exit(main())
