"""``fjrm-cg crosscheck``: the generated C against the CasADi Functions (docs/c-module.md
"Cross-checks"), or with ``--real float`` the single-precision module against the double one."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

from codegen.precision import REALS
from symbolic import ParameterError, ScenarioParams

from ..controllers import build_controller
from ..studies.codegen_study import shipped_module
from ..studies.crosscheck import run_crosscheck
from ..studies.float_study import (FLOAT_LOOP_TAIL, FLOAT_STATE_BOUND, FLOAT_TAU_BOUND, float_closed_loop,
                           float_pointwise, measurement_rounding)
from ..io.outputs import write_json_atomic
from ..run.progress import Stages
from .context import Context, add_reference_option, add_scenario_options, controller_name, load_scenario
from .parser import add_out, bounded_int
from .status import EXIT_FAILED, EXIT_OK


#: --count at most: every point and its four results are held in memory at once (a few kB
#: each; 1e9 grew by 22 MB/s, issue 24), so 100,000 (10x the default) stays well under 1 GB.
MAX_COUNT = 100_000
#: Sample times of ``--float-ts`` at most: each is a closed loop of both modules (1,000 values ran
#: for over 120 s before this bound).
MAX_FLOAT_TS = 8
#: Samples of one float closed loop at most, T / Ts (1e7: 1000 s at 1e-4 s; Ts = 1e-7 grew 81 MB/s
#: before the loops were streamed, and 1e-300 ended in a traceback).
MAX_FLOAT_LOOP_SAMPLES = 10_000_000


def float_ts_list(text: str | None, scenario) -> list[float]:
    """The sample times of ``--float-ts`` (default: the scenario's Ts and 3 Ts, capped at T),
    each a number with T / Ts <= MAX_FLOAT_LOOP_SAMPLES and Ts <= T, at most MAX_FLOAT_TS;
    else one ParameterError naming the option and the range."""
    lo = scenario.T / MAX_FLOAT_LOOP_SAMPLES
    if text is None:
        # 3 Ts as a person writes it (3e-4, not 3.0000000000000003e-4: the docs' recorded loop)
        default = sorted({scenario.Ts, min(float(f"{3 * scenario.Ts:.12g}"), scenario.T)})
        if default[0] < lo:         # the default is held to the bound too
            raise ParameterError(f"--float-ts: the default, the scenario's Ts = {scenario.Ts:g} s, gives more than "
                                 f"{MAX_FLOAT_LOOP_SAMPLES:,} samples over T = {scenario.T:g} s; give sample times "
                                 f">= {lo:g} s, or a shorter --T")
        return default
    rule = (f"a comma list of at most {MAX_FLOAT_TS} sample times in [{lo:g}, {scenario.T:g}] s (T / Ts at most "
            f"{MAX_FLOAT_LOOP_SAMPLES:,} samples)")
    parts = [v.strip() for v in text.split(",") if v.strip()]
    if not parts or len(parts) > MAX_FLOAT_TS:
        raise ParameterError(f"--float-ts: {len(parts)} values; expected {rule}")
    out = []
    for v in parts:
        try:
            ts = float(v)
        except ValueError:
            raise ParameterError(f"--float-ts {v!r}: not a number; expected {rule}") from None
        if not (math.isfinite(ts) and lo <= ts <= scenario.T):
            raise ParameterError(f"--float-ts {v!r}: expected {rule}")
        out.append(ts)
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_reference_option(p)
    add_scenario_options(p)
    add_out(p, "crosscheck")
    p.add_argument("--count", type=bounded_int(1, MAX_COUNT), default=10_000,
                   help=f"random points of the pointwise check (1 to {MAX_COUNT:,})")
    p.add_argument("--module", type=Path, default=None,
                   help="the generated module you ship (a codegen --out folder): first checked byte for byte "
                        "against this scenario's generation, which the checks then run")
    p.add_argument("--real", choices=tuple(REALS), default="double",
                   help="float: the single-precision module against the double one instead (pointwise drift, "
                        "closed loops at each --float-ts, the share of the measurement's rounding; "
                        "docs/deployment.md \"float32\")")
    p.add_argument("--float-ts", default=None,
                   help=f"with --real float: comma list of at most {MAX_FLOAT_TS} sample times of the closed loops "
                        f"[s], each giving at most {MAX_FLOAT_LOOP_SAMPLES:,} samples over T (default: the scenario's "
                        "Ts and 3 Ts, Section 4's 1e-4 and 3e-4 s, the largest at which the paper's gains hold)")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")


def run(args: argparse.Namespace, ctx: Context) -> int:
    scenario = load_scenario(args)
    controller = build_controller(controller_name(args, scenario), scenario, reference=args.reference)
    module = _shipped_module(args, controller)
    if module is not None and not module["matches"]:
        write_json_atomic(ctx.out / "crosscheck.json", {"controller": controller.name, "scenario": scenario.name,
                                                        "passed": False, "module": module, "checks": []})
        return EXIT_FAILED
    if args.real == "float":
        return _float_crosscheck(args, ctx, scenario, controller)
    # Every horizon follows --T when it is given; else the closed loops run the scenario's T
    # and the sampled-vs-continuous criterion a 10 s run (docs/c-module.md "Cross-checks").
    records = run_crosscheck(controller, scenario, work=ctx.out / "build", count=args.count,
                             cache_dir=args.cache, reporter=ctx.reporter,
                             full_horizon=args.T if args.T is not None else 10.0)
    write_json_atomic(ctx.out / "crosscheck.json", {"controller": controller.name, "scenario": scenario.name,
                                                    "passed": all(r.passed for r in records), "module": module,
                                                    "checks": [r.as_dict() for r in records]})
    for r in records:
        if math.isnan(r.max_abs) and not r.passed:      # not compared: the record says why
            print(f"FAIL  {r.name}: {r.method}")
            continue
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name}: max abs {r.max_abs:.3e}, max rel {r.max_rel:.3e}"
              f" (tol {r.tolerance:g}), max ulp {r.max_ulp:g}")
    print(f"wrote {ctx.shown(ctx.out / 'crosscheck.json')}")
    return EXIT_OK if all(r.passed for r in records) else EXIT_FAILED


def _shipped_module(args: argparse.Namespace, controller) -> dict | None:
    """``--module DIR``: the module a user ships, compared byte for byte (the manifest without
    its cross-target sizes) with what this scenario generates
    (:func:`~fjrm_cg.studies.codegen_study.shipped_module`); the checks then run that
    generation, so they hold for DIR.  None without ``--module``."""
    if args.module is None:
        return None
    folder = args.module
    # against the scenario as codegen generates it: --T of the cross-check sets the checks' horizon,
    # which is not part of the shipped module (it would change the demo's default horizon)
    as_generated = load_scenario(args, overrides=False)
    shipped = shipped_module(build_controller(controller.name, as_generated, reference=args.reference), as_generated,
                             folder, real=args.real)
    if not shipped.matches:
        print(f"FAIL  --module {folder}: differs from this scenario's generation in {', '.join(shipped.differ)} "
              f"(regenerate it with fjrm-cg codegen{' --scenario ' + str(args.scenario) if args.scenario else ''}"
              f"{' --controller ' + controller.name if args.controller else ''}"
              f"{' --baked' if shipped.baked else ''}{'' if shipped.real == 'double' else ' --real ' + shipped.real}"
              f" --out {folder})")
    else:
        print(f"PASS  --module {folder}: byte-identical to this scenario's generation "
              f"({'baked' if shipped.baked else 'runtime'} parameters, {shipped.real}; manifest.json sha256 "
              f"{shipped.manifest_sha256[:16]}), which the checks below run"
              + ("; the baked step equals the runtime step at the defaults bit for bit (tests)" if shipped.baked
                 else ""))
    return shipped.as_dict()


def _float_crosscheck(args: argparse.Namespace, ctx: Context, scenario: ScenarioParams, controller) -> int:
    ts_list = float_ts_list(args.float_ts, scenario)
    work = ctx.out / "build"
    stages = Stages(ctx.reporter, "float crosscheck stages", 2 + len(ts_list))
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
    write_json_atomic(ctx.out / "float.json", {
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
    print(f"wrote {ctx.shown(ctx.out / 'float.json')}")
    return EXIT_OK if passed else EXIT_FAILED
