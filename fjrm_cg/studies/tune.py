"""``fjrm-cg tune``: a controller's gains chosen by simulation for the user's plant (docs/robot.md
"Tuning"): DNISMCO's, or a real-arm baseline's (:data:`TUNE_SPACES`, ``tune --controller``).

The tuner minimises the tail error over the scenario's actual plant and a few uncertain ones
(the sweep's sampler, :func:`~fjrm_cg.studies.sweep.sample_scenarios`), subject to the output
constraint |e_i| < ka_i held, no divergence and no torque at its limit in the tail, the
torque saturated at the actuators' limits in every run (:mod:`symbolic.actuators`):

- the search is Nelder-Mead (scipy, derivative-free) over the logarithms of a few gain
  factors (:data:`TUNED`), from a start scaled to the plant (:func:`start_gains`);
- every candidate runs in the compiled simulator with the gains as a runtime input
  (:meth:`~fjrm_cg.run.simulate.Simulator.with_gains`): one library, no compilation per candidate;
  the plants of a candidate run in parallel, one simulator per worker process.

The objective of one run is the mean over the joints of log10(tail max |e_i| / ka_i), plus the
torque's cost (issue 30 item 3): :data:`USE_WEIGHT` times the mean fraction of the run a joint's
torque spends at its limit, and the chatter, the mean over the joints of
log10(1 + c_i / :data:`CHATTER_REF`) with c_i the tail total variation of tau_i per second over
the joint's limit (its peak |tau_i| without one) [1/s].  A run that breaks the constraint or
diverges at t_f scores :data:`FAILED` + (T - t_f)/T (an earlier failure is worse), one with the
torque at its limit in the tail :data:`TAIL_SATURATED` plus the fraction of the tail spent there;
a candidate scores its worst plant and sensor variant.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Callable

import numpy as np

from symbolic import DnismcoGains, MotorPdGains, ParameterError, ScenarioParams, StateFeedbackGains
from symbolic.declare import declarations
from symbolic.state_feedback import mass_diagonal, resonances

from ..controllers import build_controller
from ..errors import SimulationError
from ..run.pool import study_pool
from ..run.progress import SILENT, Reporter
from ..run.sampled import SampledDataSimulator, controller_params
from ..run.sensors import SensorModel
from ..run.simulate import Simulator
from .sweep import sample_scenarios

__all__ = ["TunedGain", "TUNED", "TuneSettings", "PlantScore", "TuneResult", "start_gains", "tune", "tuned_run",
           "FAILED", "TAIL_SATURATED", "USE_WEIGHT", "CHATTER_REF", "ContinuousScoring", "SampledScoring", "Search",
           "SEARCHES", "TuneSpace", "TUNE_SPACES", "tune_space", "Objective", "OBJECTIVES"]

#: Score of a run that broke the constraint or diverged (above any tail error's score: a
#: tail max |e| of ka itself scores 0).
FAILED = 10.0
#: Score of a run whose torque sat at its limit in the tail (a controller that lives at the limit).
TAIL_SATURATED = 5.0
#: Score per unit of the mean fraction of the run spent at the torque limit: a whole run at the
#: limit costs as much as a tenfold tail error.
USE_WEIGHT = 1.0
#: Tail torque variation per second, over the limit, that doubles the chatter's cost (10 full
#: swings of the limit per second: a smooth torque at 1 Hz has 4 amplitudes a second and costs
#: log10(1.4) = 0.15 at most; a bang-bang between the limits at 1 kHz costs log10(201) = 2.3).
CHATTER_REF = 10.0   # [1/s]
#: Factors of the start each tuned gain may take, at most and at least (the search box).
SPAN = 100.0

#: "The scoring's own sensors" as a simulator's argument (a string: it crosses to the workers
#: pickled, which an object() sentinel would not survive).
OWN_SENSORS = "own"


@dataclass(frozen=True)
class TunedGain:
    """One tuned quantity: the gain record's fields it scales together (a per-joint field by one
    factor for every joint, so the start's joint ratios stay)."""

    name: str
    fields: tuple[str, ...]


