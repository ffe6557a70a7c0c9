"""``fjrm-cg verify``: identities, gain conditions, feasibility, linear analysis -> report."""

from __future__ import annotations

import dataclasses
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Callable

import numpy as np

from symbolic import (ArmParams, DnismcoGains, LawMutation, ParameterError, PlantParams, PsiClip, PsiDeadband, PsiGuard, ScenarioParams, build_dnismco,
                      build_plant)
from verification.certify import CERTIFY_BOX_BUDGET, CERTIFY_TIME_CAP, CertifiedStudy, certify_study
from verification.checks import CheckResult, is_not_checked
from verification.conditions import (ConditionResult, InertiaExtremes, check_conditions_finite, evaluate_conditions,
                                     inertia_extremes)
from verification.feasibility import (DesignResult, FeasibilityResult, design_gains, find_conflicts,
                                      gains_from_solution, nearest_feasible)
from verification.exact import EXACT_POINTS, ExactDraw
from verification.identities import skew_symmetry_check
from verification.interval import FlintMissing, require_flint
from verification.linear import (FilterAnalysis, IssAnalysis, LinearisedPoint, filter_analysis, iss_analysis,
                                 linearised_closed_loop)
from verification.lyapunov import check_do_error, check_dV1, check_full_law, check_ideal_law
from verification.lyapunov_chain import check_do_energy, check_filter_errors, check_nn_update, sigma_modification_forms
from verification.lyapunov_steps import chain_step_checks, check_do_steps, guarded
from verification.readings import ReadingSensitivity, reading_sensitivity
from verification.young import young_checks

from ..controllers import build_controller
from .lyapunov_study import LyapunovRun, lyapunov_runs
from ..run.progress import SILENT, Reporter, Stages
from ..io.scenario_file import read_record_file
from ..run.simulate import SimulationError, Simulator

__all__ = ["load_gains_toml", "MUTATIONS", "STAGES", "STAGE_NAMES", "VerifyStage", "StageFailure", "VerifyReport",
           "Tracking", "RelaxedSet", "DesignReport", "run_verify", "run_design"]

#: The deliberately wrong laws the report (and the tests) run every identity on.
MUTATIONS = MappingProxyType({
    "K1 sign flipped in (49)": LawMutation(K1_sign=-1.0),
    "Psi dropped from (49)": LawMutation(psi_scale=0.0),
    "integral gain 1.5 k2 in (49)": LawMutation(integral_gain_scale=1.5),
    "G_NN dropped from the DO (47)": LawMutation(drop_do_gnn=True),
    "NN learning signals of (41)-(42) with the wrong sign": LawMutation(nn_drive_scale=-1.0),
    "FOF1 (33) with 2 zeta1": LawMutation(zeta1_scale=2.0),
    "C_NN transposed in (49) and the DO (45)": LawMutation(transpose_C_NN=True),
    "NN learning signals of (41)-(42) at half strength": LawMutation(nn_drive_scale=0.5),
    "FOF1 (33) with zeta1 1% too large": LawMutation(zeta1_scale=1.01),
    "C_NN transposed in (49) only": LawMutation(transpose_C_NN_law=True),
    "C_NN's learning signal (41) assembled transposed": LawMutation(transpose_C_drive=True),
    "tau^_D without M_no in (48)": LawMutation(drop_do_M_no=True),
    "Psi (21) guarded above 0.95 ka": LawMutation(psi_form=PsiGuard(0.95)),
    "Psi (21) clipped at its 0.95 ka value": LawMutation(psi_form=PsiClip(0.95)),
    "Psi (21) with a deadband of 0.01 ka": LawMutation(psi_form=PsiDeadband(0.01)),
})

#: Times along the Section 4 trajectory at which the closed loop is linearised [s].
LINEARISATION_TIMES = (0.0, 0.5, 1.0, 2.5, 5.0, 7.5, 10.0)


