"""The ``fjrm-cg claims`` study: claims that survive a change of horizon (issue 11, docs/study.md "The comparison study"): every
claim of comparisons I-VI decided on the paper's window (the second half of a 10 s run), on
later windows of a longer run, and on each of the sweep's uncertain plants.

The window metrics come from the runs' 1 ms rows (:func:`window_metrics`), the paper's
window included, so the columns compare like with like (claims.md uses the per-step tail
metrics of the simulator; total variations at 1 ms are a little smaller).
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from symbolic import ParameterError, ScenarioParams

from .claim_rules import Claim, claim_verdicts, verdict_text
from ..controllers import build_controller, stops_at_constraint
from ..run.metrics import SimulationResult, settle_times
from ..report.document import Document, Paragraph, table
from ..run.pool import study_pool
from ..run.progress import SILENT, Reporter, collect
from .reproduce import RunSpec, reproduce_specs
from ..run.simulate import SimulationError, Simulator
from .sweep import sample_scenarios

__all__ = ["DEFAULT_WINDOWS", "PAPER_WINDOW", "window_metrics", "HorizonStudy", "run_horizon_study",
           "claims_document", "claims_json"]

#: The paper's window: the second half of its 10 s horizon [s].
PAPER_WINDOW = (5.0, 10.0)
#: Later windows of the long run [s] (issue 11).
DEFAULT_WINDOWS = ((5.0, 10.0), (10.0, 15.0), (15.0, 30.0))


def window_metrics(result: SimulationResult, a: float, b: float) -> dict:
    """The metrics of :func:`~fjrm_cg.run.metrics.run_metrics` on the window a <= t <= b [s], from
    the 1 ms rows; the settle time and the constraint are the whole run's."""
    t = result.t
    keep = (t >= a - 1e-9) & (t <= b + 1e-9)
    if keep.sum() < 2:
        raise ParameterError(f"window {a:g}-{b:g} s: outside the run (0-{t[-1]:g} s)")
    e = result.e[keep]
    de = (result.y[:, result.n:2 * result.n] - result.dqd)[keep]
    tau = result.tau[keep]
    span = float(t[keep][-1] - t[keep][0])
    return {"tail_max_abs_e": list(np.abs(e).max(axis=0)), "tail_rms_e": list(np.sqrt((e ** 2).mean(axis=0))),
            "tail_rms_de": list(np.sqrt((de ** 2).mean(axis=0))), "max_abs_tau": list(np.abs(result.tau).max(axis=0)),
            "tail_tv_tau_per_s": list(np.abs(np.diff(tau, axis=0)).sum(axis=0) / span),
            "tail_tv_de_per_s": list(np.abs(np.diff(de, axis=0)).sum(axis=0) / span),
            "settle_time": settle_times(result),
            "tail_zero_crossings": [int(np.count_nonzero(np.diff(np.sign(e[:, i])) != 0)) for i in range(result.n)],
            "tail_negative_share": [float(np.mean(e[:, i] < 0)) for i in range(result.n)],
            "constraint_held": result.metrics.constraint_held}


def _run(spec: RunSpec, scenario: ScenarioParams, uncertain: bool, cache_dir: str | None):
    sc = dataclasses.replace(scenario, gains=spec.gains, T=spec.T)
    try:
        return spec.key, Simulator(sc, build_controller(spec.controller, sc), cache_dir=cache_dir,
                                   uncertain=uncertain).run(stop_at_constraint=stops_at_constraint(spec.controller))
    except SimulationError:
        return spec.key, None


@dataclass(frozen=True)
class HorizonStudy:
    """Verdicts per column: the paper's window, each window of the long run, and the plants.

    ``columns`` names the window columns; ``verdicts`` maps each claim (comparison, text) to
    its verdicts in those columns; ``plants`` maps it to (supported, decided) counts over the
    uncertain plants (paper's window of each plant's 10 s run).
    """

    T_long: float
    windows: tuple[tuple[float, float], ...]
    columns: tuple[str, ...]
    claims: tuple[Claim, ...]                      # on the paper's window, with measured values
    verdicts: dict[tuple[str, str], tuple[bool | None, ...]]
    measured: dict[tuple[str, str], tuple[str, ...]]     # the measured values per column
    plants: dict[tuple[str, str], tuple[int, int]]
    n_plants: int
    seed: int
    failed: tuple[str, ...]


