"""``fjrm-cg verify``: Lyapunov identities, gain conditions, feasibility, linear analysis
(docs/verification.md); with ``--design`` the gain designer instead."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from symbolic import ParameterError, paper_gain_sets
from verification.certify import CERTIFY_BOX_BUDGET, CERTIFY_TIME_CAP
from verification.conditions import CONDITIONS
from verification.checks import is_not_checked
from verification.exact import EXACT_POINTS, is_refused
from verification.exact_record import is_proven
from verification.interval import FlintMissing, require_flint

from ..io.outputs import write_json_atomic, write_text_atomic
from ..report.render_html import to_html
from ..report.render_json import jsonable
from ..report.render_md import to_markdown
from ..errors import divergence_hint
from ..studies.verify import STAGE_NAMES, DesignReport, Tracking, VerifyReport, load_gains_toml, run_design, run_verify
from ..studies.verify_plots import verify_plots
from ..studies.verify_report import exact_status, inertia_basis, inertia_domain, verify_document, verify_json
from .context import Context, add_scenario_options, load_scenario
from .parser import add_out
from .status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_RUN_FAILED



def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_options(p, horizon=False, controller=False)
    p.add_argument("--params", type=Path, default=None,
                   help="TOML file of gains (DnismcoGains field names); default: the scenario's gains, "
                        "or without --scenario the paper's five sets")
    add_out(p, "verify")
    p.add_argument("--strict", action="store_true", help="exit 1 also when a gain condition is violated")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    p.add_argument("--design", action="store_true",
                   help="instead of the report: search (IPOPT) the gains that maximise the smallest normalised "
                        "margin of the evaluable conditions, then simulate them (docs/verification.md)")
    p.add_argument("--drop", action="append", default=[], metavar="KEY",
                   help="with --design: leave condition KEY out (repeatable), e.g. --drop 71.1")
    p.add_argument("--certify", action="store_true",
                   help="also prove lambda(M) intervals and every condition's margin in ball arithmetic "
                        "(python-flint, the certify extra; docs/verification.md \"Certified bounds\")")
    p.add_argument("--certify-boxes", type=int, default=CERTIFY_BOX_BUDGET, metavar="N",
                   help=f"with --certify: the box budget of each lambda(M) search (>= 1; default {CERTIFY_BOX_BUDGET}); "
                        "the interval it reaches is the same on any machine")
    p.add_argument("--certify-time", type=float, default=CERTIFY_TIME_CAP, metavar="SECONDS",
                   help="with --certify: also stop each box search after SECONDS (> 0; default: no time cap; "
                        "a time cap makes the interval depend on the machine's speed)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="the seed of the exact identities' random rational points (default: a fresh one per run, "
                        "recorded in report.json; N replays it)")
    p.add_argument("--exact-points", type=int, default=EXACT_POINTS, metavar="K",
                   help=f"independent random points per sign pattern of each exact identity (1..16; default "
                        f"{EXACT_POINTS}): the false-pass bound is (d/|S|)^K")
    p.add_argument("--only", default=None, metavar="STAGES",
                   help=f"run only these stages, a comma list of {', '.join(STAGE_NAMES)} (a stage another needs "
                        "runs too); e.g. --only conditions gives the condition table in seconds")


def run(args: argparse.Namespace, ctx: Context) -> int:
    if args.design:
        return _design(args, ctx)
    if args.drop:
        raise ParameterError("--drop: only with --design")
    if args.certify:
        try:
            require_flint()
        except FlintMissing as exc:
            print(f"fjrm-cg: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    only = STAGE_NAMES if args.only is None else tuple(v.strip() for v in args.only.split(",") if v.strip())
    scenario = load_scenario(args) if args.scenario is not None else None
    n = scenario.n if scenario is not None else 2
    if args.params is not None:
        gain_sets = {f"user ({args.params.name})": load_gains_toml(args.params, n=n)}
    elif scenario is not None:
        gain_sets = {f"{scenario.name} ({args.scenario.name})": scenario.gains}
    else:
        gain_sets = {s.label: s.gains for s in paper_gain_sets()}
    report = run_verify(gain_sets, scenario=scenario, cache_dir=args.cache, reporter=ctx.reporter, only=only,
                        certify=args.certify, certify_time_cap=args.certify_time,
                        certify_boxes=args.certify_boxes, exact_seed=args.seed, exact_points=args.exact_points)
    figures = verify_plots(report, next(iter(gain_sets.values())), ctx.out)
    names = [p.name for p in figures]
    doc = verify_document(report, gain_sets, names)
    md = write_text_atomic(ctx.out / "report.md", to_markdown(doc))
    js = write_json_atomic(ctx.out / "report.json", verify_json(report, gain_sets, names))
    page = write_text_atomic(ctx.out / "report.html", to_html(doc, figures))
    _print_report(report)
    print(f"wrote {ctx.shown(md)}, {ctx.shown(js)}, {ctx.shown(page)} and {len(figures)} plots")
    if report.failure is not None:
        f = report.failure
        print(f"fjrm-cg: verify: the {f.stage} stage failed: {f.message}{divergence_hint(f.kind)}; the report holds "
              f"the stages finished before it ({', '.join(report.stages) or 'none'})", file=sys.stderr)
        return EXIT_RUN_FAILED
    if not report.identities_passed or report.uncaught_mutations:
        return EXIT_FAILED
    if args.strict and not report.conditions_passed:
        return EXIT_FAILED
    return EXIT_OK


def _print_report(report: VerifyReport) -> None:
    for r in report.identities:
        if is_not_checked(r):
            print(f"not checked  {r.name} {r.equation}: {r.method}")
            continue
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name} {r.equation}: residual {r.residual:.2e} "
              f"(tol {r.tolerance:g})")
    for name, rows in report.mutation_table.items():
        ran = [r for r in rows if not is_not_checked(r)]
        caught = [r.equation for r in ran if not r.passed]
        print(f"{'caught' if caught else 'MISSED'}  wrong law \"{name}\": fails {len(caught)} of the {len(ran)} checks "
              f"that ran" + (f" ({'; '.join(dict.fromkeys(caught))})" if caught else ": verify exits 1"))
    for key, why in report.not_checked.items():
        print(f"not checked  {key}: {why}")
    if report.exact_draw is not None and report.exact_identities:
        d = report.exact_draw
        print(f"exact identities: seed {d.seed}, {d.points} random rational points per sign pattern "
              f"(replay: --seed {d.seed})")
    for r in report.exact_identities:
        status = r.method.split("; ")[0] + ", sampled only" if is_refused(r) else exact_status(r)
        label = "n/a  " if is_refused(r) else (("PROOF" if is_proven(r) else "RAND ") if r.passed else "FAIL ")
        print(f"{label} {r.name} {r.equation}: {status}")
    ia = report.inertia_actual
    if ia is not None:
        print(f"lambda(M) {inertia_domain(report.scenario, report.certified is not None)}, actual plant: min {ia.lambda_min:.6g}, max "
              f"{ia.lambda_max:.6g} kg m^2 ({ia.method})")
    cert = report.certified
    if cert is not None:
        ci = cert.inertia
        for label, c in (("min", ci.lambda_min), ("max", ci.lambda_max)):
            print(f"lambda_{label}(M) {ci.domain}: [{c.lo:.9g}, {c.hi:.9g}] kg m^2, relative width {c.rel_width:.2g}"
                  f" ({c.method})")
    for name, rows in report.conditions.items():
        proofs = {m.key: m for m in cert.margins.get(name, [])} if cert is not None else {}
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
                print(f"  {'holds   ' if r.passed else 'VIOLATED'} {r.key:5s} the same inequality as {r.duplicate_of} ({r.duplicate_how})")
                continue
            where = f", joint {r.entry}" if r.entry else ""
            used = f", uses {' and '.join(r.extremes)} ({inertia_basis(report.scenario, bool(proofs))})" if r.extremes else ""
            m = proofs.get(r.key)
            proof = f"; {m.verdict}, margin in [{m.lo:.6g}, {m.hi:.6g}]" if m is not None and m.lo is not None else ""
            print(f"  {'holds   ' if r.passed else 'VIOLATED'} {r.key:5s} margin {r.margin:.4g}{where}{used}{proof}")
        if proofs:
            kept = [proofs[r.key] for r in distinct if r.key in proofs]
            undecided = [m.key for m in kept if m.verdict == "undecided"]
            print(f"  certified, of the {len(distinct)} distinct: {sum(m.verdict == 'proven holds' for m in kept)} proven "
                  f"to hold, {sum(m.verdict == 'proven violated' for m in kept)} proven violated, "
                  f"{len(undecided)} undecided ({', '.join(undecided) or 'none'})")
    for r in report.young:
        print(f"{'holds   ' if r.passed else 'FINDING '} {r.name}: {'margin' if r.tolerance == 0 else 'residual'} "
              f"{r.residual:.3g}")
    if report.feasibility is not None:
        print(f"feasible gain set: {'yes' if report.feasibility.feasible else 'no'}")


def _tracking_text(tr: Tracking) -> str:
    if not tr.ok:
        return f"{tr.status}: {tr.error}{divergence_hint(tr.status)}"
    return (", ".join(f"{v:.3e}" for v in tr.tail_max_abs_e) + " rad tail max|e|, max|tau| "
            + ", ".join(f"{v:.3e}" for v in tr.max_abs_tau) + " N m")


def _design(args: argparse.Namespace, ctx: Context) -> int:
    scenario = load_scenario(args)
    start = load_gains_toml(args.params, n=scenario.n) if args.params is not None else scenario.gains
    known = {c.key for c in CONDITIONS}
    unknown = [k for k in args.drop if k not in known]
    if unknown:
        raise ParameterError(f"--drop {', '.join(unknown)}: not a condition; allowed: {', '.join(sorted(known))}")
    d: DesignReport = run_design(scenario, start, drop=tuple(args.drop), cache_dir=args.cache)
    path = write_json_atomic(ctx.out / "design.json", jsonable(d))
    r = d.design
    print(f"design over {len(r.conditions)} conditions" + (f" (dropped: {', '.join(args.drop)})" if args.drop else "")
          + f", each gain within a factor {r.span:g} of the start:")
    print("  " + ", ".join(f"{k} = {v:.4g}" for k, v in r.gains.items()))
    if r.exists:
        print(f"  every imposed condition holds: smallest normalised margin {r.smallest_margin:.4g} ({r.hardest})")
    else:
        print(f"  NO gain set meets every imposed condition: the best smallest normalised margin found is "
              f"{r.smallest_margin:.4g} ({r.hardest}) at the gains above")
    for row in d.conditions:
        if row.passed is not None and row.duplicate_of is None:
            print(f"  {'holds   ' if row.passed else 'VIOLATED'} {row.key:5s} margin {row.margin:.4g}")
    for label, tr in (("start", d.start), ("designed", d.designed)):
        print(f"  {label} gains, simulated over {scenario.T:g} s: {_tracking_text(tr)}")
    if r.exists and not d.designed.ok:
        print("  the designed gains meet the imposed conditions but do not track this plant "
              "(the conditions are sufficient, not a design rule: docs/verification.md, \"A gain designer\")")
    print(f"wrote {ctx.shown(path)}")
    return EXIT_OK if d.passed else EXIT_FAILED