#: What the tuner varies of DNISMCO's gains, in the order of its search vector.
TUNED = (TunedGain("K1", ("K1",)), TunedGain("K2", ("K2",)), TunedGain("k1", ("k1",)), TunedGain("k2", ("k2",)),
         TunedGain("Lambda", ("Lambda",)), TunedGain("Ko", ("Ko",)), TunedGain("zeta", ("zeta1", "zeta2")),
         TunedGain("gamma", ("gamma_C", "gamma_G")))


def start_gains(scenario: ScenarioParams) -> DnismcoGains:
    """The tuner's start, scaled to the plant (docs/robot.md "Tuning"): K1_i = 50 M_ii(q(0)) and
    K2_i = 500 Jm_i (Section 4's ratios: its K1 = K2 = 500 on M_ii = 10.4, 6.0 and Jm = 1),
    gamma_C = gamma_G = 10 mean M_ii, zeta1 = zeta2 = 0.1 / max Omega_i, a tenth of the fastest
    joint's two-mass period (Omega_i = sqrt(K_i (1/Jm_i + 1/M_ii)), the resonance the filters
    must not lag at: the xArm7's joint 7, M_77 = 1.4e-4 kg m^2, rings at 3.8e3 rad/s, 19 times its
    motor-side sqrt(K/Jm), and filters set by the latter made that mode unstable), but at least
    dt/2 (RK4's stability bound for the filter's pole is 2.78/dt), the rest (k1, k2, Lambda, Ko,
    eta, RBF) the scenario's."""
    m = mass_diagonal(scenario.nominal, scenario.initial.q)
    nom = scenario.nominal
    omega = np.array(resonances(nom, scenario.initial.q))
    zeta = float(max(0.1 / omega.max(), scenario.dt / 2))
    return dataclasses.replace(scenario.gains, K1=tuple(50.0 * m), K2=tuple(500.0 * np.array(nom.motor_inertias)),
                               gamma_C=float(10 * m.mean()), gamma_G=float(10 * m.mean()), zeta1=zeta, zeta2=zeta)


def _box(z: np.ndarray) -> np.ndarray:
    """The search vector ``z`` clipped to the box: each factor within :data:`SPAN` of the start."""
    return np.clip(z, -math.log(SPAN), math.log(SPAN))


def _with_integral(gains, rate: float):
    """A real-arm baseline's ``gains`` with its integral rate wi a tenth of its loop's ``rate``
    [rad/s] where it is 0 (a factor cannot move a 0)."""
    return gains if gains.wi > 0 else dataclasses.replace(gains, wi=rate / 10)


def motor_pd_start(scenario: ScenarioParams) -> MotorPdGains:
    """The motor PD's start: the scenario's ``[motor_pd]``, wi from its wn where it is 0."""
    return _with_integral(scenario.motor_pd, scenario.motor_pd.wn)


def fsf_start(scenario: ScenarioParams) -> StateFeedbackGains:
    """The state feedback's start: the scenario's ``[fsf]``, wi from the slowest joint's wn at
    q(0) where it is 0."""
    g = scenario.fsf
    return _with_integral(g, g.wn_ratio * min(resonances(scenario.nominal, scenario.initial.q)))


@dataclass(frozen=True)
class TuneSpace:
    """What ``tune`` varies for one controller: the scenario section of its gains, the quantities
    of its search vector and the start, scaled to the plant (a registry object:
    :data:`TUNE_SPACES`)."""

    controller: str
    section: str
    quantities: tuple[TunedGain, ...]
    start: Callable[[ScenarioParams], object]
    #: Whether the paper's gain conditions are about these gains (DNISMCO's only).
    paper_conditions: bool = False


#: The tunable controllers by name (``tune --controller``): DNISMCO and the real-arm baselines
#: (issue 30 item 4); the paper's baselines keep their papers' gains.
TUNE_SPACES = MappingProxyType({s.controller: s for s in (
    TuneSpace("dnismco", "gains", TUNED, start_gains, paper_conditions=True),
    TuneSpace("motor_pd", "motor_pd", (TunedGain("wn", ("wn",)), TunedGain("zeta", ("zeta",)),
                                       TunedGain("wi", ("wi",))), motor_pd_start),
    TuneSpace("fsf", "fsf", (TunedGain("wn_ratio", ("wn_ratio",)), TunedGain("zeta", ("zeta",)),
                             TunedGain("wi", ("wi",))),
              fsf_start),
)})


