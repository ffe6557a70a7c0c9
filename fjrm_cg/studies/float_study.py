"""The single-precision module against the double one (issue 10, docs/deployment.md "Deployment"):
pointwise drift of torque and next state, and the closed loop with the float controller.

Both modules get the same inputs (rounded to float once, so that the records measure the
float arithmetic, not the rounding of the inputs); the closed loop integrates the plant in
double (the demo's world) around each controller.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.module import build_with_make
from codegen.spec import STATUS_CODES, step_failed
from symbolic import Controller, ParameterError, ScenarioParams, build_disturbance, build_plant, build_plant_rk4

from .cmodule import build_controller_module, generate_controller_module, module_prefix
from ..controllers import build_controller
from .crosscheck import POINTWISE_SEED, random_points
from ..run.demo_run import DemoRun
from ..errors import ConstraintViolation, Divergence
from ..run.sampled import controller_measurement, plant_substeps

__all__ = ["FLOAT_TAU_BOUND", "FLOAT_STATE_BOUND", "FLOAT_LOOP_TAIL", "FloatPointwise", "FloatLoop", "RoundingShare", "float_pointwise", "measurement_rounding",
           "float_closed_loop"]

#: Stated bound of the worst pointwise relative error (normwise per point) of the float torque
#: against the double one at 10,000 seeded points: float's unit roundoff is 6e-8, and the
#: filter derivatives (33), (35) divide differences of rounded numbers by zeta = 1e-4 s; measured
#: 5.6e-6 on 2026-12-14 (docs/deployment.md "float32"), so 1e-4 leaves a factor 18.
FLOAT_TAU_BOUND = 1e-4
#: The same for the next internal state: measured 1.2e-6, bound 1e-5 (a factor 8).
FLOAT_STATE_BOUND = 1e-5
#: The closed loop with the float controller must keep each joint's tail max |e| within this
#: fraction of the double controller's (the deployment study's 10% criterion, tightened: the
#: plant's flexible joints low-pass the float torque noise).
FLOAT_LOOP_TAIL = 0.01


#: The C step's status when the guard (the output constraint) is violated.
_ERR_GUARD = next(v for name, v, _ in STATUS_CODES if name == "ERR_GUARD")

@dataclass(frozen=True)
class FloatPointwise:
    """Worst and median normwise relative error per point, float module vs double module."""

    count: int
    seed: int
    tau_max: float
    tau_median: float
    state_max: float
    state_median: float
    statuses_differ: int     # points where the two modules returned different status codes

    @property
    def passed(self) -> bool:
        return (self.tau_max <= FLOAT_TAU_BOUND and self.state_max <= FLOAT_STATE_BOUND
                and self.statuses_differ == 0)


@dataclass(frozen=True)
class FloatLoop:
    """The scenario's closed loop with the double and the float controller at one Ts."""

    Ts: float
    T: float
    tail_max_e_double: tuple[float, ...]     # per joint, t >= T/2 [rad]
    tail_max_e_float: tuple[float, ...]
    peak_tau_double: float                   # max |tau| over the run [N m]
    peak_tau_float: float
    peak_tau_difference: float               # max |tau_float - tau_double| over the run [N m]
    tail_tau_double: float                   # max |tau| of the double controller, t >= T/2 [N m]
    tail_tau_difference: float               # max |tau_float - tau_double|, t >= T/2 [N m]
    float_status: int                        # the float demo's exit status (0: ran to T)

    @property
    def passed(self) -> bool:
        return self.float_status == 0 and all(
            abs(f - d) <= FLOAT_LOOP_TAIL * d for f, d in zip(self.tail_max_e_float, self.tail_max_e_double))


def _modules(controller: Controller, scenario: ScenarioParams, work: Path):
    out = {}
    for real in ("double", "float"):
        px = module_prefix(controller, real)
        src = generate_controller_module(controller, scenario, work / real / "src", real=real)
        out[real] = (src, build_controller_module(src, work / real / "lib", prefix=px))
    return out


