"""The report of ``fjrm-cg verify`` from its record (:class:`~fjrm_cg.studies.verify.VerifyReport`):
its :class:`~fjrm_cg.report.document.Document` (report.md, report.html) and its JSON (report.json).
The paper's arguments are in docs/verification.md; the report states what was computed."""

from __future__ import annotations

import re

import numpy as np

from symbolic import ArmParams, DnismcoGains, ScenarioParams
from verification.checks import is_not_checked
from verification.conditions import CONDITIONS
from verification.exact import is_refused
from verification.exact_record import is_proven
from verification.linear import DISTURBANCE_FREQUENCY
from verification.lyapunov_chain import TERM_NAMES, paper_vartheta

from ..report.document import Bullets, Document, Heading, Paragraph, Preformatted, table
from ..report.render_json import jsonable
from .verify import VerifyReport

__all__ = ["verify_document", "verify_json", "format_value", "inertia_domain", "inertia_basis", "exact_status"]


def inertia_domain(scenario: ScenarioParams, certified: bool = False) -> str:
    """Where and how the reported lambda(M) extremes were found: over all q for a planar chain of
    n <= 2 (M affine in cos q2), searched over the relative angles for n >= 3 and over the
    joint-limit box for a URDF arm; "over all q" or "over the box" is proven only by
    ``--certify`` (``certified``), whose intervals the report gives beside them."""
    after = "; certified intervals below" if certified else "; proven only by --certify"
    if isinstance(scenario.actual, ArmParams):
        return f"over the joint-limit box (searched{after})"
    if scenario.n == 1:
        return "over all q (one link: M is constant)"
    if scenario.n == 2:
        return "over all q (n = 2: M affine in cos q2, extremes at q2 in {0, pi})"
    return f"over the relative angles q2..q{scenario.n} (searched{after})"


def inertia_basis(scenario: ScenarioParams, certified: bool = False) -> str:
    """One word for what the lambda(M) a condition uses rests on: ``certified`` (``--certify``),
    ``n = 2 exact`` (the affine argument; n = 1: M constant) or ``searched``."""
    if certified:
        return "certified"
    if not isinstance(scenario.actual, ArmParams) and scenario.n <= 2:
        return f"n = {scenario.n} exact"
    return "searched"


def format_value(v: float | None) -> str:
    """A report number: six significant digits in [1e-3, 1e5), else scientific; ``-`` for none."""
    if v is None:
        return "-"
    if v == 0 or (abs(v) >= 1e-3 and abs(v) < 1e5):
        return f"{v:.6g}"
    return f"{v:.3e}"


def _angles(q: tuple[float, ...], first: int = 2) -> str:
    """The angles of an extreme: a planar chain's relative angles q2..qn, an arm's q1..qn."""
    return ", ".join(f"q{i + first} = {v:.4g}" for i, v in enumerate(q)) or "any q"


def _join(values, fmt: str = ".3e") -> str:
    return ", ".join(f"{v:{fmt}}" for v in values)


def _identities(report: VerifyReport) -> list:
    if "identities" not in report.stages:
        return []
    out = [Heading(text="1. Identities (CasADi Lie derivatives)"),
           table(("check", "equation", "method", "residual", "tolerance", "passed"),
                 [(r.name, r.equation, r.method, f"{r.residual:.2e}", f"{r.tolerance:g}", "yes" if r.passed else "NO")
                  for r in report.identities]),
           Paragraph(text="Estimation-error terms of the full law (derived in docs/verification.md, "
                          "\"The identities checked hold\"; the identity above checks them):"),
           Preformatted(lines=(
               "dA = (A) + K1 s = -(M - M_no)(ddq_d - k1 de - k2 e) - (C - C_NN)(dq_d - k1 e - k2 int e)",
               "                  - (G - G_NN) + tau_d - F - tauD_hat",
               "dB = (B) + K2 s_m = (K2 + Jm k1)(dqmd_hat - dqmd) + Jm (ddqmd_hat - ddqmd)")),
           Paragraph(text="with (A), (B) as in (20); dV2/dt = (26) + s^T dA + s_m^T dB."),
           Heading(text="The same checks on deliberately wrong laws (each must fail somewhere)", level=3),
           Paragraph(text=_mutation_verdict(report)),
           table(("wrong law", *(r.name for r in report.identities[1:]), "caught"),
                 [(name, *(_mutation_cell(rows, r.name) for r in report.identities[1:]),
                   "NO: passes every check that ran" if name in report.uncaught_mutations else "yes")
                  for name, rows in report.mutation_table.items()])]
    out += _exact(report)
    out += _not_checked(report)
    if report.printed_forms:
        out += [Heading(text="Steps that fail as printed (findings; each beside its corrected form)", level=3),
                table(("step", "equation", "method", "residual or margin", "passed"),
                      [(r.name, r.equation, r.method, f"{r.residual:.3g}", "yes" if r.passed else "NO")
                       for r in report.printed_forms])]
    return out


