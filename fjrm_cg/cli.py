"""The ``fjrm-cg`` command line."""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
import time
from pathlib import Path
from typing import Sequence

from codegen import CodegenError
from symbolic import ParameterError, ScenarioParams
from verification.conditions import paper_gain_sets

from .cmodule import GENERATED_ROOT, check_controller_module, generate_controller_module
from .controllers import (CONTROLLER_NAMES, UnknownControllerError, build_controller, canonical_name,
                          stops_at_constraint)
from .crosscheck import run_crosscheck
from .deploy_study import DEFAULT_TS_GRID, largest_ts_within, run_deploy_study, write_deploy_study
from .figures import plot_paper_figures
from .reproduce import run_reproduce
from .sweep import run_sweep, write_sweep
from .verify import load_gains_toml, run_verify, write_report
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
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return v


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fjrm-cg",
        description="DNISMCO for flexible-joint robots: symbolic models, simulation, C code.")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="simulate the Section 4 scenario and write CSV, JSON, figures")
    sim.add_argument("--controller", default="dnismco",
                     help=f"controller name (one of: {', '.join(CONTROLLER_NAMES)}; default dnismco)")
    sim.add_argument("--T", type=_positive_float, default=10.0, help="horizon [s] (default 10)")
    sim.add_argument("--dt", type=_positive_float, default=1e-4, help="RK4 step [s] (default 1e-4)")
    sim.add_argument("--links", type=int, default=2, help="number of links: 2 (Section 4) or 3")
    sim.add_argument("--out", type=Path, default=Path("out/simulate"), help="output directory")
    sim.add_argument("--cache", type=Path, default=None,
                     help="directory for compiled simulators (default $FJRM_CG_CACHE or ~/.cache/fjrm-cg)")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")

    gen = sub.add_parser("codegen", help="generate the C controller module (or check the committed one)")
    gen.add_argument("--controller", default="dnismco", help="controller name (default dnismco)")
    gen.add_argument("--out", type=Path, default=None,
                     help="output folder (default codegen/generated/<controller>[_baked])")
    gen.add_argument("--baked", action="store_true",
                     help="compile the parameters in as constants (the C API then takes no p)")
    gen.add_argument("--check", action="store_true",
                     help="do not write: exit 1 if the folder differs from a fresh generation")

    xc = sub.add_parser("crosscheck", help="cross-check the generated C against the CasADi Functions")
    xc.add_argument("--controller", default="dnismco", help="controller name (default dnismco)")
    xc.add_argument("--out", type=Path, default=Path("out/crosscheck"), help="output folder")
    xc.add_argument("--count", type=int, default=10_000, help="random points of the pointwise check")
    xc.add_argument("--T", type=_positive_float, default=10.0, help="closed-loop horizon [s] (default 10)")
    xc.add_argument("--cache", type=Path, default=None, help="compile cache folder")

    dep = sub.add_parser("deploy-study", help="sampled-data runs over controller sample times Ts")
    dep.add_argument("--controller", default="dnismco", help="controller name (default dnismco)")
    dep.add_argument("--out", type=Path, default=Path("out/deploy-study"), help="output folder")
    dep.add_argument("--T", type=_positive_float, default=10.0, help="horizon [s] (default 10)")
    dep.add_argument("--Ts", type=_positive_float, nargs="+", default=None,
                     help="sample times [s] (default 1e-5 ... 2e-3)")
    dep.add_argument("--hold", nargs="+", default=["foh", "zoh"], choices=["foh", "zoh"],
                     help="update input models to compare (default both)")
    dep.add_argument("--cache", type=Path, default=None, help="compile cache folder")

    rep = sub.add_parser("reproduce", help="the main job: every Section 4 run, Figs 3-12, comparison, claims, C check")
    rep.add_argument("--out", type=Path, default=Path("out/reproduce"), help="output folder")
    rep.add_argument("--T", type=_positive_float, default=10.0, help="horizon [s] (default 10)")
    rep.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    rep.add_argument("--no-crosscheck", action="store_true", help="skip regenerating and cross-checking the C")
    rep.add_argument("--cache", type=Path, default=None, help="compile cache folder")

    sw = sub.add_parser("sweep", help="Monte Carlo over plant uncertainty (masses, inertias +-40%, disturbance +-50%)")
    sw.add_argument("--controller", required=True,
                    help=f"controller name(s), comma-separated, or 'all' ({', '.join(CONTROLLER_NAMES)})")
    sw.add_argument("--n", type=int, required=True, help="number of uncertain plants (>= 1)")
    sw.add_argument("--seed", type=int, required=True, help="random seed (>= 0)")
    sw.add_argument("--T", type=_positive_float, default=10.0, help="horizon [s] (default 10)")
    sw.add_argument("--out", type=Path, default=Path("out/sweep"), help="output folder")
    sw.add_argument("--cache", type=Path, default=None, help="compile cache folder")

    ver = sub.add_parser("verify", help="Lyapunov identities, gain conditions, feasibility, linear analysis")
    ver.add_argument("--params", type=Path, default=None,
                     help="TOML file of gains (DnismcoGains field names); default: the paper's five sets")
    ver.add_argument("--out", type=Path, default=Path("out/verify"), help="output folder")
    ver.add_argument("--strict", action="store_true", help="exit 1 also when a gain condition is violated")
    ver.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    return parser