def load_gains_toml(path: Path | str, *, n: int = 2, gains_type: type = DnismcoGains) -> DnismcoGains:
    """A gains record (``gains_type``) from a TOML file whose top-level keys are its fields.

    Read strictly from the field declarations (:func:`~fjrm_cg.io.scenario_file.read_record_file`):
    per-joint fields take a list of n numbers (or one number, used for every joint); unknown
    and missing keys, wrong types and lengths are errors that name them; ranges are checked by
    the record.
    """
    return read_record_file(path, gains_type, n=n, option="--params")


@dataclass(frozen=True, kw_only=True)
class StageFailure:
    """A stage of ``verify`` that did not finish: which, the kind of error and its message."""

    stage: str
    kind: str
    message: str


@dataclass(frozen=True, kw_only=True)
class VerifyReport:
    """Everything ``fjrm-cg verify`` computed (records, not text); the fields of a stage not
    run (``--only``) or not reached (``failure``) are empty."""

    scenario: ScenarioParams
    stages: tuple[str, ...]                                           # the stages finished, in order
    failure: StageFailure | None = None                               # the stage that failed, if one did
    identities: list[CheckResult] = field(default_factory=list)
    exact_identities: list[CheckResult] = field(default_factory=list)   # the identities in fmpq (python-flint)
    not_checked: dict[str, str] = field(default_factory=dict)         # a check not run on this scenario: why
    exact_draw: ExactDraw | None = None                               # the exact records' seed and points
    mutation_table: dict[str, list[CheckResult]] = field(default_factory=dict)
    printed_forms: list[CheckResult] = field(default_factory=list)   # steps that fail as printed (findings)
    inertia_actual: InertiaExtremes | None = None
    inertia_nominal: InertiaExtremes | None = None
    conditions: dict[str, list[ConditionResult]] = field(default_factory=dict)
    feasibility: FeasibilityResult | None = None
    conflicts: dict[str, FeasibilityResult] = field(default_factory=dict)
    readings: list[ReadingSensitivity] = field(default_factory=list)  # the uncertain readings' effect
    relaxed: "RelaxedSet | None" = None
    iss: list[IssAnalysis] = field(default_factory=list)
    filters: list[FilterAnalysis] = field(default_factory=list)
    linear: list[LinearisedPoint] = field(default_factory=list)
    lyapunov: list[LyapunovRun] = field(default_factory=list)        # V3 along the family's runs
    certified: CertifiedStudy | None = None                           # --certify: proven lambda(M) and margins
    young: list[CheckResult] = field(default_factory=list)           # Young's steps and the conditions' coefficients

    @property
    def identities_passed(self) -> bool:
        """Every identity holds, sampled and exact (True when the identities stage was not run;
        an exact record refused as not algebraic passes: its sampled record stands)."""
        return all(r.passed for r in self.identities) and all(r.passed for r in self.exact_identities)

    @property
    def uncaught_mutations(self) -> tuple[str, ...]:
        """The wrong laws of the mutation table that pass every identity that ran on them (each
        must fail one: ``verify`` exits 1 otherwise)."""
        return tuple(name for name, rows in self.mutation_table.items()
                     if all(r.passed for r in rows if not is_not_checked(r)))

    @property
    def conditions_passed(self) -> bool:
        return all(r.passed is not False for rows in self.conditions.values() for r in rows)


#: The identities before the chain's steps, each with its equations (a "not checked" record
#: names them when it cannot run); the ideal law's check takes the mutation, the others the controller.
_IDENTITIES = ((check_dV1, "(17)"), (check_ideal_law, "(26)"), (check_do_error, "(45)-(48)"), (check_full_law, "(62)-(64)"),
               (check_nn_update, "(67)"), (check_do_energy, "(74)-(78)"), (check_filter_errors, "(59)-(61)"))