def float_pointwise(controller: Controller, scenario: ScenarioParams, work: Path, *, count: int = 10_000,
                    seed: int = POINTWISE_SEED) -> FloatPointwise:
    """The float and double C steps at ``count`` seeded points of the operating region."""
    mods = {real: built.ctypes() for real, (_, built) in _modules(controller, scenario, work).items()}
    d, f = mods["double"], mods["float"]
    rel_tau, rel_x, differ = [], [], 0
    for t, y, xs, p in random_points(controller, scenario, count, seed):
        # the inputs as float sees them, given to both
        t32, y32, xs32, p32 = (np.float32(t), y.astype(np.float32), xs.astype(np.float32), p.astype(np.float32))
        xd, ud = xs32.astype(np.float64), np.zeros(d.nu)
        xf, uf = xs32.copy(), np.zeros(f.nu, dtype=np.float32)
        sd = d.step_raw(float(t32), y32.astype(np.float64), xd, p32.astype(np.float64), ud)
        sf = f.step_raw(float(t32), y32, xf, p32, uf)
        if sd != sf:
            differ += 1
            continue
        if step_failed(sd):     # nothing written (a limited step's LIMITED flag is a success)
            continue
        rel_tau.append(np.abs(uf - ud).max() / max(np.abs(ud).max(), 1e-300))
        rel_x.append(np.abs(xf - xd).max() / max(np.abs(xd).max(), 1e-300))
    if not rel_tau:
        raise ParameterError(f"float study: none of the {count} seeded points computed (every step returned an "
                             "error status or the two builds' statuses differ); check the scenario's operating region")
    return FloatPointwise(count=count, seed=seed, tau_max=float(np.max(rel_tau)),
                          tau_median=float(np.median(rel_tau)), state_max=float(np.max(rel_x)),
                          state_median=float(np.median(rel_x)), statuses_differ=differ)


def float_closed_loop(name: str, scenario: ScenarioParams, Ts: float, work: Path) -> FloatLoop:
    """The scenario's closed loop (the modules' demos) at sample time ``Ts`` with the double
    and the float controller, their CSVs read in step a block at a time (memory does not grow
    with T: docs/reliability.md)."""
    sc = dataclasses.replace(scenario, Ts=Ts)
    controller = build_controller(name, sc, Ts=Ts)
    n = sc.n
    exes = {}
    for real in ("double", "float"):
        px = module_prefix(controller, real)
        src = generate_controller_module(controller, sc, work / f"loop_{Ts:g}" / real / "src", real=real)
        exes[real] = build_with_make(src, work / f"loop_{Ts:g}" / real / "make") / f"{px}_demo"
    zeros = np.zeros(n)
    tail_e = {"double": zeros.copy(), "float": zeros.copy()}
    seen_tail = {"double": False, "float": False}
    peak = {"double": 0.0, "float": 0.0}
    peak_diff = tail_tau = tail_diff = 0.0
    with DemoRun(exes["double"], sc.T, every=1) as d_run, DemoRun(exes["float"], sc.T, every=1) as f_run:
        runs = {"double": d_run, "float": f_run}
        streams = {real: run.blocks() for real, run in runs.items()}
        def own(real: str, b: dict[str, np.ndarray]) -> None:
            """One demo's own tail error and peak torque from block ``b``."""
            late = b["t"] >= sc.T / 2
            e = np.column_stack([b[f"e{i + 1}"] for i in range(n)])
            if late.any():
                seen_tail[real] = True
                tail_e[real] = np.maximum(tail_e[real], np.abs(e[late]).max(axis=0))
            peak[real] = max(peak[real], float(np.abs(_tau(b, n)).max(initial=0.0)))

        while True:
            blocks = {real: next(stream, None) for real, stream in streams.items()}
            for real, b in blocks.items():
                if b is not None:
                    own(real, b)
            if blocks["double"] is None or blocks["float"] is None:
                for real, stream in streams.items():     # to the end: the statuses and the rest of the peaks
                    for b in stream:
                        own(real, b)
                break
            k = min(len(blocks["double"]["t"]), len(blocks["float"]["t"]))
            tau_d, tau_f = _tau(blocks["double"], n)[:k], _tau(blocks["float"], n)[:k]
            late = blocks["double"]["t"][:k] >= sc.T / 2
            diff = np.abs(tau_f - tau_d)
            peak_diff = max(peak_diff, float(diff.max(initial=0.0)))
            if late.any():
                tail_tau = max(tail_tau, float(np.abs(tau_d[late]).max()))
                tail_diff = max(tail_diff, float(diff[late].max()))
    if d_run.status != 0:
        # the double controller itself fails on this scenario: a run error, not a float effect
        t_end = d_run.t_end if np.isfinite(d_run.t_end) else 0.0
        cls, kind = (ConstraintViolation, "constraint") if d_run.status == _ERR_GUARD else (Divergence, "non-finite")
        raise cls(f"the double controller's demo stopped at t = {t_end:.6g} s with Ts = {Ts:g} s (status "
                  f"{d_run.status}: {'the output constraint' if kind == 'constraint' else 'a non-finite value'})",
                  time=t_end, joint=None, kind=kind)
    tails = {real: tuple(float(v) if seen_tail[real] else float("nan") for v in tail_e[real]) for real in tail_e}
    return FloatLoop(tail_tau_double=tail_tau, tail_tau_difference=tail_diff, Ts=Ts, T=sc.T,
                     tail_max_e_double=tails["double"], tail_max_e_float=tails["float"],
                     peak_tau_double=peak["double"], peak_tau_float=peak["float"], peak_tau_difference=peak_diff,
                     float_status=int(f_run.status))


