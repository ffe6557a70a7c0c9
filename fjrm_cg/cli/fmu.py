"""``fjrm-cg fmu``: the controller and its plant as FMI 2.0 co-simulation FMUs, validated by
fmpy, the controller FMU replayed against the C API, the two co-simulated (docs/deployment.md "FMU")."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


from codegen.fmu import FMU_PLATFORM
from symbolic import ParameterError

from ..controllers import build_controller
from ..studies.fmu_cosim import COSIM_TAIL, cosim_check, export_fmus, validate
from ..io.outputs import write_json_atomic
from ..run.progress import Stages
from .context import Context, add_reference_option, add_scenario_options, controller_name, load_scenario
from .parser import add_out
from .status import EXIT_FAILED, EXIT_OK



def add_arguments(p: argparse.ArgumentParser) -> None:
    add_reference_option(p)
    add_scenario_options(p)
    add_out(p, "fmu")
    p.add_argument("--no-checks", action="store_true", help="only export (no validation, replay or co-simulation)")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder (the sampled-data reference run)")


def run(args: argparse.Namespace, ctx: Context) -> int:
    scenario = load_scenario(args)
    controller = build_controller(controller_name(args, scenario), scenario, reference=args.reference)
    if scenario.Ts > scenario.T:
        raise ParameterError(f"fmu: Ts = {scenario.Ts:g} s: must be <= T = {scenario.T:g} s")
    out = ctx.out
    stages = Stages(ctx.reporter, "fmu stages", 1 if args.no_checks else 3)
    stages.begin("generating the module and building the two FMUs")
    files = export_fmus(controller, scenario, out)
    report: dict = {"controller": controller.name, "scenario": scenario.name, "Ts": scenario.Ts, "T": scenario.T,
                    "controller_fmu": files.controller.name, "plant_fmu": files.plant.name}
    passed = True
    if not args.no_checks:
        stages.begin("fmpy validation of both FMUs")
        problems = {f.name: validate(f) for f in (files.controller, files.plant)}
        stages.begin(f"co-simulating the two FMUs over {scenario.T:g} s, the controller FMU against the C API at "
                     "every step, and the sampled-data reference")
        chk = cosim_check(files, controller, scenario, out / "build", cache_dir=args.cache)
        shutil.rmtree(out / "build", ignore_errors=True)       # our own build folder inside the staging run
        co_tail, ref_tail = chk.cosim_tail, chk.sampled_tail
        within = all(abs(a - b) <= COSIM_TAIL * b for a, b in zip(co_tail, ref_tail))
        passed = not any(problems.values()) and chk.replay_identical and within and chk.init_is_first_step
        report.update({"validation": problems, "replay_bit_identical": chk.replay_identical,
                       "replay_max_abs_difference": chk.replay_max_abs_difference,
                       "replay_samples": chk.replay_samples, "cosim_tail_max_abs_e": list(co_tail),
                       "sampled_tail_max_abs_e": list(ref_tail), "cosim_within": COSIM_TAIL,
                       "init_mode_tau": list(chk.tau_init),
                       "init_mode_tau_is_first_step": chk.init_is_first_step,
                       "last_step": chk.last_step})
    stages.close()
    report["passed"] = passed
    write_json_atomic(out / "fmu.json", report)
    print(f"fmu {controller.name}: wrote {ctx.shown(files.controller)} and {ctx.shown(files.plant)} "
          f"(FMI 2.0 co-simulation, {FMU_PLATFORM}, Ts = {scenario.Ts:g} s)")
    if not args.no_checks:
        for name, probs in report["validation"].items():
            print(f"{'PASS' if not probs else 'FAIL'}  fmpy validation of {name}: "
                  + ("no problem" if not probs else "; ".join(probs)))
        print(f"{'PASS' if report['replay_bit_identical'] else 'FAIL'}  controller FMU vs C API on the recorded "
              f"{report['replay_samples']} measurements: max |tau difference| {report['replay_max_abs_difference']:g} N m")
        init_ok = report["init_mode_tau_is_first_step"]
        print(f"{'PASS' if init_ok else 'FAIL'}  torque read in Initialization Mode from the plant's outputs there: "
              + ", ".join(f"{v:.6g}" for v in report["init_mode_tau"]) + " N m"
              + (", the first step's" if init_ok else ", not the first step's"))
        tails = ", ".join(f"{a:.4e} vs {b:.4e}" for a, b in zip(co_tail, ref_tail))
        print(f"{'PASS' if within else 'FAIL'}  two FMUs co-simulated by fmpy: tail max|e| per joint {tails} rad "
              f"(sampled-data run; within {COSIM_TAIL:.0%}; the master sums its time, last step {report['last_step']:.3g} s)")
    print(f"wrote {ctx.shown(out / 'fmu.json')}")
    return EXIT_OK if passed else EXIT_FAILED