def _identities(scenario: ScenarioParams, mutation: LawMutation | None) -> list[CheckResult]:
    """Every sampled identity on DNISMCO (or the wrong law ``mutation``), for any number of
    joints: the identities of :mod:`verification.lyapunov` and the chain's steps."""
    c = build_dnismco(scenario.nominal, scenario.gains, scenario.reference, mutation=mutation)
    out: list[CheckResult] = []
    for check, eq in _IDENTITIES:
        args = (scenario,) if check is check_ideal_law else (scenario, c)
        kwargs = {"mutation": mutation} if check is check_ideal_law else {}
        out += guarded(check, f"the identity {eq}", eq, *args, **kwargs)
    return out + chain_step_checks(scenario, c)


#: The exact (fmpq) identity records are evaluated for up to this many links: for n = 2 the ideal
#: law's graph (8 points) takes about 4 s of the stage's 35 s; a larger graph's exact replay has
#: not been timed.
EXACT_MAX_LINKS = 2


def _exact_identities(scenario: ScenarioParams, draw: ExactDraw) -> list[CheckResult]:
    """The identities of :func:`_identities` on DNISMCO (and skew symmetry) in exact rational
    arithmetic (verification/exact.py) at the points of ``draw``: a randomized identity test
    (and a symbolic proof where the residual is small enough), or a record saying why the graph
    is not algebraic (the sampled record stands)."""
    c = build_dnismco(scenario.nominal, scenario.gains, scenario.reference)
    steps = chain_step_checks(scenario, c, exact=draw)
    return [skew_symmetry_check(build_plant(scenario.actual), exact=draw), check_dV1(scenario, c, exact=draw),
            check_ideal_law(scenario, exact=draw), check_do_error(scenario, c, exact=draw),
            check_full_law(scenario, c, exact=draw), check_nn_update(scenario, c, exact=draw),
            check_do_energy(scenario, c, exact=draw), *check_filter_errors(scenario, c, exact=draw), *steps]


def _printed_forms(scenario: ScenarioParams) -> list[CheckResult]:
    """Steps of the paper that fail as printed, each beside the corrected form that holds."""
    c = build_dnismco(scenario.nominal, scenario.gains, scenario.reference)
    out = sigma_modification_forms()
    out.append(check_do_energy(scenario, c, printed_sign=True))
    out += check_do_steps(scenario, c, printed_sign=True)
    if len(set(scenario.gains.Ko)) == 1:     # (77) needs Ko M_no = M_no Ko: show it with unequal Ko
        ko = scenario.gains.Ko[0]
        g = dataclasses.replace(scenario.gains, Ko=tuple(ko * (0.8 + 0.4 * i / max(scenario.n - 1, 1))
                                                         for i in range(scenario.n)))
        sc = dataclasses.replace(scenario, gains=g)
        r = check_do_energy(sc, build_dnismco(sc.nominal, g, sc.reference))
        out.append(dataclasses.replace(r, name=f"dV_D/dt of the observer error with unequal Ko = {g.Ko} "
                                               "((77) takes Ko tau~ for M_no Ko M_no^-1 tau~)"))
    return out


@dataclass(frozen=True, kw_only=True)
class Tracking:
    """A gain set simulated on the scenario: ``status`` ``ok``, a failure kind (``divergence``,
    ``constraint``) or ``not run``; the tail and torque metrics per joint when ok."""

    status: str
    error: str = ""
    tail_max_abs_e: tuple[float, ...] = ()
    tail_rms_e: tuple[float, ...] = ()
    max_abs_tau: tuple[float, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True, kw_only=True)
class DesignReport:
    """``verify --design``: the designer's outcome, every condition's verdict for the designed
    gains, and the tracking of the start and of the designed gains."""

    design: DesignResult
    conditions: tuple[ConditionResult, ...]
    gains: DnismcoGains
    start: Tracking
    designed: Tracking

    @property
    def passed(self) -> bool:
        """The imposed conditions hold and the designed gains track (no divergence, constraint held)."""
        return self.design.exists and self.designed.ok

    def as_dict(self) -> dict:
        return {"design": self.design.as_dict(), "conditions": self.conditions, "gains": self.gains,
                "tracking": {"start": self.start, "designed": self.designed}, "passed": self.passed}