def _tau(block: dict[str, np.ndarray], n: int) -> np.ndarray:
    """The torque columns of a demo block (rows, n)."""
    return np.column_stack([block[f"tau{i + 1}"] for i in range(n)])


@dataclass(frozen=True)
class RoundingShare:
    """How much of the float torque difference the measurement's rounding alone explains: the
    double controller run twice over the scenario (its plant in CasADi), once on the exact
    measurement and once on the measurement rounded to float."""

    Ts: float
    tail_tau: float                  # max |tau|, t >= T/2, exact measurement [N m]
    tail_tau_difference: float       # max |tau_rounded - tau_exact|, t >= T/2 [N m]


def measurement_rounding(controller: Controller, scenario: ScenarioParams, work: Path) -> RoundingShare:
    """The double module's closed loop on exact and on float-rounded measurements
    (:class:`RoundingShare`); Ts is the scenario's."""
    src = generate_controller_module(controller, scenario, work / "rounding" / "src")
    m = build_controller_module(src, work / "rounding" / "lib", prefix=module_prefix(controller)).ctypes()
    plant = build_plant_rk4(build_plant(scenario.actual), build_disturbance(scenario.disturbance))
    Ts = scenario.Ts
    sub = plant_substeps(Ts)
    h = Ts / sub
    samples = int(round(scenario.T / Ts))

    # both loops in step, keeping the tail maxima only (memory does not grow with T)
    p = m.default_params()
    prep = m.prepare(p)
    x = {False: np.array(scenario.initial.vector), True: np.array(scenario.initial.vector)}
    measured = controller_measurement(controller, scenario)     # a runtime reference appended
    xi = {r: m.init(0.0, measured(0.0, x[r].astype(np.float32).astype(float) if r else x[r]), p) for r in (False, True)}
    u = {False: np.zeros(scenario.n), True: np.zeros(scenario.n)}
    tail_tau = tail_diff = 0.0
    for k in range(samples):
        t = k * Ts
        for rounded in (False, True):
            y = measured(t, x[rounded].astype(np.float32).astype(float) if rounded else x[rounded])
            status = m.step_prepared_raw(t, y, xi[rounded], prep, u[rounded])
            if step_failed(status):     # the LIMITED flag with OK is a success
                raise Divergence(f"measurement rounding: the step returned status {status} at t = {t:g} s",
                                 time=t, joint=None, kind="non-finite")
            for j in range(sub):
                x[rounded] = np.asarray(plant(x[rounded], u[rounded], t + j * h, h)).ravel()
        if t >= scenario.T / 2:
            tail_tau = max(tail_tau, float(np.abs(u[False]).max()))
            tail_diff = max(tail_diff, float(np.abs(u[True] - u[False]).max()))
    return RoundingShare(Ts=Ts, tail_tau=tail_tau, tail_tau_difference=tail_diff)
