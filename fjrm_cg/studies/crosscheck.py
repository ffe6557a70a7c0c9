"""Cross-checks of the generated C controller against the CasADi Functions.

Each check returns a :class:`verification.compare.Comparison` record.  The seeds and
sample counts are fixed and stated in the records' ``method``.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import casadi as ca
import numpy as np

from codegen.ctypes_api import CtypesModule
from codegen import build as build_library
from codegen.module import MODULE_FLAGS, build_with_make
from symbolic import DEFAULT_TS, Controller, ParameterError, ScenarioParams, build_reference
from verification.compare import Comparison, RunningComparison, ulp_distance

from .cmodule import BuiltModule, build_controller_module, generate_controller_module, module_prefix
from ..run.demo_run import DemoRun
from ..run.sampled import (SampledDataSimulator, SampledTrace, controller_measurement, controller_params, plant_substeps)
from ..run.progress import SILENT, Reporter, Stages
from ..controllers import stops_at_constraint
from ..errors import SimulationError
from ..run.simulate import Simulator

__all__ = ["POINTWISE_RTOL", "LOOP_RTOL", "SAMPLED_VS_CONTINUOUS", "POINTWISE_SEED", "random_points",
           "pointwise_checks", "closed_loop_checks", "sampled_vs_continuous_check", "run_crosscheck",
           "ModuleBuild", "prepare_module"]

#: Compiled C and CasADi's virtual machine evaluate the same expression graph in IEEE
#: double; differences come from operation order and libm only (a few ulp): 1e-12 relative
#: is the cross-check bound of docs/c-module.md "Cross-checks" and leaves ~1e3 ulp of headroom.
POINTWISE_RTOL = 1e-12
#: Over 100,000 samples of a strongly damped loop, rounding differences stay small: the
#: bound of docs/c-module.md "Cross-checks", 1e-9 relative to each signal's range.
LOOP_RTOL = 1e-9
#: The sampled-data run at the scenario's Ts (Section 4: 1e-4 s) must reproduce the continuous tail error
#: within 10%.
SAMPLED_VS_CONTINUOUS = 0.10
#: Seed of the random operating points.
POINTWISE_SEED = 20221114


@dataclass(frozen=True)
class ModuleBuild:
    """A freshly generated and compiled module with its loaders."""

    built: BuiltModule
    module: CtypesModule
    make_dir: Path


def prepare_module(controller: Controller, scenario: ScenarioParams, work: Path) -> ModuleBuild:
    """Generate the module into ``work/src``, build the shared library and the Makefile targets."""
    src = generate_controller_module(controller, scenario, work / "src")
    px = module_prefix(controller)
    built = build_controller_module(src, work / "lib", prefix=px)
    make_dir = build_with_make(src, work / "make")
    return ModuleBuild(built=built, module=built.ctypes(), make_dir=make_dir)


#: Draws of a parameter vector near the defaults before giving up (each passes with
#: probability > 1/2 for any default inside its bounds).
_PARAM_DRAWS = 100


def random_points(controller: Controller, scenario: ScenarioParams, count: int, seed: int = POINTWISE_SEED
                  ) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]:
    """``count`` seeded (t, y, xs, p) inside the operating region.

    p: every positive parameter at U(0.7, 1.3) x its default, Ts log-uniform in [1e-5, 1e-3] s,
    drawn again while the controller's parameter check fails (an upper bound such as p/q < 1);
    y: |e_i| < 0.9 ka_i, velocity errors and motor offsets of order 1; xs: U(-1, 1).

    The draws, in this order per point: the positive parameters' factors (blocks in
    ``positive`` order), the Ts exponent, then t, the q offsets, dq, the qm offsets, dqm and xs.
    Each group is one ``rng.random`` block mapped as ``Generator.uniform`` maps it
    (``low + (high - low) u``), so the points equal those of one ``uniform`` call per block.
    """
    par = controller.require_parametric()
    rng = np.random.default_rng(seed)
    n = controller.n
    nxs = controller.sampled_state_size
    p0 = par.defaults_array()
    ref = scenario.reference
    pos = np.concatenate([np.arange(par.params.slice(name).start, par.params.slice(name).stop)
                          for name in par.positive]).astype(int) if par.positive else np.zeros(0, int)
    ts_index = par.params.slice("Ts").start
    ka = par.params.slice("ka")
    guard = par.param_guard
    if not (guard.sparsity_in(0).is_dense() and guard.sparsity_out(0).is_dense()):
        raise ValueError(f"random_points: {guard.name()} must have a dense input and output (the buffer below "
                         "holds their nonzeros)")
    buf, evaluate = guard.buffer()     # the check once per draw, without a DM round trip
    p = np.empty_like(p0)
    pg = np.empty(guard.numel_out(0))
    buf.set_arg(0, memoryview(p))
    buf.set_res(0, memoryview(pg))
    lows = np.concatenate([[0.0], np.full(n, -0.9), np.full(n, -1.0), np.full(n, -0.2), np.full(n, -1.0),
                           np.full(nxs, -1.0)])
    highs = np.concatenate([[scenario.T], np.full(n, 0.9), np.full(n, 1.0), np.full(n, 0.2), np.full(n, 1.0),
                            np.full(nxs, 1.0)])
    measured = controller_measurement(controller, scenario)
    out = []
    for _ in range(count):
        for _attempt in range(_PARAM_DRAWS):
            u = rng.random(pos.size + 1)
            p[:] = p0
            p[pos] = p0[pos] * (0.7 + (1.3 - 0.7) * u[:-1])
            p[ts_index] = 10 ** (-5.0 + (-3.0 - -5.0) * u[-1])
            evaluate()
            if np.all(pg > 0):
                break
        else:
            raise ValueError(f"random_points: no valid parameter vector in {_PARAM_DRAWS} draws around the defaults")
        r = lows + (highs - lows) * rng.random(lows.size)
        t = float(r[0])
        qd = (np.array(ref.at(t)) if ref.sampled else
              np.array([ref.offsets[i] + sum(s.amplitude * np.sin(s.frequency * t + s.phase) for s in ref.terms[i])
                        for i in range(n)]))
        q = qd + r[1:1 + n] * p[ka]
        dq = r[1 + n:1 + 2 * n]
        qm = q + r[1 + 2 * n:1 + 3 * n]
        dqm = dq + r[1 + 3 * n:1 + 4 * n]
        y = measured(t, np.concatenate([q, dq, qm, dqm]))
        out.append((t, y, r[1 + 4 * n:].copy(), p.copy()))
    return out


def pointwise_checks(controller: Controller, scenario: ScenarioParams, build: ModuleBuild, *,
                     count: int = 10_000, seed: int = POINTWISE_SEED) -> list[Comparison]:
    """The C step (ctypes API, and casadi.external kernel) against the CasADi Function."""
    f = controller.step_function()
    ext = build.built.external("step")
    m = build.module
    pts = random_points(controller, scenario, count, seed)
    c_tau, c_x = [], []
    for t, y, xs, p in pts:           # the C API one call at a time, as a user's loop calls it
        u, xn = m.step(t, y, xs, p)
        c_tau.append(u)
        c_x.append(xn)
    # CasADi's Function and the casadi.external kernel over all points in one call each (map):
    # the same evaluations as one call per point, without 10,000 Python round trips.
    cols = [np.array([np.atleast_1d(pt[k]) for pt in pts], dtype=float).T for k in range(4)]
    ref_tau, ref_x = (np.asarray(v).T for v in f.map(len(pts))(*cols)[:2])
    e_tau, e_x = (np.asarray(v).T for v in ext.map(len(pts))(*cols)[:2])
    method = f"{count} seeded random (t, y, xs, p), seed {seed}, inside the operating region"
    return [
        _rowwise("pointwise torque: C API (ctypes) vs CasADi", method, np.array(c_tau), ref_tau),
        _rowwise("pointwise next state: C API (ctypes) vs CasADi", method, np.array(c_x), ref_x),
        _rowwise("pointwise torque: casadi.external kernel vs CasADi", method, np.array(e_tau), ref_tau),
        _rowwise("pointwise next state: casadi.external kernel vs CasADi", method, np.array(e_x), ref_x),
    ]


def _rowwise(name: str, method: str, actual: np.ndarray, reference: np.ndarray) -> Comparison:
    """Relative error per point (normwise over the point's vector: max |a - r| / max |r| of
    the row, as :func:`compare_arrays` on that row); the worst over the points, and the
    largest ulp distance of any entry.  Vectorised over the points."""
    a = np.asarray(actual, dtype=float)
    r = np.asarray(reference, dtype=float)
    diff = np.abs(a - r)
    scale = np.abs(r).max(axis=1)
    dmax = diff.max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(scale > 0, dmax / np.where(scale > 0, scale, 1.0), np.where(dmax == 0, 0.0, np.inf))
    worst = float(rel.max())
    passed = bool(np.all(np.isfinite(a)) and np.all(np.isfinite(r)) and worst <= POINTWISE_RTOL)
    return Comparison(name=name, method=method + "; relative per point, normwise", max_abs=float(diff.max()),
                      max_rel=worst, max_ulp=float(ulp_distance(a.ravel(), r.ravel()).max()),
                      tolerance=POINTWISE_RTOL, passed=passed)


#: Samples of the CasADi-driven loop per ``mapaccum`` call (bounds its memory).
_VM_BLOCK = 10_000


def _demo_signals(table: dict[str, np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """(y (rows, 4n), tau (rows, n)) of a demo table."""
    y = np.column_stack([table[f"{s}{i + 1}"] for s in ("q", "dq", "qm", "dqm") for i in range(n)])
    return y, np.column_stack([table[f"tau{i + 1}"] for i in range(n)])


def _casadi_blocks(controller: Controller, scenario: ScenarioParams, build: ModuleBuild, Ts: float,
                   samples: int) -> Iterator[SampledTrace]:
    """The same loop in CasADi's virtual machine, :data:`_VM_BLOCK` samples at a time: the
    controller step (its SX Function, no generated code) and the demo's own compiled plant
    kernel (``casadi.external``, so that both loops integrate the plant with the same
    arithmetic), chained by ``mapaccum``; t = 0, Ts, ..., (samples - 1) Ts."""
    n = scenario.n
    px = module_prefix(controller)
    src = build.built.source_dir
    plant_lib = build_library([src / f"{px}_plant.c"], build.make_dir / f"lib{px}_plant.so", flags=MODULE_FLAGS)
    plant = ca.external(f"{px}_plant_step", str(plant_lib.resolve()))
    sub = plant_substeps(Ts)
    h = Ts / sub                                         # as the demo computes them
    p = ca.DM(controller_params(controller, Ts))
    step = controller.step_function()
    x = ca.MX.sym("x", 4 * n + controller.sampled_state_size)
    t = ca.MX.sym("t")
    y, xs = x[:4 * n], x[4 * n:]
    # a runtime reference is the scenario's, as the demo feeds it
    measured = ca.vertcat(y, *build_reference(scenario.reference)(t)) if controller.reference_inputs else y
    out = step(t, measured, xs, p)
    tau, xs_next = out[0], out[1]
    y_next = y
    for j in range(sub):
        y_next = plant(y_next, tau, t + float(j) * h, h)
    sample = ca.Function("fjrm_sample_vm", [x, t], [ca.vertcat(y_next, xs_next), tau])
    y0 = np.array(scenario.initial.vector)
    m0 = controller_measurement(controller, scenario)(0.0, y0)
    state = np.concatenate([y0, np.asarray(controller.parametric.init_sampled(0.0, m0, p)).ravel()])
    chained: dict[int, ca.Function] = {}
    for a in range(0, samples, _VM_BLOCK):
        m = min(_VM_BLOCK, samples - a)
        if m not in chained:      # built once per block length (0.6 s each: not inside the loop);
            # the one sample at T after whole blocks is the sample Function itself
            chained[m] = sample if m == 1 else sample.mapaccum("fjrm_sample_vm_acc", m)
        ts = np.arange(a, a + m) * Ts
        xs_out, tau_out = (np.asarray(v) for v in chained[m](state, ts[None, :]))
        ys = np.concatenate([state[:4 * n, None], xs_out[:4 * n, :-1]], axis=1).T
        state = xs_out[:, -1]
        yield SampledTrace(t=ts, y=ys, tau=tau_out.T)


def _stopped(px: str, run: DemoRun) -> Comparison:
    """The failed record of a demo that stopped before T: where and why (its stderr line)."""
    why = run.stderr.strip().splitlines()[-1] if run.stderr.strip() else f"exit status {run.status}"
    return Comparison(name="closed loop: the C demo ran to T", method=f"{px}_demo stopped (exit {run.status}) after "
                      f"t = {run.t_end:.6g} s: {why}; the records above compare the part that ran",
                      max_abs=float("nan"), max_rel=float("nan"), max_ulp=float("nan"), tolerance=0.0, passed=False)


def closed_loop_checks(controller: Controller, scenario: ScenarioParams, build: ModuleBuild, *,
                       Ts: float = DEFAULT_TS) -> list[Comparison]:
    """C-driven vs CasADi-driven sampled-data loop, and the standalone C demo's CSV.

    The loop over the scenario horizon, every sample, t = 0 to T: driven in compiled C (the
    module's demo program at every sample: plant RK4 sub-steps and the C API step) and in
    CasADi's virtual machine (:func:`_casadi_blocks`); and the demo as a user runs it (a row
    per millisecond) against the same CasADi rows.  The three streams are read in step, a block
    at a time, and compared by :class:`~verification.compare.RunningComparison`: memory does not
    grow with T (docs/reliability.md)."""
    par = controller.parametric
    if par.defaults[par.params.slice("Ts").start] != Ts:
        raise ValueError(f"closed_loop_checks: the module's default Ts is not {Ts} (the demo runs its defaults)")
    n = scenario.n
    px = module_prefix(controller)
    samples = int(round(scenario.T / Ts)) + 1           # t = 0, Ts, ..., T: the demo steps once more at T
    every = max(1, math.floor(1e-3 / Ts + 0.5))         # as the demo computes it
    method = (f"sampled-data loop, Ts = {Ts:g} s, T = {scenario.T:g} s, plant RK4 between samples, every sample: "
              "the C API step driven in compiled C (the module's demo) against the CasADi step in CasADi's "
              "virtual machine (mapaccum, with the demo's plant kernel); relative to each signal's largest magnitude")
    demo_method = method + f"; demo CSV rows every {every} samples ({(samples - 1) // every + 1} rows)"
    loop = [RunningComparison(f"closed loop {label}: C API vs CasADi step", method, rtol=LOOP_RTOL)
            for label in ("q", "qm", "tau")]
    demo = [RunningComparison(f"demo CSV {label}: C demo vs CasADi step", demo_method, rtol=LOOP_RTOL)
            for label in ("q", "qm", "tau")]
    demo_e = RunningComparison("demo CSV e: C demo vs q - q_d(t) of the CasADi loop", demo_method, rtol=LOOP_RTOL)
    reference = build_reference(scenario.reference)
    exe = build.make_dir / f"{px}_demo"
    seen = rows = extra = extra_rows = 0
    with DemoRun(exe, scenario.T, every=1) as c_run, DemoRun(exe, scenario.T) as d_run:
        c_blocks, d_blocks = c_run.blocks(_VM_BLOCK), d_run.blocks(_VM_BLOCK)
        pending: dict[str, np.ndarray] | None = None
        for ref in _casadi_blocks(controller, scenario, build, Ts, samples):
            block = next(c_blocks, None)
            if block is None:
                break
            if len(block["t"]) < len(ref.t):          # the C demo stopped in this block: its part only
                ref = SampledTrace(t=ref.t[:len(block["t"])], y=ref.y[:len(block["t"])], tau=ref.tau[:len(block["t"])])
            y, tau = _demo_signals(block, n)
            for rec, a, r in zip(loop, (y[:, :n], y[:, 2 * n:3 * n], tau),
                                 (ref.y[:, :n], ref.y[:, 2 * n:3 * n], ref.tau)):
                rec.update(a, r)
            # the demo's rows are the samples k = 0, every, 2 every, ...: those in this block
            picked = np.arange(-seen % every, len(ref.t), every)
            seen += len(ref.t)
            ref_y, ref_tau, ref_t = ref.y[picked], ref.tau[picked], ref.t[picked]
            while len(ref_t):
                if pending is None or not len(pending["t"]):
                    pending = next(d_blocks, None)
                    if pending is None:
                        break
                k = min(len(ref_t), len(pending["t"]))
                part = {name: v[:k] for name, v in pending.items()}
                pending = {name: v[k:] for name, v in pending.items()}
                dy, dtau = _demo_signals(part, n)
                for rec, a, r in zip(demo, (dy[:, :n], dy[:, 2 * n:3 * n], dtau),
                                     (ref_y[:k, :n], ref_y[:k, 2 * n:3 * n], ref_tau[:k])):
                    rec.update(a, r)
                qd = np.asarray(reference.map(k)(part["t"][None, :])[0]).T
                demo_e.update(np.column_stack([part[f"e{i + 1}"] for i in range(n)]), ref_y[:k, :n] - qd)
                rows += k
                ref_y, ref_tau, ref_t = ref_y[k:], ref_tau[k:], ref_t[k:]
        # the demos to their end (their statuses), counting what they printed past the CasADi loop
        extra = sum(len(b["t"]) for b in c_blocks)
        extra_rows = sum(len(b["t"]) for b in d_blocks) + (len(pending["t"]) if pending is not None else 0)
    for run in (c_run, d_run):
        if run.status != 0:
            # the controller's own loop stopped (its guard: the constraint; a non-finite value):
            # the comparisons hold for the part that ran, and one failed record says where it stopped
            return [r.result() for r in loop] + [r.result() for r in demo] + [demo_e.result(), _stopped(px, run)]
    if loop[0].count != samples or extra:
        raise RuntimeError(f"demo printed {loop[0].count + extra} samples, expected {samples}")
    expected_rows = (samples - 1) // every + 1          # t = 0, 1 ms, ..., T
    if rows + extra_rows != expected_rows:
        raise RuntimeError(f"demo printed {rows + extra_rows} rows, expected {expected_rows}")
    return [r.result() for r in loop] + [r.result() for r in demo] + [demo_e.result()]


def sampled_vs_continuous_check(controller: Controller, scenario: ScenarioParams, *, Ts: float = DEFAULT_TS,
                                cache_dir: Path | None = None) -> Comparison:
    """tail_max_abs_e of the sampled-data run at Ts against the continuous-time simulation (both
    simulators give a runtime-reference controller the scenario's reference)."""
    stop = stops_at_constraint(controller.name.removesuffix("_mutant"))     # a baseline without a barrier runs on past ka
    cont = Simulator(scenario, controller, cache_dir=cache_dir).run(stop_at_constraint=stop).metrics.tail_max_abs_e
    samp = SampledDataSimulator(scenario, controller, Ts, cache_dir=cache_dir).run(
        stop_at_constraint=stop).metrics.tail_max_abs_e
    a, r = np.array(samp), np.array(cont)
    rel = float(np.max(np.abs(a - r) / r))
    passed = rel <= SAMPLED_VS_CONTINUOUS
    method = (f"T = {scenario.T:g} s, continuous RK4 dt = {scenario.dt:g} s; per joint |sampled - continuous|"
              f" / continuous; sampled {', '.join(f'{v:.4e}' for v in a)} rad, continuous "
              f"{', '.join(f'{v:.4e}' for v in r)} rad")
    if not passed:      # not a code fault: the gains behave otherwise at this Ts (a new user's tuned arm)
        method += ("; the controller at this Ts is not the continuous one its gains were chosen in: "
                   "'fjrm-cg tune --sampled' tunes them in the sampled-data loop (docs/robot.md \"Tuning\")")
    return Comparison(
        name=f"sampled-data (Ts = {Ts:g} s) vs continuous tail_max_abs_e", method=method,
        max_abs=float(np.max(np.abs(a - r))), max_rel=rel, max_ulp=float("nan"),
        tolerance=SAMPLED_VS_CONTINUOUS, passed=passed)


def run_crosscheck(controller: Controller, scenario: ScenarioParams, *, work: Path | None = None,
                   count: int = 10_000, cache_dir: Path | None = None, reporter: Reporter = SILENT,
                   full_horizon: float = 10.0) -> list[Comparison]:
    """Every check, in order: pointwise, closed loop and demo, sampled vs continuous."""
    if scenario.Ts > scenario.T:
        raise ParameterError(f"crosscheck: Ts = {scenario.Ts:g} s: must be <= T = {scenario.T:g} s (the closed-loop "
                             "check runs whole samples)")
    with tempfile.TemporaryDirectory() as tmp:
        stages = Stages(reporter, "crosscheck stages", 4)
        stages.begin("generating and compiling the C module")
        build = prepare_module(controller, scenario, Path(work) if work is not None else Path(tmp))
        stages.begin(f"{count} seeded points through the C API and casadi.external")
        records = pointwise_checks(controller, scenario, build, count=count)
        stages.begin(f"closed loops over {scenario.T:g} s (C API, CasADi, the C demo)")
        records += closed_loop_checks(controller, scenario, build, Ts=scenario.Ts)
        # The 10% criterion is about a full run's tail (``full_horizon``, 10 s by default:
        # the Section 4 horizon), whatever horizon the loop checks use.
        stages.begin(f"sampled-data against continuous, T = {full_horizon:g} s")
        full = dataclasses.replace(scenario, T=full_horizon)
        try:
            records.append(sampled_vs_continuous_check(controller, full, Ts=scenario.Ts, cache_dir=cache_dir))
        except SimulationError as exc:      # a run that stops is a failed check, not a lost record
            records.append(Comparison(name=f"sampled-data (Ts = {scenario.Ts:g} s) vs continuous tail_max_abs_e",
                                      method=f"not compared: a run stopped: {exc}", max_abs=float("nan"),
                                      max_rel=float("nan"), max_ulp=float("nan"), tolerance=SAMPLED_VS_CONTINUOUS,
                                      passed=False))
        stages.close()
    return records