@dataclass(frozen=True, kw_only=True)
class RelaxedSet:
    """The nearest gain set meeting every evaluable condition (but ``dropped``), its log
    distance to the first set, and both simulated on the scenario."""

    dropped: tuple[str, ...]
    gains: dict[str, float]
    log_distance: float
    tracking: Tracking
    paper_tracking: Tracking


def _track(scenario: ScenarioParams, gains: DnismcoGains, cache_dir: Path | None) -> Tracking:
    sc = dataclasses.replace(scenario, gains=gains)
    try:
        # the scenario's controller as every command builds it: its torque limits and anti-windup
        # in (issue 30 item 6: the design's tracking ran without them)
        m = Simulator(sc, build_controller("dnismco", sc), cache_dir=cache_dir).run().metrics
    except SimulationError as exc:
        return Tracking(status=exc.kind, error=str(exc))
    return Tracking(status="ok", tail_max_abs_e=tuple(m.tail_max_abs_e), tail_rms_e=tuple(m.tail_rms_e),
                    max_abs_tau=tuple(m.max_abs_tau))


@dataclass(frozen=True, kw_only=True)
class _Work:
    """What every stage of ``verify`` reads: the scenario (with the first gain set), the gain
    sets, the cache, whether to simulate the relaxed set."""

    scenario: ScenarioParams
    gain_sets: dict[str, DnismcoGains]
    cache_dir: Path | None
    with_relaxed: bool
    certify: bool = False
    certify_time_cap: float | None = CERTIFY_TIME_CAP
    certify_boxes: int = CERTIFY_BOX_BUDGET
    exact_draw: ExactDraw = ExactDraw()

    @property
    def first(self) -> DnismcoGains:
        return next(iter(self.gain_sets.values()))


def _stage_identities(w: _Work, done: dict) -> dict:
    sc = w.scenario
    try:
        require_flint()
    except FlintMissing as exc:
        exact: dict = {"not_checked": {EXACT_KEY: str(exc)}}
    else:
        exact = ({"exact_identities": _exact_identities(sc, w.exact_draw), "exact_draw": w.exact_draw} if sc.n <= EXACT_MAX_LINKS and not isinstance(sc.actual, ArmParams) else
                 {"not_checked": {EXACT_KEY: f"evaluated for planar chains of n <= {EXACT_MAX_LINKS} links (this "
                                             f"scenario: n = {sc.n}{', a URDF arm' if isinstance(sc.actual, ArmParams) else ''}); "
                                             "the sampled records stand"}})
    return {**exact, "identities": [skew_symmetry_check(build_plant(sc.actual))] + _identities(sc, None),
            "mutation_table": {name: _identities(sc, m) for name, m in MUTATIONS.items()},
            "printed_forms": _printed_forms(sc)}


#: --exact-points at most: each point is a full exact replay of every identity.
MAX_EXACT_POINTS = 16

#: The keys of :attr:`VerifyReport.not_checked`.
EXACT_KEY = "exact identities (python-flint)"



def _stage_conditions(w: _Work, done: dict) -> dict:
    ia = inertia_extremes(w.scenario.actual)
    out = {"inertia_actual": ia, "inertia_nominal": inertia_extremes(w.scenario.nominal),
           "conditions": {name: evaluate_conditions(g, w.scenario.actual, name, extremes=ia)
                          for name, g in w.gain_sets.items()}}
    # any n, URDF arms included: (71) is proven for every PSD M, so no search over q is needed
    out["young"] = young_checks(w.scenario, extremes=ia)
    if w.certify:
        out["certified"] = certify_study(w.gain_sets, w.scenario.actual, time_cap=w.certify_time_cap,
                                          max_boxes=w.certify_boxes)
    return out


