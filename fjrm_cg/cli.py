"""The ``fjrm-cg`` command line."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

from codegen import CodegenError
from symbolic import ParameterError, ScenarioParams

from .controllers import CONTROLLER_NAMES, UnknownControllerError, build_controller
from .figures import plot_paper_figures
from .outputs import write_failure_json, write_metrics_json, write_trajectory_csv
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
    return parser


def _simulate(args: argparse.Namespace) -> int:
    scenario = ScenarioParams.section4(links=args.links, T=args.T, dt=args.dt)
    controller = build_controller(args.controller, scenario)
    sim = Simulator(scenario, controller, cache_dir=args.cache)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    try:
        result = sim.run(progress=_Progress(f"simulate {args.controller}"))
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fjrm-cg``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return _simulate(args)
    except (ParameterError, UnknownControllerError) as exc:
        print(f"fjrm-cg: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CodegenError as exc:
        print(f"fjrm-cg: code generation failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    raise AssertionError(f"unhandled command {args.command!r}")


if __name__ == "__main__":
    sys.exit(main())