def tune_space(controller: str, owner: str = "tune: --controller") -> TuneSpace:
    """The :class:`TuneSpace` of ``controller``; ParameterError naming ``owner`` (where the name
    came from) and the tunable ones otherwise."""
    try:
        return TUNE_SPACES[controller]
    except KeyError:
        raise ParameterError(f"{owner} = {controller!r}: tune chooses the gains of {', '.join(TUNE_SPACES)} "
                             "(the paper's baselines keep their papers' gains)") from None


def _with_gains(scenario: ScenarioParams, gains) -> ScenarioParams:
    """``scenario`` with ``gains`` in the section of their record type."""
    return dataclasses.replace(scenario, **{ScenarioParams.section_of(type(gains)): gains})


def _gains_at(start, z: np.ndarray, quantities: tuple[TunedGain, ...] = TUNED):
    """``start`` with each quantity multiplied by exp(z_k), z clipped to the box."""
    z = _box(z)
    changes = {}
    for g, zk in zip(quantities, z):
        f = math.exp(float(zk))
        for name in g.fields:
            v = getattr(start, name)
            changes[name] = tuple(x * f for x in v) if isinstance(v, tuple) else v * f
    return dataclasses.replace(start, **changes)


def _param_vector(defaults: np.ndarray, blocks, gains) -> np.ndarray:
    """The controller's parameter vector with ``gains``'s runtime fields in their blocks."""
    p = np.array(defaults, dtype=float)
    for name, decl in declarations(gains):
        if decl.runtime:
            p[blocks.slice(name)] = decl.kind.entries(getattr(gains, name))
    return p


class _Exhausted(Exception):
    """The search's budget of objective calls is spent."""


class _Budget:
    """``objective`` counted: at most ``budget`` calls (then :class:`_Exhausted`), the best
    point kept, so that every search gets exactly its budget (scipy's maxfev and cma's
    maxfevals are checked between iterations and overshoot by up to a population)."""

    def __init__(self, objective: Callable[[np.ndarray], float], budget: int) -> None:
        self.objective, self.budget, self.calls = objective, budget, 0
        self.best: tuple[float, np.ndarray] | None = None

    def __call__(self, z: np.ndarray) -> float:
        if self.calls >= self.budget:
            raise _Exhausted
        self.calls += 1
        value = self.objective(np.asarray(z, dtype=float))
        if self.best is None or value < self.best[0]:
            self.best = (value, np.array(z, dtype=float))
        return value


class Search:
    """How the tuner searches the box of log-factors z (each within ln SPAN of the start): a
    registry object (:data:`SEARCHES`, ``tune --search``)."""

    name = "search"
    doc = ""

    def minimize(self, objective: Callable[[np.ndarray], float], dim: int, budget: int, seed: int) -> np.ndarray:
        """The best z of exactly ``budget`` calls of ``objective`` (or fewer, if the search
        converges first), (dim,)."""
        counted = _Budget(objective, budget)
        try:
            self._search(counted, dim, seed)
        except _Exhausted:
            pass
        return counted.best[1] if counted.best is not None else np.zeros(dim)

    def _search(self, objective: Callable[[np.ndarray], float], dim: int, seed: int) -> None:
        raise NotImplementedError


class NelderMead(Search):
    """scipy's Nelder-Mead from z = 0, a first simplex of factors 3 along each axis (the gains'
    scales are unknown to a factor of ten or so, not to a percent)."""

    name = "nelder-mead"
    doc = "scipy's Nelder-Mead simplex from the start, first steps of a factor 3"

    def _search(self, objective, dim, seed):
        from scipy.optimize import minimize     # heavy: only the tuner needs it (scipy comes with control)
        z0 = np.zeros(dim)
        simplex = np.vstack([z0] + [z0 + math.log(3.0) * np.eye(dim)[k] for k in range(dim)])
        minimize(objective, z0, method="Nelder-Mead", options={"initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-4,
                                                               "maxfev": 10**9})