def exact_status(r) -> str:
    """An exact record's verdict in words: proven zero (symbolic reduction) or zero at the random
    points (with the false-pass bound), with the doubles or only with the constants read as
    decimals (the doubles' residual beside it), not zero, or not algebraic (sampled only)."""
    if is_refused(r):
        return "not algebraic: sampled only"
    if not r.passed:
        return f"NOT 0 ({r.residual:.1e})" if "REFUTED" not in r.method else "NOT 0 (refuted by the symbolic reduction)"
    bound = re.search(r"\(d/\|S\|\)\^\d+ = ([0-9.e+-]+)", r.method)
    how = ("proven 0" if is_proven(r) else
           f"0 at the random points (false-pass bound {bound.group(1) if bound else '?'})")
    if r.residual == 0.0:
        return f"{how} with the doubles"
    return f"{r.residual:.1e} with the doubles; {how} with the decimal constants"


def _mutation_cell(rows, name: str) -> str:
    """A wrong law's record of the identity ``name`` (by name: a step that could not run on one
    law is "not checked" there, never a shifted column)."""
    r = next((r for r in rows if r.name == name), None)
    if r is None or is_not_checked(r):
        return "not checked"
    return f"{'fails' if not r.passed else 'holds'} ({r.residual:.1e})"


def _mutation_verdict(report: VerifyReport) -> str:
    bad = report.uncaught_mutations
    if bad:
        return (f"{len(bad)} of {len(report.mutation_table)} wrong laws pass every check that ran "
                f"({'; '.join(bad)}): the checks cannot tell them from DNISMCO on this scenario, and verify exits 1.")
    return f"Each of the {len(report.mutation_table)} wrong laws fails at least one check that ran."


def _not_checked(report: VerifyReport) -> list:
    """Every check not run on this scenario, with why (issue 33: never a silent gap)."""
    rows = [(k, v) for k, v in report.not_checked.items()]
    rows += [(r.name, r.method) for r in report.identities if is_not_checked(r)]
    if not rows:
        return []
    return [Heading(text="Not checked on this scenario", level=3), table(("check", "why"), rows)]


def _exact(report: VerifyReport) -> list:
    if not report.exact_identities:
        return []
    return [Heading(text="The same identities in exact rational arithmetic (fmpq)", level=3),
            Paragraph(text="Each identity's residual evaluated exactly at random rational points, sin and cos "
                           "of the inputs on rational points of the circle (verification/exact.py): a randomized "
                           "identity test, whose false-pass probability the Schwartz-Zippel bound states"
                           + (f" (seed {report.exact_draw.seed}, {report.exact_draw.points} points per sign pattern; "
                              f"`--seed {report.exact_draw.seed}` replays them)" if report.exact_draw else "")
                           + ". Where the residual is small enough it is also reduced symbolically in Q(x, u) "
                           "(verification/polynomial.py): \"proven 0\" is a proof. A graph with exp (the RBF "
                           "network's Gaussians) or another transcendental operation is not algebraic: its "
                           "sampled record above stands."),
            table(("check", "equation", "exact", "method"),
                  [(r.name, r.equation, exact_status(r), r.method) for r in report.exact_identities])]


def _lyapunov(report: VerifyReport, sc: ScenarioParams) -> list:
    if not report.lyapunov:
        return []
    rows = []
    for run in report.lyapunov:
        if run.status != "ok":
            rows.append((run.controller, run.status, *([""] * 7)))
            continue
        k = int(np.argmax(run.t >= run.t[-1] / 2))
        for (th_, N), (_, Nt), (_, bound) in zip(run.frontier, run.tail_frontier, run.implied):
            rows.append((run.controller, f"{run.terms['V3'][k]:.3e}", f"{run.terms['V_NN'][k]:.3e}",
                         f"{run.terms['filters (q~, dq~, ddq~)'][k]:.3e}", f"{th_:g}", format_value(N),
                         format_value(Nt), _join(bound, ".3g"), _join(run.measured_tail)))
    out = [Heading(text="The theorem's conclusion along the runs (plot `lyapunov.png`)", level=3),
           Paragraph(text="V3 (52) and its exact derivative at every recorded sample of each run, W* of (53) the "
                          "least-squares fit of the true C and G over the DNISMCO run (worst relative residual "
                          f"{report.lyapunov[0].ls_residual:.2g}); for each vartheta the smallest N with "
                          "dV3/dt <= -vartheta V3 + N (the frontier of (81)) over the run and over its second half, "
                          "and the bound on |e| the second half's N implies (docs/verification.md, \"The theorem's "
                          f"conclusion along real runs is vacuous\"). The paper's vartheta = {paper_vartheta(sc):g} 1/s. "
                          "(81) is not checked at points of a box: on any compact box inside abs e < ka some finite "
                          "N covers it, so the choice of box, not the controller, would decide such a check."),
           table(("controller", "V3(T/2)", "V_NN(T/2)", "filters(T/2)", "vartheta", "N (whole run)", "N (t >= T/2)",
                  "implied tail bound on abs e [rad]", "measured tail max abs e [rad]"), rows)]
    return out