def _stage_feasibility(w: _Work, done: dict) -> dict:
    ia = done["inertia_actual"]
    feas = nearest_feasible(w.scenario.actual, w.first, extremes=ia)
    conflicts = {} if feas.feasible else find_conflicts(w.scenario.actual, w.first, extremes=ia)
    return {"feasibility": feas, "conflicts": conflicts,
            "readings": reading_sensitivity(w.gain_sets, w.scenario.actual, extremes=ia)}


def _stage_analysis(w: _Work, done: dict) -> dict:
    sc, first = w.scenario, w.first
    relaxed = None
    feas, conflicts = done.get("feasibility"), done.get("conflicts", {})
    if w.with_relaxed and feas is not None:
        fixes = {k: r for k, r in conflicts.items() if r.feasible}
        candidate = feas if feas.feasible else (min(fixes.values(), key=lambda r: r.log_distance) if fixes else None)
        if candidate is not None and candidate.gains is not None:
            g = gains_from_solution(first, candidate.gains)
            relaxed = RelaxedSet(dropped=() if feas.feasible else tuple(k for k, r in fixes.items() if r is candidate),
                                 gains=candidate.gains, log_distance=candidate.log_distance,
                                 tracking=_track(sc, g, w.cache_dir), paper_tracking=_track(sc, first, w.cache_dir))
    k_sets = sorted({(g.k1, g.k2) for g in w.gain_sets.values()}, reverse=True)
    sim = Simulator(sc, build_controller("dnismco", sc), cache_dir=w.cache_dir)
    res = sim.run(record_xi=True)       # a divergence here ends the stage: the report says so
    X = np.hstack([res.y, res.xi])
    idx = [int(np.argmin(np.abs(res.t - tk))) for tk in LINEARISATION_TIMES]
    # The Lyapunov study reuses this run (the same controller) instead of simulating it again.
    runs = lyapunov_runs(sc, cache_dir=w.cache_dir, dnismco_run=(sim.controller, res))
    return {"relaxed": relaxed, "iss": [iss_analysis(k1, k2) for k1, k2 in k_sets],
            "filters": filter_analysis(first.zeta1, first.zeta2, min(first.Ko)),
            "linear": [p for p, _ in linearised_closed_loop(sc, sim.controller, res.t[idx], X[idx])],
            "lyapunov": runs}


@dataclass(frozen=True, kw_only=True)
class VerifyStage:
    """One stage of ``fjrm-cg verify``: its name (``--only``), what it does, what it needs."""

    name: str
    text: str
    run: Callable[[_Work, dict], dict]
    needs: tuple[str, ...] = ()


#: The stages of ``verify``, in order (docs/verification.md).
STAGES = (
    VerifyStage(name="identities", text="Lyapunov identities (CasADi Lie derivatives), and on the wrong laws",
                run=_stage_identities),
    VerifyStage(name="conditions", text="lambda(M) (exact for n <= 2, searched otherwise; certified with --certify) and the gain conditions", run=_stage_conditions),
    VerifyStage(name="feasibility", text="feasibility search (IPOPT), then one search without each condition",
                run=_stage_feasibility, needs=("conditions",)),
    VerifyStage(name="analysis", text="simulation, linear analysis (python-control), V3 along the runs",
                run=_stage_analysis),
)
STAGE_NAMES = tuple(st.name for st in STAGES)


