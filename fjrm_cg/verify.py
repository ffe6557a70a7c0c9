"""``fjrm-cg verify``: identities, gain conditions, feasibility, linear analysis -> report."""

from __future__ import annotations

from types import MappingProxyType

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from symbolic import DnismcoGains, LawMutation, ParameterError, ScenarioParams, build_dnismco, build_plant
from verification.checks import CheckResult
from verification.conditions import (CONDITIONS, ConditionResult, InertiaExtremes, evaluate_conditions,
                                     inertia_extremes)
from verification.feasibility import (FeasibilityResult, design_gains, find_conflicts, gains_from_solution,
                                      nearest_feasible)
from verification.identities import skew_symmetry_check
from verification.linear import (DISTURBANCE_FREQUENCY, FilterAnalysis, IssAnalysis, LinearisedPoint,
                                 filter_analysis, filter_transfer_functions, iss_analysis, linearised_closed_loop)
from verification.lyapunov import check_do_error, check_dV1, check_full_law, check_ideal_law
from verification.lyapunov_chain import (TERM_NAMES, check_do_energy, check_filter_errors, check_nn_update,
                                         paper_vartheta, sigma_modification_forms)

from verification.readings import ReadingSensitivity, reading_sensitivity

from .controllers import build_controller
from .lyapunov_study import LyapunovRun, assembled_check, lyapunov_runs, plot_lyapunov

from .plotting import pyplot
from .outputs import save_figure, write_json_atomic, write_text_atomic
from .progress import SILENT, Reporter, Stages
from .scenario_file import read_record_file
from .simulate import SimulationError, Simulator

__all__ = ["load_gains_toml", "MUTATIONS", "VerifyReport", "run_verify", "write_report", "run_design"]

#: The deliberately wrong laws the report (and the tests) run every identity on.
MUTATIONS = MappingProxyType({
    "K1 sign flipped in (49)": LawMutation(K1_sign=-1.0),
    "Psi dropped from (49)": LawMutation(psi_scale=0.0),
    "integral gain 1.5 k2 in (49)": LawMutation(integral_gain_scale=1.5),
    "G_NN dropped from the DO (47)": LawMutation(drop_do_gnn=True),
    "NN learning signals of (41)-(42) with the wrong sign": LawMutation(nn_drive_scale=-1.0),
    "FOF1 (33) with 2 zeta1": LawMutation(zeta1_scale=2.0),
})

#: Times along the Section 4 trajectory at which the closed loop is linearised [s].
LINEARISATION_TIMES = (0.0, 0.5, 1.0, 2.5, 5.0, 7.5, 10.0)


def load_gains_toml(path: Path | str, *, n: int = 2, gains_type: type = DnismcoGains) -> DnismcoGains:
    """A gains record (``gains_type``) from a TOML file whose top-level keys are its fields.

    Read strictly from the field declarations (:func:`~fjrm_cg.scenario_file.read_record_file`):
    per-joint fields take a list of n numbers (or one number, used for every joint); unknown
    and missing keys, wrong types and lengths are errors that name them; ranges are checked by
    the record.
    """
    return read_record_file(path, gains_type, n=n, option="--params")


@dataclass
class VerifyReport:
    """Everything ``fjrm-cg verify`` computed (records, not text)."""

    identities: list[CheckResult]
    mutation_table: dict[str, list[CheckResult]]
    inertia_actual: InertiaExtremes
    inertia_nominal: InertiaExtremes
    conditions: dict[str, list[ConditionResult]]
    feasibility: FeasibilityResult
    conflicts: dict[str, FeasibilityResult]
    relaxed: dict | None
    iss: list[IssAnalysis]
    filters: list[FilterAnalysis]
    linear: list[LinearisedPoint]
    scenario: ScenarioParams | None = None
    figures: list[str] = field(default_factory=list)
    printed_forms: list[CheckResult] = field(default_factory=list)   # steps that fail as printed (findings)
    lyapunov: list[LyapunovRun] = field(default_factory=list)        # V3 along the family's runs
    assembled: CheckResult | None = None                              # (80)-(82) over the operating region
    readings: list[ReadingSensitivity] = field(default_factory=list)  # the uncertain readings' effect

    @property
    def identities_passed(self) -> bool:
        return all(r.passed for r in self.identities)

    @property
    def conditions_passed(self) -> bool:
        return all(r.passed is not False for rows in self.conditions.values() for r in rows)