class CmaEs(Search):
    """CMA-ES (Hansen's ``cma`` package, the ``tune`` extra) from z = 0 with sigma0 = ln 3, in
    the box, seeded, its default population; z = 0 is evaluated first, so that the start's
    scores are the run's too."""

    name = "cma-es"
    doc = "CMA-ES (the cma package), sigma0 = ln 3 in the box, seeded"

    def _search(self, objective, dim, seed):
        try:
            import cma      # optional (the tune extra): imported when this search is chosen
        except ImportError:
            raise ParameterError("tune: --search cma-es needs the cma package: pip install 'fjrm-cg[tune]'") from None
        objective(np.zeros(dim))
        lim = math.log(SPAN)
        es = cma.CMAEvolutionStrategy(np.zeros(dim), math.log(3.0), {
            "bounds": [-lim, lim], "seed": seed + 1, "verbose": -9})     # cma's seed 0 means "from the clock"
        while not es.stop():
            zs = es.ask()
            es.tell(zs, [objective(np.asarray(z)) for z in zs])


#: The tuner's searches by name (``tune --search``), the default first.
SEARCHES: MappingProxyType = MappingProxyType({s.name: s for s in (NelderMead(), CmaEs())})


@dataclass(frozen=True, kw_only=True)
class TuneSettings:
    """How the tuner searches.

    Attributes
    ----------
    plants : int
        Uncertain plants besides the scenario's actual one (the sweep's sampler), >= 0.
    seed : int
        Seed of their draw.
    evaluations : int
        Candidates at most (each runs every plant).
    workers : int or None
        Worker processes (default one per core).
    scoring : ContinuousScoring or SampledScoring
        The loop each candidate runs in (default the continuous one).
    search : str
        A key of :data:`SEARCHES` (default Nelder-Mead); ``seed`` seeds it too.
    objective : str
        A key of :data:`OBJECTIVES` (default the tracking with the torque's cost).
    """

    # 3 uncertain plants and the actual one: 4 runs a candidate, 2 rounds on 2 cores (3 plants
    # would take as long with a worker idle in the second round)
    plants: int = 3
    seed: int = 0
    # the best score on examples/quanser_like.toml: -2.96 at the start, -4.35 after 30 and 40
    # candidates, -4.44 after 60 (benchmarks/bench_tune.py's tune.json history)
    evaluations: int = 40
    workers: int | None = None
    #: Where a candidate runs: the continuous closed loop (the paper's analysis), or the
    #: sampled-data loop at the scenario's Ts, as the C module runs, with the target's sensors.
    scoring: "ContinuousScoring | SampledScoring" = dataclasses.field(default_factory=lambda: ContinuousScoring())
    search: str = "nelder-mead"
    objective: str = "tracking-torque"

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ParameterError(f"tune: --objective = {self.objective!r}: must be one of {', '.join(OBJECTIVES)}")
        if self.search not in SEARCHES:
            raise ParameterError(f"tune: --search = {self.search!r}: must be one of {', '.join(SEARCHES)}")
        if not (isinstance(self.plants, int) and 0 <= self.plants <= 64):
            raise ParameterError(f"tune: --plants = {self.plants!r}: must be an integer in [0, 64]")
        if not (isinstance(self.evaluations, int) and 2 <= self.evaluations <= 100_000):
            raise ParameterError(f"tune: --evaluations = {self.evaluations!r}: must be an integer in [2, 100000]")


