"""``fjrm-cg scenario``: print a built-in scenario file or the parameter table, or check a file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from symbolic import ParameterError
from verification.task_needs import sensing, task_needs

from ..run.compile_time import COMPILE_LAW, expected_compile_s
from ..io.scenario_file import (BUILTIN_SCENARIOS, builtin_scenario, read_scenario, reference_limit_problems,
                             scenario_parameter_table, scenario_summary, scenario_text,
                             start_inertias, task_lines, torque_limit_source)
from .context import Context
from .status import EXIT_OK



def add_arguments(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--show", metavar="NAME", help=f"print a built-in scenario ({', '.join(BUILTIN_SCENARIOS)})")
    what.add_argument("--check", metavar="FILE", type=Path, help="validate a scenario file")
    what.add_argument("--parameters", action="store_true",
                      help="print every key of a scenario file as a Markdown table (units, equations, ranges)")


def run(args: argparse.Namespace, ctx: Context) -> int:
    if args.parameters:
        print(scenario_parameter_table())
        return EXIT_OK
    if args.show is not None:
        sys.stdout.write(scenario_text(builtin_scenario(args.show)))
        return EXIT_OK
    sc = read_scenario(args.check, option="--check")
    print(f"{args.check}: valid scenario \"{sc.name}\": {scenario_summary(sc)}, controller {sc.controller}, "
          f"T = {sc.T:g} s, dt = {sc.dt:g} s, Ts = {sc.Ts:g} s")
    print(f"  {start_inertias(sc)} (the scale of K1 and K2: docs/robot.md \"Gains for your arm\")")
    print(f"  torque limits: {torque_limit_source(sc)}")
    # before a long build, not after it (docs/reliability.md): the recorded law, a floor
    print(f"  the simulator's first build (generation + gcc): about {expected_compile_s(sc.n):.0f} s for n = {sc.n} "
          f"(recorded law {COMPILE_LAW[0]:.3g} n^{COMPILE_LAW[1]:.2f} s, a floor), cached afterwards")
    # valid, but a real arm cannot follow it there (docs/robot.md "From a URDF ..."): a warning, exit 0
    for problem in reference_limit_problems(sc):
        print(f"fjrm-cg: warning: {args.check}: {problem}", file=sys.stderr)
    check_task(sc, str(args.check))
    return EXIT_OK


def check_task(sc, where: str, controller: str | None = None) -> None:
    """Print the task's needs and the sensing ``controller`` (default the scenario's) takes, one
    line per joint (docs/robot.md "Does your arm fit?"); the notes as warnings; raise a
    ParameterError naming every joint or signal that does not fit (exit 2)."""
    needs = task_needs(sc)
    print("  what the task asks (the simulated plant along q_d, through its springs; docs/robot.md \"Does your arm "
          "fit?\"):")
    for line in task_lines(needs):
        print(f"    {line}")
    sensed = sensing(sc, controller)
    print(f"  what {sensed.controller} must sense ([sensors]):")
    for j in sensed.joints:
        print(f"    {j.line()}")
    for note in sensed.notes:
        print(f"fjrm-cg: warning: {where}: {note}", file=sys.stderr)
    problems = needs.problems + sensed.problems
    if problems:
        raise ParameterError(f"{where}: the task does not fit the arm: " + "; ".join(problems))