def _identities(scenario: ScenarioParams, mutation: LawMutation | None) -> list[CheckResult]:
    c = build_dnismco(scenario.nominal, scenario.gains, scenario.reference, mutation=mutation)
    return [check_dV1(scenario, c), check_ideal_law(scenario, mutation=mutation),
            check_do_error(scenario, c), check_full_law(scenario, c),
            check_nn_update(scenario, c), check_do_energy(scenario, c), *check_filter_errors(scenario, c)]


def _printed_forms(scenario: ScenarioParams) -> list[CheckResult]:
    """Steps of the paper that fail as printed, each beside the corrected form that holds."""
    c = build_dnismco(scenario.nominal, scenario.gains, scenario.reference)
    out = sigma_modification_forms()
    out.append(check_do_energy(scenario, c, printed_sign=True))
    if len(set(scenario.gains.Ko)) == 1:     # (77) needs Ko M_no = M_no Ko: show it with unequal Ko
        ko = scenario.gains.Ko[0]
        g = dataclasses.replace(scenario.gains, Ko=tuple(ko * (0.8 + 0.4 * i / max(scenario.n - 1, 1))
                                                         for i in range(scenario.n)))
        sc = dataclasses.replace(scenario, gains=g)
        r = check_do_energy(sc, build_dnismco(sc.nominal, g, sc.reference))
        out.append(dataclasses.replace(r, name=f"dV_D/dt of the observer error with unequal Ko = {g.Ko} "
                                               "((77) takes Ko tau~ for M_no Ko M_no^-1 tau~)"))
    return out


def _track(scenario: ScenarioParams, gains: DnismcoGains, cache_dir: Path | None) -> dict:
    sc = dataclasses.replace(scenario, gains=gains)
    try:
        m = Simulator(sc, build_dnismco(sc.nominal, gains, sc.reference), cache_dir=cache_dir).run().metrics
    except SimulationError as exc:
        return {"status": exc.kind, "error": str(exc)}
    return {"status": "ok", "tail_max_abs_e": list(m.tail_max_abs_e), "tail_rms_e": list(m.tail_rms_e),
            "max_abs_tau": list(m.max_abs_tau)}