def _proof(m) -> str:
    """A certified margin as the report's proof cell."""
    if m is None or m.lo is None:
        return "-" if m is None else m.verdict
    return f"{m.verdict}: [{format_value(m.lo)}, {format_value(m.hi)}]"


def _conditions(report: VerifyReport, sc: ScenarioParams) -> list:
    if "conditions" not in report.stages:
        return []
    ia = report.inertia_actual
    first = 1 if isinstance(sc.actual, ArmParams) else 2
    out = [Heading(text="2. Gain conditions"),
           Paragraph(text=f"lambda_min(M) = {ia.lambda_min:.6g} kg m^2 (at {_angles(ia.q_at_min, first)}), lambda_max(M) = "
                          f"{ia.lambda_max:.6g} kg m^2 (at {_angles(ia.q_at_max, first)}) "
                          f"{inertia_domain(sc, report.certified is not None)}, actual plant; "
                          f"method: {ia.method} ({'grid excess' if sc.n <= 2 else 'refinement gain over the grid'} "
                          f"{ia.grid_check:.1e}). Nominal plant: {report.inertia_nominal.lambda_min:.6g}, "
                          f"{report.inertia_nominal.lambda_max:.6g}."),
           Paragraph(text="Conditions as printed; `?` marks a reading the extraction leaves uncertain. "
                          "Margin = lhs - rhs (>= 0 holds, > 0 for strict conditions).")]
    cert = report.certified
    if cert is not None:
        ci = cert.inertia
        out.append(Paragraph(text=f"**Certified** (`--certify`, python-flint arb balls, {cert.seconds:.3g} s, each box "
                                  f"search within {cert.max_boxes} boxes"
                                  + (f" and {cert.time_cap:g} s" if cert.time_cap is not None else "")
                                  + f"): lambda_min(M) in [{ci.lambda_min.lo:.9g}, "
                                  f"{ci.lambda_min.hi:.9g}] (relative width {ci.lambda_min.rel_width:.2g}; "
                                  f"{ci.lambda_min.method}), lambda_max(M) in [{ci.lambda_max.lo:.9g}, "
                                  f"{ci.lambda_max.hi:.9g}] (relative width {ci.lambda_max.rel_width:.2g}; "
                                  f"{ci.lambda_max.method}) {ci.domain}. The proof column gives each margin as a "
                                  "proven interval: it covers the expression graph with its double constants "
                                  "(docs/verification.md \"Certified bounds\")."))
    for name, rows in report.conditions.items():
        copies: dict[str, list] = {}
        for r in rows:
            if r.duplicate_of is not None:
                copies.setdefault(r.duplicate_of, []).append(r)
        cells = []
        proofs = {m.key: m for m in cert.margins.get(name, [])} if cert is not None else {}
        for r in rows:
            if r.duplicate_of is not None:
                continue        # the same inequality as an earlier row: reported once, there
            verdict = "not evaluable" if r.passed is None else ("holds" if r.passed else "VIOLATED")
            same = copies.get(r.key, [])
            key = r.key + (f" = {' = '.join(c.key for c in same)}" if same else "")
            cells.append((f"{key}{' ?' if r.uncertain else ''}", ", ".join([r.after] + [c.after for c in same]),
                          r.printed, format_value(r.lhs), format_value(r.rhs), format_value(r.margin), r.entry or "-",
                          ", ".join(r.extremes) or "-", verdict) + ((_proof(proofs.get(r.key)),) if proofs else ()))
        out += [Heading(text=name, level=3),
                table(("#", "after", "condition", "lhs", "rhs", "margin", "hardest joint", "lambda(M) used", "verdict")
                      + (("proof (certified margin)",) if proofs else ()), cells)]
    same = {r.key: r for rows in report.conditions.values() for r in rows if r.duplicate_of is not None}
    if same:
        out += [Paragraph(text="Repeated conditions (listed once above, at the first; how the margins were shown "
                               "proportional, margin = c x margin of the first, docs/verification.md \"Duplicate "
                               "conditions\"):"),
                Bullets(items=tuple(f"{r.key} = {r.duplicate_of}: {r.duplicate_how}" for r in same.values()))]
    out += [Paragraph(text="Uncertain readings:"),
            Bullets(items=tuple(f"{c.key}: {c.uncertain}" for c in CONDITIONS if c.uncertain))]
    if report.young:
        out += [Heading(text="Young's-inequality steps (28), (65), (71), (79) and the coefficients of the conditions",
                        level=3),
                Paragraph(text="Each step's printed bound against its exact left side (decided exactly: the gap is a "
                               "quadratic form whose Hessian is positive semidefinite by rational LDL^T), and each "
                               "condition's sides derived from the printed bound's and the Lyapunov function's "
                               "Hessians against conditions.py's. A NO is a finding: the step or the condition as "
                               "printed (docs/verification.md \"The Young's-inequality steps\")."),
                table(("check", "equation", "method", "residual or margin", "passed"),
                      [(r.name, r.equation, r.method, f"{r.residual:.3g}", "yes" if r.passed else "NO")
                       for r in report.young])]
    if report.readings:
        out += [Heading(text="Reading sensitivity", level=3),
                Paragraph(text="Each uncertain condition under its alternative reading (the display's, or the plain "
                               "one), against the reading as printed: the verdict for every gain set, and the "
                               "feasibility of every condition, of every condition but 71.1, and of the conditions "
                               "after the same display."),
                table(("condition", "alternative reading", "why", "what changes"),
                      [(rs.key, rs.alternative, rs.why,
                        "; ".join(rs.changes) if rs.changes else "no verdict and no feasibility result")
                       for rs in report.readings])]
    return out


