"""The single-precision module against the double one (issue 10, README "Deployment"):
pointwise drift of torque and next state, and the closed loop with the float controller.

Both modules get the same inputs (rounded to float once, so that the records measure the
float arithmetic, not the rounding of the inputs); the closed loop integrates the plant in
double (the demo's world) around each controller.
"""

from __future__ import annotations

import dataclasses
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.module import build_with_make
from symbolic import Controller, ScenarioParams

from .cmodule import build_controller_module, generate_controller_module, module_prefix
from .controllers import build_controller
from .crosscheck import POINTWISE_SEED, read_demo_csv, random_points

__all__ = ["FLOAT_TAU_BOUND", "FLOAT_STATE_BOUND", "FloatPointwise", "FloatLoop", "float_pointwise",
           "float_closed_loop"]

#: Stated bound of the worst pointwise relative error (normwise per point) of the float torque
#: against the double one over the seeded points: float's unit roundoff is 6e-8, and the
#: filter derivatives (a - qmd)/zeta1 and (b - dqmd)/zeta2 of (33), (35) divide a difference
#: of rounded numbers by 1e-4 s twice, which magnifies it by up to ~1e8 relative to qmd
#: (README "float32"); measured 2026-12-14 (see the README table).
FLOAT_TAU_BOUND = 1e-1
#: Stated bound for the next internal state (the filter states a, b carry the same division).
FLOAT_STATE_BOUND = 1e-3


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
    float_status: int                        # the float demo's exit status (0: ran to T)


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
        if sd:
            continue
        rel_tau.append(np.abs(uf - ud).max() / max(np.abs(ud).max(), 1e-300))
        rel_x.append(np.abs(xf - xd).max() / max(np.abs(xd).max(), 1e-300))
    return FloatPointwise(count=count, seed=seed, tau_max=float(np.max(rel_tau)),
                          tau_median=float(np.median(rel_tau)), state_max=float(np.max(rel_x)),
                          state_median=float(np.median(rel_x)), statuses_differ=differ)


def _demo_table(src: Path, build: Path, prefix: str, T: float) -> tuple[dict[str, np.ndarray], int]:
    make_dir = build_with_make(src, build)
    proc = subprocess.run([str(make_dir / f"{prefix}_demo"), repr(T), "1"], capture_output=True, text=True,
                          check=False)
    header, rows = read_demo_csv(proc.stdout)
    return {name: rows[:, k] for k, name in enumerate(header)}, proc.returncode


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
        raise RuntimeError(f"the double demo failed at Ts = {Ts:g} s (status {status['double']})")
    k = min(len(tables["double"]["t"]), len(tables["float"]["t"]))

    def tail(table):
        t = table["t"]
        keep = t >= sc.T / 2
        return tuple(float(np.abs(table[f"e{i + 1}"][keep]).max()) if keep.any() else float("nan")
                     for i in range(n))

    tau = {real: np.column_stack([tables[real][f"tau{i + 1}"] for i in range(n)]) for real in tables}
    return FloatLoop(Ts=Ts, T=sc.T, tail_max_e_double=tail(tables["double"]), tail_max_e_float=tail(tables["float"]),
                     peak_tau_double=float(np.abs(tau["double"]).max()),
                     peak_tau_float=float(np.abs(tau["float"]).max()),
                     peak_tau_difference=float(np.abs(tau["float"][:k] - tau["double"][:k]).max()),
                     float_status=status["float"])