def run_verify(gain_sets: dict[str, DnismcoGains], *, scenario: ScenarioParams | None = None,
               cache_dir: Path | None = None, with_relaxed: bool = True, reporter: Reporter = SILENT) -> VerifyReport:
    """Run every check on ``scenario``'s plants (default Section 4); identities, feasibility and
    the linear analysis with the first gain set, conditions for every set on the actual plant."""
    first = next(iter(gain_sets.values()))
    base = scenario if scenario is not None else ScenarioParams.section4()
    for name, g in gain_sets.items():
        if g.n != base.n:
            raise ParameterError(f"verify: gain set {name!r} has {g.n} joints, the scenario's plant {base.n}")
    scenario = dataclasses.replace(base, gains=first)
    stages = Stages(reporter, "verify stages", 4)
    stages.begin("Lyapunov identities (CasADi Lie derivatives), and on the wrong laws")
    identities = [skew_symmetry_check(build_plant(scenario.actual))] + _identities(scenario, None)
    mutation_table = {name: _identities(scenario, m) for name, m in MUTATIONS.items()}
    printed = _printed_forms(scenario)
    stages.begin("lambda(M) over all q and the gain conditions")
    inertia_actual = inertia_extremes(scenario.actual)
    conditions = {name: evaluate_conditions(g, scenario.actual, name, extremes=inertia_actual)
                  for name, g in gain_sets.items()}
    stages.begin("feasibility search (IPOPT), then one search without each condition")
    feas = nearest_feasible(scenario.actual, first, extremes=inertia_actual)
    conflicts = {} if feas.feasible else find_conflicts(scenario.actual, first, extremes=inertia_actual)
    readings = reading_sensitivity(gain_sets, scenario.actual, extremes=inertia_actual)
    stages.begin("simulation, linear analysis (python-control)")
    relaxed = None
    if with_relaxed:
        fixes = {k: r for k, r in conflicts.items() if r.feasible}
        candidate = feas if feas.feasible else (min(fixes.values(), key=lambda r: r.log_distance) if fixes else None)
        if candidate is not None and candidate.gains is not None:
            g = gains_from_solution(first, candidate.gains)
            relaxed = {"dropped": [] if feas.feasible else [k for k, r in fixes.items() if r is candidate],
                       "gains": candidate.gains, "log_distance": candidate.log_distance,
                       "tracking": _track(scenario, g, cache_dir),
                       "paper_tracking": _track(scenario, first, cache_dir)}
    k_sets = sorted({(g.k1, g.k2) for g in gain_sets.values()}, reverse=True)
    iss = [iss_analysis(k1, k2) for k1, k2 in k_sets]
    filters = filter_analysis(first.zeta1, first.zeta2, min(first.Ko))
    sim = Simulator(scenario, build_controller("dnismco", scenario), cache_dir=cache_dir)
    try:
        res = sim.run(record_xi=True)
    except SimulationError:
        res = None
    linear = []
    if res is not None:
        X = np.hstack([res.y, res.xi])
        idx = [int(np.argmin(np.abs(res.t - tk))) for tk in LINEARISATION_TIMES]
        linear = [p for p, _ in linearised_closed_loop(scenario, sim.controller, res.t[idx], X[idx])]
    # The Lyapunov study reuses this run (the same controller) instead of simulating it again.
    runs = lyapunov_runs(scenario, cache_dir=cache_dir, dnismco_run=(sim.controller, res) if res is not None else None)
    assembled = assembled_check(scenario, runs[0]) if runs and runs[0].status == "ok" else None
    stages.close()
    return VerifyReport(identities=identities, mutation_table=mutation_table, printed_forms=printed, readings=readings,
                        lyapunov=runs, assembled=assembled,
                        inertia_actual=inertia_actual, scenario=scenario,
                        inertia_nominal=inertia_extremes(scenario.nominal), conditions=conditions,
                        feasibility=feas, conflicts=conflicts, relaxed=relaxed, iss=iss, filters=filters,
                        linear=linear)


def run_design(scenario: ScenarioParams, start: DnismcoGains, *, drop: tuple[str, ...] = (),
               cache_dir: Path | None = None) -> dict:
    """The gain designer (``verify --design``): the design record, every condition's verdict for
    the designed gains, and the simulated tracking of the start and of the designed gains."""
    ext = inertia_extremes(scenario.actual)
    d = design_gains(scenario.actual, start, drop=drop, extremes=ext)
    designed = gains_from_solution(start, d.gains)
    rows = evaluate_conditions(designed, scenario.actual, "designed", extremes=ext)
    return {"design": d.as_dict(), "conditions": [dataclasses.asdict(r) for r in rows],
            "gains": dataclasses.asdict(designed),
            "tracking": {"start": _track(scenario, start, cache_dir),
                         "designed": _track(scenario, designed, cache_dir) if d.exists else
                         {"status": "not run", "error": "no gain set meets the imposed conditions"}}}


