"""``fjrm-cg sweep``: Monte Carlo over plant uncertainty for one or more controllers.

Each sample draws, independently and uniformly, every tip mass and link inertia of the
simulated plant within +-40% of the scenario's nominal plant and every disturbance amplitude
within +-50% of the scenario's (Section 4 by default); every controller runs on the same
samples (common random numbers).
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from symbolic import ParameterError, ScenarioParams

from ..controllers import build_controller, canonical_name, stops_at_constraint
from ..report.plotting import pyplot
from ..run.pool import study_pool, worker_count
from ..run.progress import SILENT, Reporter, collect
from ..io.outputs import save_figure, write_json_atomic, write_text_atomic
from ..run.simulate import SimulationError, Simulator

__all__ = ["MASS_SPREAD", "DISTURBANCE_SPREAD", "SweepRow", "sample_scenarios", "run_sweep", "write_sweep"]

MASS_SPREAD = 0.4          # masses and link inertias within +-40% of nominal
DISTURBANCE_SPREAD = 0.5   # disturbance amplitudes within +-50%


@dataclass(frozen=True)
class SweepRow:
    """One (controller, sample) run of a sweep: the sample's uncertain plant fields (its
    plant's ``UNCERTAIN``: a planar chain's masses [kg] and link inertias [kg m^2], an arm's
    per-link mass and inertia factors), status, tail max |e| [rad] and peak |tau| [N m] over
    the joints."""
    controller: str
    sample: int
    masses: tuple[float, ...]            # the first uncertain field (masses or mass_factors)
    link_inertias: tuple[float, ...]     # the second (link_inertias or inertia_factors)
    status: str                                  # "ok", "constraint", "non-finite"
    tail_max_abs_e: float | None                 # max over joints [rad]
    max_abs_tau: float | None                    # max over joints [N m]
    message: str


def sample_scenarios(n: int, seed: int, *, T: float | None = None, dt: float | None = None,
                     base: ScenarioParams | None = None) -> list[ScenarioParams]:
    """``n`` seeded scenarios around ``base`` (default Section 4) with uncertain plant and
    disturbance; ``T`` and ``dt`` [s] default to the base scenario's."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ParameterError(f"sweep: --n = {n!r}: must be an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"sweep: --seed = {seed!r}: must be an integer >= 0")
    base = base if base is not None else ScenarioParams.section4()
    base = dataclasses.replace(base, T=base.T if T is None else T, dt=base.dt if dt is None else dt)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        # each uncertain field of the nominal plant (masses and link inertias of a planar chain,
        # the per-link mass and inertia factors of an arm) drawn entry by entry
        actual = dataclasses.replace(base.nominal, **{
            name: tuple(v * rng.uniform(1 - MASS_SPREAD, 1 + MASS_SPREAD) for v in getattr(base.nominal, name))
            for name in base.nominal.UNCERTAIN})
        terms = tuple(tuple(dataclasses.replace(t, amplitude=t.amplitude * rng.uniform(1 - DISTURBANCE_SPREAD,
                                                                                        1 + DISTURBANCE_SPREAD))
                            for t in joint) for joint in base.disturbance.terms)
        dist = dataclasses.replace(base.disturbance, terms=terms)
        out.append(dataclasses.replace(base, actual=actual, disturbance=dist, name=f"{base.name}-sweep-{seed}-{k}"))
    return out


def _uncertain(sc: ScenarioParams) -> dict:
    first, second = sc.actual.UNCERTAIN
    return {"masses": getattr(sc.actual, first), "link_inertias": getattr(sc.actual, second)}


def _run_one(sim: Simulator, controller: str, k: int, sc: ScenarioParams) -> SweepRow:
    try:
        m = sim.run(stop_at_constraint=stops_at_constraint(controller)).metrics
    except SimulationError as exc:
        return SweepRow(controller=controller, sample=k, **_uncertain(sc), status=exc.kind, tail_max_abs_e=None, max_abs_tau=None, message=str(exc))
    return SweepRow(controller=controller, sample=k, **_uncertain(sc), status="ok" if m.constraint_held else "constraint", tail_max_abs_e=max(m.tail_max_abs_e),
                    max_abs_tau=max(m.max_abs_tau), message="")


def _run(controller: str, batch: list[tuple[int, ScenarioParams]], cache_dir: str | None) -> list[SweepRow]:
    """One batch of samples for one controller: the simulator is built (and its library loaded)
    once, then rebound to each sample's plant (:meth:`Simulator.for_plant`)."""
    first = batch[0][1]
    sim = Simulator(first, build_controller(controller, first), cache_dir=cache_dir, uncertain=True)
    return [_run_one(sim.for_plant(sc), controller, k, sc) for k, sc in batch]


