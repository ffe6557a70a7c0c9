"""``fjrm-cg codegen``: generate the C controller module of a scenario, or check a folder
against a fresh generation (docs/c-module.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from codegen.cross import TARGETS
from codegen.precision import REALS
from symbolic import ParameterError

from ..studies.cmodule import generated_root, module_prefix
from ..studies.codegen_study import check_module, write_module
from ..studies.target_emulation import NO_TIMING_MODEL
from ..controllers import build_controller
from .context import Context, add_reference_option, add_scenario_options, controller_name, load_scenario
from .parser import positive_float
from .status import EXIT_FAILED, EXIT_OK


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_reference_option(p)
    add_scenario_options(p, horizon=False)
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default codegen/generated/<controller>[_baked]; with --scenario "
                        "out/codegen/<controller>[_baked])")
    p.add_argument("--baked", action="store_true",
                   help="compile the parameters in as constants (the C API then takes no p)")
    p.add_argument("--check", action="store_true",
                   help="do not write: exit 1 if the folder differs from a fresh generation")
    p.add_argument("--targets", default="",
                   help="also cross-compile with zig cc and record sizes and the worst stack frame in the "
                        "manifest, and for cortex-m4f (a float module) and aarch64-linux-musl the instructions "
                        f"per step run in the unicorn emulator: 'all' or a comma list of {', '.join(TARGETS)} (needs the cross "
                        "extra)")
    p.add_argument("--clock-mhz", type=positive_float, default=168.0,
                   help="the target's clock for the step's time from the emulated cycles (default 168, an "
                        "STM32F4's)")
    p.add_argument("--real", choices=tuple(REALS), default="double",
                   help="floating-point type of storage and arithmetic (float: single precision, prefix "
                        "fjrm_<controller>_f32, folder <controller>_f32; docs/deployment.md)")


def _targets(text: str) -> tuple:
    """The cross targets of ``--targets``: none, ``all``, or a comma list of names."""
    if not text:
        return ()
    names = list(TARGETS) if text == "all" else [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in names if t not in TARGETS]
    if unknown:
        raise ParameterError(f"--targets: {', '.join(unknown)} unknown; allowed: all, {', '.join(TARGETS)}")
    return tuple(TARGETS[t] for t in names)


def run(args: argparse.Namespace, ctx: Context) -> int:
    scenario = load_scenario(args)
    controller = build_controller(controller_name(args, scenario), scenario, reference=args.reference)
    folder = module_prefix(controller, args.real).removeprefix("fjrm_") + ("_baked" if args.baked else "")
    flag = (" --baked" if args.baked else "") + ("" if args.real == "double" else f" --real {args.real}")
    # A user's scenario never overwrites the committed Section 4 module by default.
    default_root = generated_root() if args.scenario is None else Path("out") / "codegen"
    out = args.out if args.out is not None else default_root / folder
    if args.check:
        check = check_module(controller, scenario, out, baked=args.baked, real=args.real)
        if check.targets:
            flag += " --targets " + ",".join(check.targets)
        if not check.passed:
            print(f"fjrm-cg: codegen --check: {out} differs from a fresh generation in: "
                  f"{', '.join(check.differ)} (run 'fjrm-cg codegen{flag}')", file=sys.stderr)
            return EXIT_FAILED
        print(f"codegen --check: {out} matches a fresh generation byte for byte")
        return EXIT_OK
    module = write_module(controller, scenario, out, baked=args.baked, real=args.real, targets=_targets(args.targets))
    print(f"codegen {controller.name}: {scenario.name}, {scenario.n} links; wrote {out} "
          f"({'baked' if args.baked else 'runtime'} parameters, {args.real}; build with 'make -C {out}')")
    for line in _step_budget(module.manifest, args.clock_mhz, scenario.Ts):
        print(line)
    return EXIT_OK


def _step_budget(manifest: dict, mhz: float, Ts: float) -> list[str]:
    """A line per emulated target: the step's cost and, under the Cortex-M4 cycle model, its time
    at ``mhz`` against the sample time ``Ts`` [s] (docs/deployment.md "On the target, emulated")."""
    lines = []
    for name, target in manifest.get("targets", {}).items():
        e = target.get("emulated")
        why = NO_TIMING_MODEL.get(name, "no timing model")
        if not e:
            lines.append(f"  {name}: built; no step time: {why}")
            continue
        text = f"  {name}: {e['instructions_per_step']['mean']:,.0f} instructions per step (emulated)"
        cycles = e.get("cycles_per_step")
        if cycles:
            us = cycles["mean"] / mhz
            verdict = ("fits" if us * 1e-6 <= Ts else "MORE than") + f" Ts = {Ts * 1e6:g} us"
            text += (f", {cycles['mean']:,.0f} cycles (Cortex-M4 model, zero-wait memory) = {us:.1f} us at "
                     f"{mhz:g} MHz: {verdict}")
            flash = e.get("cycles_per_step_flash")
            if flash:
                text += (f"; code in flash at 5 wait states: {flash['art_on'] / mhz:.1f} us with the ART cache, "
                         f"{flash['art_off'] / mhz:.1f} us without")
        else:
            text += f"; no step time: {why}"
        lines.append(text)
    return lines
