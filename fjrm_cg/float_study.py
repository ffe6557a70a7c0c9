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
from .controllers import build_controller
from .crosscheck import POINTWISE_SEED, demo_table, random_points
from .errors import ConstraintViolation, Divergence
from .sampled import plant_substeps

__all__ = ["FLOAT_TAU_BOUND", "FLOAT_STATE_BOUND", "FLOAT_LOOP_TAIL", "FLOAT_STUDY_TS", "FloatPointwise", "FloatLoop", "RoundingShare", "float_pointwise", "measurement_rounding",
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
#: Sample times of the study's closed loops [s]: Section 4's, and the largest Ts at which the
#: paper's gains keep tail max |e| <= 1e-4 rad (measured by 'fjrm-cg deploy-study', README
#: "Sampled-data deployment").
FLOAT_STUDY_TS = (1e-4, 3e-4)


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


def _demo_table(src: Path, build: Path, prefix: str, T: float) -> tuple[dict[str, np.ndarray], int]:
    table, status, _ = demo_table(build_with_make(src, build) / f"{prefix}_demo", T, every=1)
    return table, status


def float_closed_loop(name: str, scenario: ScenarioParams, Ts: float, work: Path) -> FloatLoop:
    """The scenario's closed loop (the modules' demos) at sample time ``Ts`` with the double
    and the float controller."""
    sc = dataclasses.replace(scenario, Ts=Ts)
    controller = build_controller(name, sc, Ts=Ts)
    n = sc.n
    tables, status = {}, {}
    for real in ("double", "float"):
        px = module_prefix(controller, real)
        src = generate_controller_module(controller, sc, work / f"loop_{Ts:g}" / real / "src", real=real)
        tables[real], status[real] = _demo_table(src, work / f"loop_{Ts:g}" / real / "make", px, sc.T)
    if status["double"] != 0:
        # the double controller itself fails on this scenario: a run error, not a float effect
        t_end = float(tables["double"]["t"][-1]) if len(tables["double"]["t"]) else 0.0
        cls, kind = (ConstraintViolation, "constraint") if status["double"] == _ERR_GUARD else (Divergence, "non-finite")
        raise cls(f"the double controller's demo stopped at t = {t_end:.6g} s with Ts = {Ts:g} s (status "
                  f"{status['double']}: {'the output constraint' if kind == 'constraint' else 'a non-finite value'})",
                  time=t_end, joint=None, kind=kind)
    k = min(len(tables["double"]["t"]), len(tables["float"]["t"]))

    def tail(table):
        t = table["t"]
        keep = t >= sc.T / 2
        return tuple(float(np.abs(table[f"e{i + 1}"][keep]).max()) if keep.any() else float("nan")
                     for i in range(n))

    tau = {real: np.column_stack([tables[real][f"tau{i + 1}"] for i in range(n)]) for real in tables}
    late = tables["double"]["t"][:k] >= sc.T / 2
    diff = np.abs(tau["float"][:k] - tau["double"][:k])
    return FloatLoop(tail_tau_double=float(np.abs(tau["double"][:k][late]).max()),
                     tail_tau_difference=float(diff[late].max()),Ts=Ts, T=sc.T, tail_max_e_double=tail(tables["double"]), tail_max_e_float=tail(tables["float"]),
                     peak_tau_double=float(np.abs(tau["double"]).max()),
                     peak_tau_float=float(np.abs(tau["float"]).max()),
                     peak_tau_difference=float(np.abs(tau["float"][:k] - tau["double"][:k]).max()),
                     float_status=status["float"])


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

    def run(rounded: bool) -> np.ndarray:
        p = m.default_params()
        prep = m.prepare(p)
        x = np.array(scenario.initial.vector)
        xi = m.init(0.0, x.astype(np.float32).astype(float) if rounded else x, p)
        taus = np.empty((samples, scenario.n))
        u = np.zeros(scenario.n)
        for k in range(samples):
            t = k * Ts
            y = x.astype(np.float32).astype(float) if rounded else x
            status = m.step_prepared_raw(t, y, xi, prep, u)
            if step_failed(status):     # the LIMITED flag with OK is a success
                raise Divergence(f"measurement rounding: the step returned status {status} at t = {t:g} s",
                                 time=t, joint=None, kind="non-finite")
            taus[k] = u
            for j in range(sub):
                x = np.asarray(plant(x, u, t + j * h, h)).ravel()
        return taus

    exact, rounded = run(False), run(True)
    late = np.arange(samples) * Ts >= scenario.T / 2
    return RoundingShare(Ts=Ts, tail_tau=float(np.abs(exact[late]).max()),
                         tail_tau_difference=float(np.abs(rounded[late] - exact[late]).max()))