def _feasibility(report: VerifyReport) -> list:
    if "feasibility" not in report.stages:
        return []
    f, ia = report.feasibility, report.inertia_actual
    out = [Heading(text="3. Feasibility (CasADi nlpsol with IPOPT)"),
           Paragraph(text="Search over uniform diagonal gains K1, K2, k1, k2, Ko, Lambda, zeta1, zeta2, Gamma_C, "
                          "Gamma_G, eta_C, eta_G (in log scale, nearest to the first gain set), subject to every "
                          "evaluable condition; multi-start, two stages (feasibility, then distance).")]
    if f.feasible:
        out.append(Paragraph(text=f"A gain set satisfying every evaluable condition exists: {f.gains} "
                                  f"(log distance {f.log_distance:.3g})."))
    else:
        fixes = [k for k, r in report.conflicts.items() if r.feasible]
        out += [Paragraph(text=f"**No gain set satisfies all conditions** (IPOPT: {f.solver_status}; smallest "
                               f"relative violation reached {f.worst_violation:.3g})."),
                Paragraph(text="Dropping one condition at a time, the rest becomes feasible only without: "
                               f"{', '.join(fixes) if fixes else 'none'}."),
                Paragraph(text="28.1, 28.2 (or 65.2) and 71.1 together need 2 lambda_min(M) > lambda_max(M) "
                               "(docs/verification.md, \"The stability "
                               "conditions do not hold\", gives the argument); here 2 lambda_min(M) - "
                               f"lambda_max(M) = {2 * ia.lambda_min - ia.lambda_max:.4g} kg m^2"
                               + (" < 0: they cannot hold at once for this plant, whatever the gains."
                                  if 2 * ia.lambda_min < ia.lambda_max else "."))]
    rl = report.relaxed
    if rl is not None:
        tr, pt = rl.tracking, rl.paper_tracking
        out += [Paragraph(text="Nearest gain set found satisfying every evaluable condition"
                               f"{' except ' + ', '.join(rl.dropped) if rl.dropped else ''}: "
                               + ", ".join(f"{k} = {v:.4g}" for k, v in rl.gains.items())
                               + f" (log distance {rl.log_distance:.3g})."),
                table(("gain set", "status", "tail max abs e [rad]", "max abs tau [N m]"),
                      [("first set", pt.status, _join(pt.tail_max_abs_e), _join(pt.max_abs_tau)),
                       ("relaxed feasible set", tr.status, _join(tr.tail_max_abs_e) or tr.error,
                        _join(tr.max_abs_tau))])]
    return out