#: Batches per worker: enough that the pool balances unequal runs, few enough that building
#: the simulator (0.1-0.3 s) stays small against a batch's runs.
BATCHES_PER_WORKER = 4


def run_sweep(controllers: Sequence[str], n: int, seed: int, *, T: float | None = None,
              executor: Executor | None = None, cache_dir: Path | str | None = None,
              base: ScenarioParams | None = None, reporter: Reporter = SILENT,
              batch_size: int | None = None) -> list[SweepRow]:
    """Every controller on every sample around ``base`` (default Section 4); results in
    (controller, sample) order.  Samples run in batches (``batch_size``, default
    :data:`BATCHES_PER_WORKER` batches per worker), each building its simulator once."""
    names = [canonical_name(c) for c in controllers]
    if not names:
        raise ParameterError("sweep: --controller: name at least one controller (or 'all')")
    scenarios = sample_scenarios(n, seed, T=T, base=base)
    cache = None if cache_dir is None else str(cache_dir)
    indexed = list(enumerate(scenarios))
    size = batch_size if batch_size is not None else \
        max(1, math.ceil(len(indexed) / (BATCHES_PER_WORKER * max(1, worker_count(len(indexed))))))
    if size < 1:
        raise ParameterError(f"sweep: batch size {size}: must be >= 1")
    batches = [(c, indexed[i:i + size]) for c in names for i in range(0, len(indexed), size)]
    with study_pool(executor, len(batches)) as pool:
        futures = [pool.submit(_run, c, b, cache) for c, b in batches]
        done = collect(futures, reporter.runs("sweep runs", len(names) * len(indexed)), [len(b) for _, b in batches])
    return [row for rows in done for row in rows]


def _stats(values: list[float]) -> str:
    if not values:
        return "-"
    a = np.array(values)
    return f"{np.median(a):.3e} / {np.percentile(a, 90):.3e} / {a.max():.3e}"


def write_sweep(rows: Sequence[SweepRow], out_dir: Path | str, *, n: int, seed: int, T: float,
                scenario: ScenarioParams | None = None) -> list[Path]:
    """``sweep.json``, ``sweep.md`` (median / 90th percentile / max per controller), ``sweep.png``."""
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(r.controller for r in rows))
    name = scenario.name if scenario is not None else ScenarioParams.section4().name
    paths = [write_json_atomic(out / "sweep.json", {"passed": all(r.status == "ok" for r in rows), "scenario": name, "n": n, "seed": seed, "T": T,
                                                    "mass_spread": MASS_SPREAD,
                                                    "disturbance_spread": DISTURBANCE_SPREAD,
                                                    "rows": [dataclasses.asdict(r) for r in rows]})]
    lines = [f"# Monte Carlo sweep: {name}, n = {n}, seed = {seed}, T = {T:g} s", "",
             f"Masses and link inertias uniform within +-{MASS_SPREAD:.0%} of nominal, disturbance amplitudes within "
             f"+-{DISTURBANCE_SPREAD:.0%}; the same samples for every controller. Values: median / 90th percentile / "
             "max over the samples that completed, of the largest joint value.", "",
             "| controller | completed | constraint held | tail max abs e [rad] | max abs tau [N m] |",
             "| --- | --- | --- | --- | --- |"]
    for c in names:
        rs = [r for r in rows if r.controller == c]
        done = [r for r in rs if r.tail_max_abs_e is not None]
        held = [r for r in rs if r.status == "ok"]
        lines.append(f"| {c} | {len(done)}/{len(rs)} | {len(held)}/{len(rs)} | "
                     f"{_stats([r.tail_max_abs_e for r in done])} | {_stats([r.max_abs_tau for r in done])} |")
    lines.append("")
    paths.append(write_text_atomic(out / "sweep.md", "\n".join(lines)))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, label in ((a1, "tail_max_abs_e", "tail max |e_i| over joints [rad]"),
                           (a2, "max_abs_tau", "max |tau_i| over joints [N m]")):
        data = [[getattr(r, key) for r in rows if r.controller == c and getattr(r, key) is not None] for c in names]
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=names)
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    a1.set_title(f"Tracking error, {n} uncertain plants (seed {seed})")
    a2.set_title("Peak torque")
    fig.tight_layout()
    paths.append(save_figure(fig, out / "sweep.png"))
    return paths