def _reproduce(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers}: must be >= 1")
    executor = ProcessPoolExecutor(max_workers=args.workers) if args.workers else None
    try:
        info = run_reproduce(args.out, T=args.T, executor=executor, cache_dir=args.cache,
                             crosscheck=not args.no_crosscheck)
    finally:
        if executor is not None:
            executor.shutdown()
    t = info["timing"]
    print(f"reproduce: {len(info['figures'])} figures, comparison.md, claims.md in {args.out}; "
          f"{t['total_s']:.1f} s wall (simulations {t['simulations_s']:.1f} s, figures {t['figures_s']:.1f} s"
          + (f", C cross-check {t['crosscheck_s']:.1f} s in parallel" if t["crosscheck_s"] else "") + ")")
    if info["failed"]:
        print(f"runs that stopped early (recorded in comparison.md): {', '.join(info['failed'])}")
    if info["crosscheck_passed"] is not None:
        differs = info["committed_differs"]
        committed = ("not found here (run from the repository root to compare them)" if differs is None
                     else "match" if not differs else "DIFFER: " + ", ".join(differs))
        print(f"C controller regenerated in {args.out / 'codegen'}; cross-check "
              f"{'passed' if info['crosscheck_passed'] else 'FAILED'}; committed files {committed}")
        if not info["crosscheck_passed"] or info["committed_differs"]:
            return EXIT_FAILED
    return EXIT_OK


def _sweep(args: argparse.Namespace) -> int:
    names = list(CONTROLLER_NAMES) if args.controller.strip().lower() == "all" else \
        [c for c in args.controller.split(",") if c.strip()]
    rows = run_sweep(names, args.n, args.seed, T=args.T, cache_dir=args.cache)
    paths = write_sweep(rows, args.out, n=args.n, seed=args.seed, T=args.T)
    print((args.out / "sweep.md").read_text())
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return EXIT_OK


def _verify(args: argparse.Namespace) -> int:
    if args.params is not None:
        gain_sets = {f"user ({args.params.name})": load_gains_toml(args.params)}
    else:
        gain_sets = paper_gain_sets()
    report = run_verify(gain_sets, cache_dir=args.cache)
    paths = write_report(report, gain_sets, args.out)
    for r in report.identities:
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name} {r.equation}: residual {r.residual:.2e} "
              f"(tol {r.tolerance:g})")
    for name, rows in report.conditions.items():
        bad = [r.key for r in rows if r.passed is False]
        print(f"conditions, {name}: {sum(r.passed is True for r in rows)} hold, "
              f"{len(bad)} violated ({', '.join(bad) or 'none'}), {sum(r.passed is None for r in rows)} not evaluable")
    print(f"feasible gain set: {'yes' if report.feasibility.feasible else 'no'}")
    print(f"wrote {', '.join(str(p) for p in paths[:2])} and {len(paths) - 2} plots")
    if not report.identities_passed:
        return EXIT_FAILED
    if args.strict and not report.conditions_passed:
        return EXIT_FAILED
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    scenario = ScenarioParams.section4(links=args.links, T=args.T, dt=args.dt)
    controller = build_controller(args.controller, scenario)
    sim = Simulator(scenario, controller, cache_dir=args.cache)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    try:
        result = sim.run(progress=_Progress(f"simulate {controller.name}"),
                         stop_at_constraint=stops_at_constraint(controller.name))
    except SimulationError as exc:
        path = write_failure_json(exc, scenario_name=scenario.name, controller=controller.name,
                                  links=scenario.n, path=out / "metrics.json")
        print(f"fjrm-cg: run failed: {exc} (recorded in {path})", file=sys.stderr)
        return EXIT_RUN_FAILED
    write_trajectory_csv(result, out / "trajectory.csv")
    write_metrics_json(result, out / "metrics.json")
    figures = [] if args.no_figures else plot_paper_figures([result], out)
    m = result.metrics
    print(f"simulate {controller.name}: {scenario.n} links, T = {m.T:g} s, dt = {m.dt:g} s, "
          f"{m.steps} steps in {m.wall_s:.3f} s ({m.steps / m.wall_s:,.0f} steps/s; "
          f"compile {m.compile_s:.2f} s)")
    for i in range(scenario.n):
        print(f"  joint {i + 1}: max|e| = {m.max_abs_e[i]:.3e} rad, tail max|e| = "
              f"{m.tail_max_abs_e[i]:.3e} rad, tail rms e = {m.tail_rms_e[i]:.3e} rad, "
              f"max|tau| = {m.max_abs_tau[i]:.3e} N m")
    print(f"  constraint held: {m.constraint_held}; wrote {out / 'trajectory.csv'}, "
          f"{out / 'metrics.json'} and {len(figures)} figures")
    return EXIT_OK