@dataclass(frozen=True)
class PlantScore:
    """One plant's run at a gain set: its score and what it measured (None where it failed)."""

    plant: str
    score: float
    status: str                                   # "ok", "constraint", "non-finite", "tail-saturated"
    tail_max_abs_e: tuple[float, ...] | None      # [rad]
    max_abs_tau: tuple[float, ...] | None         # [N m], applied (within the limits)
    saturated_s: tuple[float, ...] | None         # time at the torque limit [s]
    message: str = ""
    tail_tv_tau_per_s: tuple[float, ...] | None = None   # tail torque variation per second [N m/s]
    tracking: float | None = None                 # the score's tracking part (module docstring)
    torque_use: float | None = None               # its time at the limit part
    chatter: float | None = None                  # its chatter part


@dataclass(frozen=True)
class TuneResult:
    """The tuner's outcome: the start and tuned gains with every plant's run at each."""

    scenario: ScenarioParams            # the scenario with the tuned gains
    given: ScenarioParams               # the scenario as given (its simulator's structure)
    start: object                       # the start gains (the tuned controller's record)
    start_scores: tuple[PlantScore, ...]
    scores: tuple[PlantScore, ...]
    evaluations: int
    wall_s: float
    history: tuple[float, ...]          # the best score after each candidate
    scoring: "ContinuousScoring | SampledScoring" = dataclasses.field(
        default_factory=lambda: ContinuousScoring())    # where the candidates ran
    controller: str = "dnismco"         # the tuned controller (a key of TUNE_SPACES)

    @property
    def space(self) -> TuneSpace:
        return TUNE_SPACES[self.controller]

    @property
    def gains(self):
        """The tuned gains (the record of the controller's section)."""
        return getattr(self.scenario, self.space.section)

    @property
    def passed(self) -> bool:
        """Every plant ran through with the constraint held and no tail saturation."""
        return all(s.status == "ok" for s in self.scores)


@dataclass(frozen=True)
class Objective:
    """What a run's score counts (module docstring; ``tune --objective``): the tracking alone,
    or with the torque's time at the limit and its chatter (a registry object: :data:`OBJECTIVES`)."""

    name: str
    doc: str
    torque: bool


#: The tuner's objectives by name, the default first; "tracking" is the tuner before issue 30
#: item 3 (the peer of benchmarks/bench_arms.py).
OBJECTIVES = MappingProxyType({o.name: o for o in (
    Objective("tracking-torque", "the tail error, the torque's time at the limit and its tail chatter", True),
    Objective("tracking", "the tail error alone (the earlier tuner)", False),
)})


def _score(sim: Simulator, plant: str, objective: str = "tracking-torque") -> PlantScore:
    """Run one plant and score it by the objective named ``objective`` (module docstring)."""
    sc = sim.loop.scenario
    try:
        m = sim.run().metrics
    except SimulationError as exc:
        t_f = exc.time if exc.time is not None else 0.0
        return PlantScore(plant, FAILED + (sc.T - t_f) / sc.T, exc.kind, None, None, None, str(exc))
    ka = np.array(sc.gains.ka)
    tracking = float(np.mean(np.log10(np.maximum(np.array(m.tail_max_abs_e), 1e-300) / ka)))
    limit = sc.torque_limit
    scale = np.array(limit, dtype=float) if limit is not None else np.maximum(np.array(m.max_abs_tau), 1e-300)
    use = 0.0 if m.saturated_s is None else USE_WEIGHT * float(np.mean(np.array(m.saturated_s))) / sc.T
    chatter = float(np.mean(np.log10(1.0 + np.array(m.tail_tv_tau_per_s) / scale / CHATTER_REF)))
    score = tracking + use + chatter if OBJECTIVES[objective].torque else tracking
    status = "ok"
    if m.tail_saturated_s is not None and max(m.tail_saturated_s) > 0:
        status = "tail-saturated"
        score = TAIL_SATURATED + max(m.tail_saturated_s) / (0.5 * sc.T)
    return PlantScore(plant, score, status, m.tail_max_abs_e, m.max_abs_tau, m.saturated_s,
                      tail_tv_tau_per_s=m.tail_tv_tau_per_s, tracking=tracking, torque_use=use, chatter=chatter)


@functools.lru_cache(maxsize=1)
def _worker_simulator(scenario: ScenarioParams, cache_dir: str | None) -> Simulator:
    """The simulator of a worker (built once per process and kept: one, memory bounded)."""
    return Simulator(scenario, build_controller(scenario.controller, scenario), cache_dir=cache_dir, uncertain=True,
                     runtime_gains=True)