def run_horizon_study(*, T_long: float = 30.0, windows: tuple[tuple[float, float], ...] = DEFAULT_WINDOWS,
                      plants: int = 10, seed: int = 7, executor: Executor | None = None,
                      cache_dir: Path | str | None = None, reporter: Reporter = SILENT) -> HorizonStudy:
    """The study's ten runs at 10 s and at ``T_long``, and at 10 s on ``plants`` seeded
    uncertain plants (the sweep's sampling, ``seed``)."""
    for a, b in windows:
        if not 0 <= a < b <= T_long:
            raise ParameterError(f"--windows {a:g}-{b:g}: need 0 <= start < end <= T = {T_long:g} s")
    base = ScenarioParams.section4()
    cache = None if cache_dir is None else str(cache_dir)
    jobs = [("paper", s, base, False) for s in reproduce_specs(T=10.0)]
    jobs += [("long", s, base, False) for s in reproduce_specs(T=T_long)]
    scenarios = sample_scenarios(plants, seed, T=10.0) if plants else []
    jobs += [(f"plant{k}", s, sc, True) for k, sc in enumerate(scenarios) for s in reproduce_specs(T=10.0)]
    with study_pool(executor, len(jobs)) as pool:
        futures = [pool.submit(_run, spec, sc, unc, cache) for _, spec, sc, unc in jobs]
        results = collect(futures, reporter.runs("horizon study runs", len(futures)))
    groups: dict[str, dict[str, SimulationResult]] = {}
    failed = []
    for (group, spec, _, _), (key, res) in zip(jobs, results):
        if res is None:
            failed.append(f"{group}/{key}")
        else:
            groups.setdefault(group, {})[key] = res
    paper_claims = claim_verdicts({k: window_metrics(r, *PAPER_WINDOW) for k, r in groups.get("paper", {}).items()})
    columns = ["T = 10 s, 5-10 s (the paper's)"] + [f"T = {T_long:g} s, {a:g}-{b:g} s" for a, b in windows]
    per_col = [paper_claims] + [claim_verdicts({k: window_metrics(r, a, b) for k, r in groups.get("long", {}).items()})
                                for a, b in windows]
    ident = [(c.comparison, c.claim) for c in paper_claims]
    verdicts, measured = {}, {}
    for cid in ident:
        found = [next((c for c in col if (c.comparison, c.claim) == cid), None) for col in per_col]
        verdicts[cid] = tuple(c.ok if c is not None else None for c in found)
        measured[cid] = tuple(c.measured if c is not None else "-" for c in found)
    counts = {cid: [0, 0] for cid in ident}
    for k in range(plants):
        rows = {key: window_metrics(r, *PAPER_WINDOW) for key, r in groups.get(f"plant{k}", {}).items()}
        for c in claim_verdicts(rows):
            cid = (c.comparison, c.claim)
            if cid in counts and c.ok is not None:
                counts[cid][0] += bool(c.ok)
                counts[cid][1] += 1
    return HorizonStudy(T_long=T_long, windows=tuple(windows), columns=tuple(columns), claims=tuple(paper_claims),
                        verdicts=verdicts, measured=measured, plants={k: (v[0], v[1]) for k, v in counts.items()},
                        n_plants=plants,
                        seed=seed, failed=tuple(failed))


def _robustness(v: tuple[bool | None, ...], plant: tuple[int, int]) -> str:
    decided = [x for x in v if x is not None]
    if not decided:
        return "not measurable"
    same = all(x == decided[0] for x in decided)
    s, n = plant
    plants_agree = n == 0 or (s == n if decided[0] else s == 0)
    if same and plants_agree:
        return "robust"
    if not same:
        return "depends on the window"
    return "depends on the plant"


def claims_document(study: HorizonStudy) -> Document:
    """claims_windows.md: each claim's verdict per window and over the plants, with its robustness."""
    intro = Paragraph(text=f"Each claim of claims.md decided on the paper's window and on the windows of a "
                           f"{study.T_long:g} s run (metrics from the 1 ms rows), and on the paper's window of each of "
                           f"{study.n_plants} uncertain plants (the sweep's sampling: masses and link inertias +-40%, "
                           f"disturbance amplitudes +-50%, seed {study.seed}; supported / decided).")
    rows = []
    for (comp, claim), v in study.verdicts.items():
        s, n = study.plants[(comp, claim)]
        rows.append((comp, claim, *(verdict_text(x) for x in v), f"{s}/{n}", _robustness(v, (s, n))))
    blocks = [intro, table(("comparison", "claim", *study.columns, "plants", "robustness"), rows)]
    if study.failed:
        blocks.append(Paragraph(text=f"Runs that stopped early (left out): {', '.join(study.failed)}"))
    return Document(title="Claims per window and over uncertain plants", blocks=tuple(blocks))


def claims_json(study: HorizonStudy) -> dict:
    """claims_windows.json: the study's record, one entry per claim."""
    return {"T_long": study.T_long, "windows": [list(w) for w in study.windows], "columns": list(study.columns),
            "n_plants": study.n_plants, "seed": study.seed, "failed": list(study.failed),
            "claims": [{"comparison": c, "claim": t, "verdicts": list(v), "measured": list(study.measured[(c, t)]),
                        "plants_supported": study.plants[(c, t)][0], "plants_decided": study.plants[(c, t)][1],
                        "robustness": _robustness(v, study.plants[(c, t)])} for (c, t), v in study.verdicts.items()]}