def run_verify(gain_sets: dict[str, DnismcoGains], *, scenario: ScenarioParams | None = None,
               cache_dir: Path | None = None, with_relaxed: bool = True, reporter: Reporter = SILENT,
               only: tuple[str, ...] = STAGE_NAMES, certify: bool = False,
               certify_time_cap: float | None = CERTIFY_TIME_CAP, certify_boxes: int = CERTIFY_BOX_BUDGET,
               exact_seed: int | None = None, exact_points: int = EXACT_POINTS) -> VerifyReport:
    """Run the stages ``only`` names (default all, :data:`STAGES`) on ``scenario``'s plants
    (default Section 4): identities, feasibility and the analysis with the first gain set,
    conditions for every set on the actual plant.  A stage that fails (a run that diverges,
    a solver error) ends the study: the report holds every stage finished before it and says
    which failed and why.  ``certify`` adds the certified lambda(M) intervals and margins
    (python-flint; each box search within ``certify_boxes`` boxes and, if given,
    ``certify_time_cap`` seconds) to the conditions stage."""
    if certify_time_cap is not None and not certify_time_cap > 0:
        raise ParameterError(f"--certify-time {certify_time_cap!r}: must be > 0 seconds")
    if not (isinstance(certify_boxes, int) and certify_boxes >= 1):
        raise ParameterError(f"--certify-boxes {certify_boxes!r}: must be an integer >= 1")
    if exact_seed is not None and not (isinstance(exact_seed, int) and 0 <= exact_seed < 2 ** 63):
        raise ParameterError(f"--seed {exact_seed!r}: must be an integer in [0, 2^63)")
    if not (isinstance(exact_points, int) and 1 <= exact_points <= MAX_EXACT_POINTS):
        raise ParameterError(f"--exact-points {exact_points!r}: must be an integer in [1, {MAX_EXACT_POINTS}]")
    # a fresh seed per run (issue 33: the randomized test's points must not be known in advance);
    # it is recorded in report.json and --seed replays it
    draw = ExactDraw(seed=secrets.randbits(63) if exact_seed is None else exact_seed, points=exact_points)
    unknown = [s for s in only if s not in STAGE_NAMES]
    if unknown:
        raise ParameterError(f"--only {', '.join(unknown)}: not a stage; allowed: {', '.join(STAGE_NAMES)}")
    base = scenario if scenario is not None else ScenarioParams.section4()
    for name, g in gain_sets.items():
        if g.n != base.n:
            raise ParameterError(f"verify: gain set {name!r} has {g.n} joints, the scenario's plant {base.n}")
        check_conditions_finite(g, base.actual, name)      # before any stage: gains that overflow a condition
    work = _Work(scenario=dataclasses.replace(base, gains=next(iter(gain_sets.values()))), gain_sets=gain_sets,
                 cache_dir=cache_dir, with_relaxed=with_relaxed, certify=certify, certify_time_cap=certify_time_cap,
                 certify_boxes=certify_boxes, exact_draw=draw)
    chosen = [st for st in STAGES if st.name in only or any(st.name in o.needs for o in STAGES if o.name in only)]
    progress = Stages(reporter, "verify stages", len(chosen))
    done: dict = {}
    finished: list[str] = []
    failure = None
    for st in chosen:
        progress.begin(st.text)
        try:
            done.update(st.run(work, done))
        except RuntimeError as exc:      # SimulationError, a CasADi solver error: the stage is recorded as failed
            failure = StageFailure(stage=st.name, kind=getattr(exc, "kind", type(exc).__name__),
                                   message=str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
            break
        finished.append(st.name)
    progress.close()
    return VerifyReport(scenario=work.scenario, stages=tuple(finished), failure=failure, **done)


def run_design(scenario: ScenarioParams, start: DnismcoGains, *, drop: tuple[str, ...] = (),
               cache_dir: Path | None = None) -> DesignReport:
    """The gain designer (``verify --design``): the design record, every condition's verdict for
    the designed gains, and the simulated tracking of the start and of the designed gains."""
    ext = inertia_extremes(scenario.actual)
    d = design_gains(scenario.actual, start, drop=drop, extremes=ext)
    designed = gains_from_solution(start, d.gains)
    rows = evaluate_conditions(designed, scenario.actual, "designed", extremes=ext)
    return DesignReport(design=d, conditions=tuple(rows), gains=designed, start=_track(scenario, start, cache_dir),
                        designed=_track(scenario, designed, cache_dir) if d.exists else
                        Tracking(status="not run", error="no gain set meets the imposed conditions"))