def _linear(report: VerifyReport, figures: list[str]) -> list:
    if "analysis" not in report.stages:
        return [Paragraph(text="Figures: " + ", ".join(figures))] if figures else []
    return [Heading(text="4. Linear analysis (python-control)"),
            Paragraph(text="ISS error polynomial s^2 + k1 s + k2:"),
            table(("k1", "k2", "roots", "damping", "natural frequency [rad/s]"),
                  [(f"{a.k1:g}", f"{a.k2:g}", ", ".join(f"{r.real:.4g}" for r in a.roots), _join(a.damping, ".3g"),
                    _join(a.natural_frequency, ".4g")) for a in report.iss]),
            Paragraph(text=f"Filters and DO as estimators (plot `bode_filters_do.png`), at the "
                           f"{DISTURBANCE_FREQUENCY:g} rad/s disturbance:"),
            table(("transfer function", "-3 dB bandwidth [rad/s]", "gain", "phase [deg]", "relative error abs(1 - H)"),
                  [(a.name, f"{a.bandwidth:.4g}", f"{a.gain_at_disturbance:.4f}", f"{a.phase_at_disturbance:.3g}",
                    f"{a.error_at_disturbance:.3g}") for a in report.filters]),
            Paragraph(text="Closed loop linearised (CasADi Jacobian) along the Section 4 trajectory, as `control.ss` "
                           "systems (input tau_d, output e; plot `poles.png`):"),
            table(("t [s]", "states", "max Re(pole)", "min Re(pole)", "slowest abs Re", "unstable"),
                  [(f"{p.t:g}", p.n_states, f"{p.max_real:.4g}", f"{p.min_real:.4g}", f"{p.slowest:.3g}", p.unstable)
                   for p in report.linear]),
            Paragraph(text="Figures: " + ", ".join(figures))]


def _stages_paragraph(report: VerifyReport) -> Paragraph:
    text = f"Stages finished: {', '.join(report.stages) or 'none'}."
    if report.failure is not None:
        f = report.failure
        text += f" **The {f.stage} stage failed** ({f.kind}): {f.message}; the stages after it were not run."
    return Paragraph(text=text)


def verify_document(report: VerifyReport, gain_sets: dict[str, DnismcoGains], figures: list[str]) -> Document:
    """The report's content: identities and wrong laws, the theorem along the runs, the gain
    conditions, feasibility, the linear analysis (``figures``: the plot file names)."""
    sc = report.scenario if report.scenario is not None else ScenarioParams.section4()
    intro = Paragraph(text=f"Scenario \"{sc.name}\", {sc.n} links; the conditions are evaluated on its actual plant. "
                           f"Identities use the gain set \"{next(iter(gain_sets))}\".")
    blocks = [intro, _stages_paragraph(report), *_identities(report), *_lyapunov(report, sc),
              *_conditions(report, sc), *_feasibility(report), *_linear(report, figures)]
    return Document(title="fjrm-cg verification report", blocks=tuple(blocks))


def verify_json(report: VerifyReport, gain_sets: dict[str, DnismcoGains], figures: list[str]) -> dict:
    """report.json: every record of the report (the Lyapunov runs summarised, not their samples)."""
    lyapunov = [{"controller": r.controller, "status": r.status, "frontier": r.frontier,
                 "tail_frontier": r.tail_frontier, "implied_tail_bound": r.implied,
                 "measured_tail_max_abs_e": r.measured_tail, "ls_residual": r.ls_residual,
                 "nonfinite_samples": r.nonfinite,
                 "at_half": {n: float(r.terms[n][int(np.argmax(r.t >= r.t[-1] / 2))]) for n in TERM_NAMES}
                 if r.status == "ok" else {}} for r in report.lyapunov]
    return jsonable({"passed": report.identities_passed and not report.uncaught_mutations and report.failure is None, "stages": report.stages,
                     "failure": report.failure, "identities": report.identities,
                     "identities_passed": report.identities_passed, "exact_identities": report.exact_identities,
                     "not_checked": report.not_checked, "exact_draw": report.exact_draw, "mutation_table": report.mutation_table,
                     "uncaught_mutations": report.uncaught_mutations,
                     "inertia_actual": report.inertia_actual, "inertia_nominal": report.inertia_nominal,
                     "conditions": report.conditions, "conditions_passed": report.conditions_passed,
                     "feasibility": report.feasibility, "conflicts": report.conflicts, "relaxed": report.relaxed,
                     "iss": report.iss, "filters": report.filters, "linear": report.linear, "figures": figures,
                     "printed_forms": report.printed_forms, "young": report.young,
                     "readings": report.readings, "lyapunov": lyapunov, "gain_sets": gain_sets,
                     "certified": report.certified.as_dict() if report.certified is not None else None})