def _plots(report: VerifyReport, gains: DnismcoGains, out: Path) -> list[Path]:
    plt = pyplot()
    paths = []
    tfs = filter_transfer_functions(gains.zeta1, gains.zeta2, min(gains.Ko))
    omega = np.logspace(0, 6, 600)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    for name, tf in tfs.items():
        mag, phase, w = control.frequency_response(tf, omega)
        ax_m.semilogx(w, 20 * np.log10(np.abs(mag)), label=name)
        ax_p.semilogx(w, np.degrees(phase), label=name)
    for ax in (ax_m, ax_p):
        ax.axvline(DISTURBANCE_FREQUENCY, color="k", ls="--", lw=0.8)
        ax.grid(True, which="both", alpha=0.3)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s] (dashed: the 200 rad/s disturbance)")
    ax_m.set_title("Estimate / true signal: filters (33)-(36) and the DO (46)-(47)")
    ax_m.legend(fontsize=8)
    fig.tight_layout()
    paths.append(save_figure(fig, out / "bode_filters_do.png"))

    if report.linear:
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        for p in report.linear:
            poles = np.array(p.poles)
            ax.scatter(-poles.real, poles.imag, s=10, label=f"t = {p.t:g} s")
        ax.set_xscale("log")
        ax.set_xlabel("-Re(pole) [1/s] (log scale; all poles in the left half plane)")
        ax.set_ylabel("Im(pole) [rad/s]")
        ax.set_title("Closed loop linearised along the Section 4 trajectory")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(save_figure(fig, out / "poles.png"))

    sc = report.scenario if report.scenario is not None else ScenarioParams.section4()
    M = build_plant(sc.actual).M
    n = sc.n
    ia = report.inertia_actual
    q2 = np.linspace(-np.pi, np.pi, 721)

    def eig_along(at: tuple[float, ...]) -> np.ndarray:
        # q2 swept, the other relative angles held where the extreme was found
        return np.array([np.linalg.eigvalsh(np.asarray(M(np.array([0.0, v, *at[1:]])))) for v in q2])
    fig, ax = plt.subplots(figsize=(7.5, 4))
    if n >= 2:
        lo, hi = eig_along(ia.q_at_min), eig_along(ia.q_at_max)
        ax.plot(q2, lo[:, 0], label="lambda_min(M)")
        ax.plot(q2, hi[:, -1], label="lambda_max(M)")
    ax.axhline(ia.lambda_min, color="C0", ls=":", lw=0.8)
    ax.axhline(ia.lambda_max, color="C1", ls=":", lw=0.8)
    ax.set_xlabel("q2 [rad]" + (" (q3.. held at the angles of each extreme)" if n > 2 else ""))
    ax.set_ylabel("eigenvalue [kg m^2]")
    ax.set_title("Eigenvalues of the actual M(q); dotted: the global extremes" if n != 2 else
                 "Eigenvalues of the actual M(q) (depends on q2 only)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    paths.append(save_figure(fig, out / "inertia_eigenvalues.png"))
    return paths


def _angles(q: tuple[float, ...]) -> str:
    return ", ".join(f"q{i + 2} = {v:.4g}" for i, v in enumerate(q)) or "any q"


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if v == 0 or (abs(v) >= 1e-3 and abs(v) < 1e5):
        return f"{v:.6g}"
    return f"{v:.3e}"


def write_report(report: VerifyReport, gain_sets: dict[str, DnismcoGains], out_dir: Path | str) -> list[Path]:
    """report.md, report.json and the plots."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    first = next(iter(gain_sets.values()))
    figures = _plots(report, first, out)
    if report.lyapunov and any(r.status == "ok" for r in report.lyapunov):
        figures.append(plot_lyapunov(report.lyapunov, out / "lyapunov.png"))
    report.figures = [p.name for p in figures]
    ia = report.inertia_actual
    sc = report.scenario if report.scenario is not None else ScenarioParams.section4()
    plant_text = f"Scenario \"{sc.name}\", {sc.n} links; the conditions are evaluated on its actual plant"
    lines = ["# fjrm-cg verification report", "",
             f"{plant_text}. Identities use the gain set \"{next(iter(gain_sets))}\".", "", "## 1. Identities (CasADi Lie derivatives)", "",
             "| check | equation | method | residual | tolerance | passed |", "| --- | --- | --- | --- | --- | --- |"]
    for r in report.identities:
        lines.append(f"| {r.name} | {r.equation} | {r.method} | {r.residual:.2e} | {r.tolerance:g} | "
                     f"{'yes' if r.passed else 'NO'} |")
    lines += ["", "Estimation-error terms of the full law (derived for this report; the identity above checks them):",
              "",
              "    dA = (A) + K1 s = -(M - M_no)(ddq_d - k1 de - k2 e) - (C - C_NN)(dq_d - k1 e - k2 int e)",
              "                      - (G - G_NN) + tau_d - F - tauD_hat",
              "    dB = (B) + K2 s_m = (K2 + Jm k1)(dqmd_hat - dqmd) + Jm (ddqmd_hat - ddqmd)",
              "",
              "with (A) = Psi + M ds/dt + C s + K(e - e_m) and (B) = e_m + Jm ds_m/dt - K(e - e_m) as in (20), "
              "s_m built with the exact derivative of e_m, and dqmd, ddqmd the exact derivatives of q_md along "
              "the closed loop. Then dV2/dt = (26) + s^T dA + s_m^T dB.", "",
              "### The same checks on deliberately wrong laws (each must fail somewhere)", "",
              "| wrong law | " + " | ".join(r.name for r in report.identities[1:]) + " |",
              "| --- |" + " --- |" * (len(report.identities) - 1)]
    for name, rows in report.mutation_table.items():
        lines.append(f"| {name} | " + " | ".join(
            f"{'fails' if not r.passed else 'holds'} ({r.residual:.1e})" for r in rows) + " |")
    if report.printed_forms:
        lines += ["", "### Steps that fail as printed (findings; each beside its corrected form)", "",
                  "| step | equation | method | residual or margin | passed |", "| --- | --- | --- | --- | --- |"]
        for r in report.printed_forms:
            lines.append(f"| {r.name} | {r.equation} | {r.method} | {r.residual:.3g} | {'yes' if r.passed else 'NO'} |")
    if report.lyapunov:
        th = paper_vartheta(sc)
        lines += ["", "### The theorem's conclusion along the runs (plot `lyapunov.png`)", "",
                  "V3 (52) = V1 + the rest of V2 (55) + the filter errors (54) + V_NN (56) + V_D (57) and its "
                  "exact derivative at every recorded sample of each run; W* of (53) = the least-squares fit of "
                  "the true C and G over the DNISMCO run (worst relative residual "
                  f"{report.lyapunov[0].ls_residual:.2g}); for each vartheta the smallest N with "
                  "dV3/dt <= -vartheta V3 + N over the run (the frontier of (81)) and over its second half; the "
                  "bound on |e| that the second half's N implies, V3 <= V3(T/2) + N/vartheta and "
                  "1/2 ln(ka^2/(ka^2 - e^2)) <= V3, against the measured tail error. The paper's vartheta = "
                  f"{th:g} 1/s.", "",
                  "| controller | V3(T/2) | V_NN(T/2) | filters(T/2) | vartheta | N (whole run) | N (t >= T/2) | "
                  "implied tail bound on abs e [rad] | measured tail max abs e [rad] |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for run in report.lyapunov:
            if run.status != "ok":
                lines.append(f"| {run.controller} | {run.status} | | | | | | | |")
                continue
            k = int(np.argmax(run.t >= run.t[-1] / 2))
            for (th_, N), (_, Nt), (_, bound) in zip(run.frontier, run.tail_frontier, run.implied):
                lines.append(f"| {run.controller} | {run.terms['V3'][k]:.3e} | {run.terms['V_NN'][k]:.3e} | "
                             f"{run.terms['filters (q~, dq~, ddq~)'][k]:.3e} | {th_:g} | {_fmt(N)} | {_fmt(Nt)} | "
                             f"{', '.join(f'{b:.3g}' for b in bound)} | "
                             f"{', '.join(f'{v:.3e}' for v in run.measured_tail)} |")
        if report.assembled is not None:
            a = report.assembled
            lines += ["", f"Assembled inequality: {a.name}: {a.method}; worst margin {a.residual:.3e} "
                          f"({'holds' if a.passed else 'does NOT hold everywhere'})."]
    lines += ["", "## 2. Gain conditions", "",
              f"lambda_min(M) = {ia.lambda_min:.6g} kg m^2 (at {_angles(ia.q_at_min)}), lambda_max(M) = "
              f"{ia.lambda_max:.6g} kg m^2 (at {_angles(ia.q_at_max)}) over all q, actual plant; "
              f"method: {ia.method} ({'grid excess' if sc.n <= 2 else 'refinement gain over the grid'} "
              f"{ia.grid_check:.1e}). Nominal plant: "
              f"{report.inertia_nominal.lambda_min:.6g}, {report.inertia_nominal.lambda_max:.6g}.", "",
              "Conditions as printed; `?` marks a reading the extraction leaves uncertain. "
              "Margin = lhs - rhs (>= 0 holds, > 0 for strict conditions).", ""]
    for name, rows in report.conditions.items():
        lines += [f"### {name}", "", "| # | after | condition | lhs | rhs | margin | hardest joint | "
                  "lambda(M) used | verdict |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        copies = {}
        for r in rows:
            if r.duplicate_of is not None:
                copies.setdefault(r.duplicate_of, []).append(r)
        for r in rows:
            if r.duplicate_of is not None:
                continue        # the same inequality as an earlier row: reported once, there
            verdict = "not evaluable" if r.passed is None else ("holds" if r.passed else "VIOLATED")
            same = copies.get(r.key, [])
            key = r.key + (f" = {' = '.join(c.key for c in same)}" if same else "")
            after = ", ".join([r.after] + [c.after for c in same])
            lines.append(f"| {key}{' ?' if r.uncertain else ''} | {after} | {r.printed} | {_fmt(r.lhs)} | "
                         f"{_fmt(r.rhs)} | {_fmt(r.margin)} | {r.entry or '-'} | {', '.join(r.extremes) or '-'} | "
                         f"{verdict} |")
        lines.append("")
    unc = [c for c in CONDITIONS if c.uncertain]
    lines += ["Uncertain readings:", ""] + [f"- {c.key}: {c.uncertain}" for c in unc] + [""]
    f = report.feasibility
    if report.readings:
        lines += ["### Reading sensitivity", "",
                  "Each uncertain condition under its alternative reading (the display's, or the plain one), "
                  "against the reading as printed: the verdict for every gain set, and the feasibility of every "
                  "condition, of every condition but 71.1, and of the conditions after the same display.", "",
                  "| condition | alternative reading | why | what changes |", "| --- | --- | --- | --- |"]
        for rs in report.readings:
            lines.append(f"| {rs.key} | {rs.alternative} | {rs.why} | "
                         f"{'; '.join(rs.changes) if rs.changes else 'no verdict and no feasibility result'} |")
        lines.append("")
    lines += ["## 3. Feasibility (CasADi nlpsol with IPOPT)", "",
              "Search over uniform diagonal gains K1, K2, k1, k2, Ko, Lambda, zeta1, zeta2, Gamma_C, Gamma_G, "
              "eta_C, eta_G (in log scale, nearest to the first gain set), subject to every evaluable condition; "
              "multi-start, two stages (feasibility, then distance).", ""]
    if f.feasible:
        lines += [f"A gain set satisfying every evaluable condition exists: {f.gains} "
                  f"(log distance {f.log_distance:.3g})."]
    else:
        fixes = [k for k, r in report.conflicts.items() if r.feasible]
        lines += [f"**No gain set satisfies all conditions** (IPOPT: {f.solver_status}; smallest relative "
                  f"violation reached {f.worst_violation:.3g}).", "",
                  "Dropping one condition at a time, the rest becomes feasible only without: "
                  f"{', '.join(fixes) if fixes else 'none'}.", "",
                  "Argument: 71.1 needs c lambda_min(M) - 4 - K/2 - K1/2 >= lambda_max(M) with c = k1 - Lambda - "
                  "k1 Lambda/2 - (Lambda^2 + k2)/2 < k1 - k2/2, so K1 < 2 (k1 - k2/2) lambda_min(M) - "
                  "2 lambda_max(M) - 8 - K; 28.2 needs K1 >= (k1 - k2/2) lambda_max(M). Both together need "
                  "(k1 - k2/2)(2 lambda_min(M) - lambda_max(M)) > 2 lambda_max(M) + 8 + K > 0, with k1 - k2/2 > 0 "
                  f"by 28.1, hence 2 lambda_min(M) > lambda_max(M). Here 2 lambda_min(M) - lambda_max(M) = "
                  f"{2 * ia.lambda_min - ia.lambda_max:.4g} kg m^2 < 0: conditions 28.1, 28.2 (or 65.2) and 71.1 "
                  "cannot hold at once for this plant, whatever the gains."]
    if report.relaxed is not None:
        rl = report.relaxed
        tr, pt = rl["tracking"], rl["paper_tracking"]
        lines += ["", f"Nearest gain set found satisfying every evaluable condition"
                      f"{' except ' + ', '.join(rl['dropped']) if rl['dropped'] else ''}: "
                  + ", ".join(f"{k} = {v:.4g}" for k, v in rl["gains"].items())
                  + f" (log distance {rl['log_distance']:.3g}).", "",
                  "| gain set | status | tail max abs e [rad] | max abs tau [N m] |", "| --- | --- | --- | --- |",
                  f"| first set | {pt['status']} | {', '.join(f'{v:.3e}' for v in pt.get('tail_max_abs_e', []))} | "
                  f"{', '.join(f'{v:.3e}' for v in pt.get('max_abs_tau', []))} |",
                  f"| relaxed feasible set | {tr['status']} | "
                  f"{', '.join(f'{v:.3e}' for v in tr.get('tail_max_abs_e', [])) or tr.get('error', '').replace('|', '')} | "
                  f"{', '.join(f'{v:.3e}' for v in tr.get('max_abs_tau', []))} |"]
    lines += ["", "## 4. Linear analysis (python-control)", "", "ISS error polynomial s^2 + k1 s + k2:", "",
              "| k1 | k2 | roots | damping | natural frequency [rad/s] |", "| --- | --- | --- | --- | --- |"]
    for a in report.iss:
        lines.append(f"| {a.k1:g} | {a.k2:g} | {', '.join(f'{r.real:.4g}' for r in a.roots)} | "
                     f"{', '.join(f'{z:.3g}' for z in a.damping)} | "
                     f"{', '.join(f'{w:.4g}' for w in a.natural_frequency)} |")
    lines += ["", f"Filters and DO as estimators (plot `bode_filters_do.png`), at the {DISTURBANCE_FREQUENCY:g} rad/s "
                  "disturbance:", "", "| transfer function | -3 dB bandwidth [rad/s] | gain | phase [deg] | "
                  "relative error |1 - H| |", "| --- | --- | --- | --- | --- |"]
    for a in report.filters:
        lines.append(f"| {a.name} | {a.bandwidth:.4g} | {a.gain_at_disturbance:.4f} | {a.phase_at_disturbance:.3g} | "
                     f"{a.error_at_disturbance:.3g} |")
    lines += ["", "Closed loop linearised (CasADi Jacobian) along the Section 4 trajectory, as `control.ss` "
                  "systems (input tau_d, output e; plot `poles.png`):", "",
              "| t [s] | states | max Re(pole) | min Re(pole) | slowest |Re| | unstable |",
              "| --- | --- | --- | --- | --- | --- |"]
    for p in report.linear:
        lines.append(f"| {p.t:g} | {p.n_states} | {p.max_real:.4g} | {p.min_real:.4g} | {p.slowest:.3g} | {p.unstable} |")
    lines += ["", "Figures: " + ", ".join(report.figures), ""]
    md = write_text_atomic(out / "report.md", "\n".join(lines))

    def conv(obj):
        if dataclasses.is_dataclass(obj):
            return conv(obj.as_dict() if hasattr(obj, "as_dict") else dataclasses.asdict(obj))
        if isinstance(obj, dict):
            return {k: conv(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            return [conv(v) for v in obj]
        if isinstance(obj, complex):
            return [obj.real, obj.imag]
        if isinstance(obj, float) and not math.isfinite(obj):
            return str(obj)
        return obj

    data = conv({"passed": report.identities_passed, "identities": report.identities, "identities_passed": report.identities_passed,
                 "mutation_table": report.mutation_table, "inertia_actual": report.inertia_actual,
                 "inertia_nominal": report.inertia_nominal, "conditions": report.conditions,
                 "conditions_passed": report.conditions_passed, "feasibility": report.feasibility,
                 "conflicts": report.conflicts, "relaxed": report.relaxed, "iss": report.iss,
                 "filters": report.filters, "linear": report.linear, "figures": report.figures,
                 "printed_forms": report.printed_forms, "assembled": report.assembled,
                 "readings": [r.as_dict() for r in report.readings],
                 "lyapunov": [{"controller": r.controller, "status": r.status, "frontier": r.frontier,
                               "tail_frontier": r.tail_frontier, "implied_tail_bound": r.implied,
                               "measured_tail_max_abs_e": r.measured_tail, "ls_residual": r.ls_residual,
                               "nonfinite_samples": r.nonfinite,
                               "at_half": {n: float(r.terms[n][int(np.argmax(r.t >= r.t[-1] / 2))])
                                           for n in TERM_NAMES} if r.status == "ok" else {}}
                              for r in report.lyapunov],
                 "gain_sets": {k: dataclasses.asdict(v) for k, v in gain_sets.items()}})
    js = write_json_atomic(out / "report.json", data)
    return [md, js, *figures]