@dataclass(frozen=True)
class ContinuousScoring:
    """Candidates in the continuous closed loop (the compiled simulator, the plants and the
    gains runtime inputs of one library)."""

    name = "continuous"

    def describe(self, scenario: ScenarioParams) -> str:
        return f"the continuous closed loop (RK4 at dt = {scenario.dt:g} s)"

    def prepare(self, base: ScenarioParams, plants: list[ScenarioParams], cache_dir: str | None) -> None:
        """The library once, before the workers load it (they then find it cached)."""
        _worker_simulator(base, cache_dir)

    def runs(self) -> tuple[tuple[str, None], ...]:
        """One run of each plant (the continuous loop has no sensors)."""
        return (("", None),)

    def simulator(self, base: ScenarioParams, plant: ScenarioParams, gains, cache_dir: str | None,
                  sensors: None | str = OWN_SENSORS):
        sim = _worker_simulator(base, cache_dir)
        par = sim.controller.require_parametric()
        sc = _with_gains(plant, gains)
        return sim.for_plant(sc).with_gains(sc, _param_vector(par.defaults_array(), par.params, gains))


#: Sampled-data simulators a worker keeps (the plant is compiled into each: one per plant, up
#: to this many, the least recently used dropped and loaded again from the cache).
_SAMPLED_KEPT = 8


@functools.lru_cache(maxsize=_SAMPLED_KEPT)
def _worker_sampled(plant: ScenarioParams, sensors: SensorModel | None, cache_dir: str | None):
    """A worker's sampled-data simulator of one plant (its gains the scenario's: candidates
    come in as runtime parameters)."""
    return SampledDataSimulator(plant, build_controller(plant.controller, plant), plant.Ts, cache_dir=cache_dir,
                                sensors=sensors)


@dataclass(frozen=True)
class SampledScoring:
    """Candidates in the sampled-data loop at the scenario's Ts (the controller's discrete-time
    update, as the generated C runs it; the plant between samples by RK4), with ``sensors``
    (None: exact measurements, no delay)."""

    sensors: SensorModel | None = None
    #: More sensor models every candidate runs each plant with (issue 30 item 3: gains tuned with
    #: one encoder broke the constraint with another); the score is the worst of all the runs.
    variants: tuple[SensorModel | None, ...] = ()
    name = "sampled"

    def describe(self, scenario: ScenarioParams) -> str:
        how = "exact measurements" if self.sensors is None else self.sensors.describe()
        more = "" if not self.variants else f"; and {len(self.variants)} sensor variants"
        return f"the sampled-data loop at Ts = {scenario.Ts:g} s ({how}{more})"

    def runs(self) -> tuple[tuple[str, SensorModel | None], ...]:
        """(label, sensors) of each run of a plant: the sensors, then the variants."""
        return (("", self.sensors),) + tuple((f" / {v.describe() if v is not None else 'exact measurements'}", v)
                                              for v in self.variants)

    def _key(self, base: ScenarioParams, plant: ScenarioParams) -> ScenarioParams:
        space = TUNE_SPACES[base.controller]
        return dataclasses.replace(plant, **{space.section: getattr(base, space.section)})

    def prepare(self, base: ScenarioParams, plants: list[ScenarioParams], cache_dir: str | None) -> None:
        for plant in plants:        # each plant's library once, before the workers load them
            for _, sensors in self.runs():
                _worker_sampled(self._key(base, plant), sensors, cache_dir)

    def simulator(self, base: ScenarioParams, plant: ScenarioParams, gains, cache_dir: str | None,
                  sensors: SensorModel | None | str = OWN_SENSORS):
        sensors = self.sensors if sensors == OWN_SENSORS else sensors
        sim = _worker_sampled(self._key(base, plant), sensors, cache_dir)
        par = sim.controller.require_parametric()
        p = _param_vector(controller_params(sim.controller, plant.Ts), par.params, gains)
        return sim.with_params(_with_gains(plant, gains), p)