def _codegen(args: argparse.Namespace) -> int:
    scenario = ScenarioParams.section4()
    controller = build_controller(args.controller, scenario)
    out = args.out if args.out is not None else GENERATED_ROOT / (controller.name + ("_baked" if args.baked else ""))
    if args.check:
        if not (out / "manifest.json").is_file():
            print(f"fjrm-cg: codegen --check: {out} holds no generated module", file=sys.stderr)
            return EXIT_FAILED
        differ = check_controller_module(controller, scenario, out, baked=args.baked)
        if differ:
            print(f"fjrm-cg: codegen --check: {out} differs from a fresh generation in: "
                  f"{', '.join(differ)} (run 'fjrm-cg codegen{' --baked' if args.baked else ''}')",
                  file=sys.stderr)
            return EXIT_FAILED
        print(f"codegen --check: {out} matches a fresh generation byte for byte")
        return EXIT_OK
    generate_controller_module(controller, scenario, out, baked=args.baked)
    print(f"codegen {controller.name}: wrote {out} ({'baked' if args.baked else 'runtime'} parameters)")
    return EXIT_OK


def _crosscheck(args: argparse.Namespace) -> int:
    if args.count < 1:
        raise ParameterError(f"--count = {args.count}: must be >= 1")
    scenario = ScenarioParams.section4(T=args.T)
    controller = build_controller(args.controller, scenario)
    records = run_crosscheck(controller, scenario, work=args.out / "build", count=args.count,
                             cache_dir=args.cache)
    write_json_atomic(args.out / "crosscheck.json", {"controller": controller.name,
                                                     "checks": [r.as_dict() for r in records]})
    for r in records:
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name}: max abs {r.max_abs:.3e}, max rel {r.max_rel:.3e}"
              f" (tol {r.tolerance:g}), max ulp {r.max_ulp:g}")
    print(f"wrote {args.out / 'crosscheck.json'}")
    return EXIT_OK if all(r.passed for r in records) else EXIT_FAILED


def _deploy_study(args: argparse.Namespace) -> int:
    scenario = ScenarioParams.section4(T=args.T)
    grid = tuple(args.Ts) if args.Ts else DEFAULT_TS_GRID
    name = canonical_name(args.controller)
    rows = run_deploy_study(scenario, Ts_grid=grid, holds=tuple(args.hold), cache_dir=args.cache, controller=name)
    paths = write_deploy_study(rows, args.out, scenario=scenario, controller=name)
    for h in sorted({r.hold for r in rows}):
        best = largest_ts_within(rows, h)
        print(f"deploy-study {h}: largest Ts with tail max |e| <= 1e-4 rad (and at every smaller Ts): "
              f"{'none' if best is None else f'{best:g} s'}")
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fjrm-cg``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "codegen":
            return _codegen(args)
        if args.command == "crosscheck":
            return _crosscheck(args)
        if args.command == "deploy-study":
            return _deploy_study(args)
        if args.command == "verify":
            return _verify(args)
        if args.command == "reproduce":
            return _reproduce(args)
        if args.command == "sweep":
            return _sweep(args)
    except (ParameterError, UnknownControllerError) as exc:
        print(f"fjrm-cg: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CodegenError as exc:
        print(f"fjrm-cg: code generation failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    raise AssertionError(f"unhandled command {args.command!r}")


if __name__ == "__main__":
    sys.exit(main())