def _run_plant(base: ScenarioParams, plant: ScenarioParams, gains, label: str,
               cache_dir: str | None, scoring: ContinuousScoring | SampledScoring,
               sensors: SensorModel | None | str = OWN_SENSORS, objective: str = "tracking-torque") -> PlantScore:
    return _score(scoring.simulator(base, plant, gains, cache_dir, sensors), label, objective)


def tune(scenario: ScenarioParams, settings: TuneSettings = TuneSettings(), *, executor: Executor | None = None,
         cache_dir: Path | str | None = None, reporter: Reporter = SILENT,
         on_candidate: Callable[[int, float], None] | None = None, controller: str = "dnismco") -> TuneResult:
    """Tune ``controller``'s gains for ``scenario`` (module docstring; a key of :data:`TUNE_SPACES`).

    Parameters
    ----------
    scenario : ScenarioParams
        The plant, run and limits; its gains give what is not tuned (ka, eta, the RBF layout).
    settings : TuneSettings
    executor : Executor, optional
        Where the plants run (default a process pool).
    cache_dir : path, optional
        The compile cache.
    reporter : Reporter
        Progress: one count per candidate.

    Returns
    -------
    TuneResult
    """
    started = time.perf_counter()
    space = tune_space(controller)
    base = dataclasses.replace(scenario, controller=controller)
    plants = [("actual", base)] + ([(f"sample {k + 1}", s) for k, s in
                                    enumerate(sample_scenarios(settings.plants, settings.seed, base=base))]
                                   if settings.plants else [])      # --plants 0: the actual plant alone
    start = space.start(base)
    cache = None if cache_dir is None else str(cache_dir)
    scoring = settings.scoring
    scoring.prepare(base, [sc for _, sc in plants], cache)
    counter = reporter.runs("tune candidates", settings.evaluations)
    best: list[float] = []
    memo: dict[bytes, tuple[float, tuple[PlantScore, ...]]] = {}

    # every plant under every sensor model of the scoring (one, without variants)
    runs = [(label + suffix, sc, sensors) for label, sc in plants for suffix, sensors in scoring.runs()]
    with study_pool(executor, len(runs), settings.workers) as pool:
        def evaluate(gains) -> tuple[PlantScore, ...]:
            futures = [pool.submit(_run_plant, base, sc, gains, label, cache, scoring, sensors, settings.objective)
                       for label, sc, sensors in runs]
            return tuple(f.result() for f in futures)

        def objective(z: np.ndarray) -> float:
            key = _box(z).tobytes()
            if key not in memo:
                scores = evaluate(_gains_at(start, z, space.quantities))
                memo[key] = (max(s.score for s in scores), scores)
                best.append(min(best[-1], memo[key][0]) if best else memo[key][0])
                counter.advance()
                if on_candidate is not None:
                    on_candidate(len(best), best[-1])
            return memo[key][0]

        try:
            dim = len(space.quantities)
            z_best = SEARCHES[settings.search].minimize(objective, dim, settings.evaluations, settings.seed)
        finally:
            counter.close()
        start_scores = memo[np.zeros(dim).tobytes()][1]
        tuned = _gains_at(start, z_best, space.quantities)
        scores = memo.get(_box(z_best).tobytes(), (None, None))[1]
        if scores is None:
            scores = evaluate(tuned)
    return TuneResult(scenario=_with_gains(scenario, tuned), given=scenario, start=start, start_scores=start_scores,
                      scores=scores, evaluations=len(memo), wall_s=time.perf_counter() - started,
                      history=tuple(best), scoring=scoring, controller=controller)


def tuned_run(result: TuneResult, *, cache_dir: Path | str | None = None):
    """The scenario's actual plant at the tuned gains, recorded (for the figures), in the loop the
    candidates ran in: the simulator the tuner used, so nothing is compiled again."""
    base = dataclasses.replace(result.given, controller=result.controller)
    return result.scoring.simulator(base, base, result.gains, None if cache_dir is None else str(cache_dir)).run(
        stop_at_constraint=False)
