"""The compiled loop: a step Function chained by ``mapaccum`` into chunks, generated as C,
compiled, and run chunk by chunk with every step checked (docs/getting-started.md "fjrm-cg simulate")."""

from __future__ import annotations

import copy
import math
import os
import time
from pathlib import Path
from typing import Callable, Protocol

import casadi as ca
import numpy as np

from codegen import OPT_FLAGS, STRICT_FLAGS, compile_and_load
from symbolic import Controller, ParameterError, ScenarioParams, build_reference
from symbolic.params import MAX_STEPS

from .compile_time import long_compile_notice
from .metrics import EnvelopeAccumulator, MetricsAccumulator, PartialRun, SimulationResult
from ..errors import ConstraintViolation, Divergence, SimulationError

__all__ = ["CompiledLoop", "LoopRunner", "StepInputs", "RECORD_PERIOD", "default_cache_dir"]

#: gcc flags of the simulator libraries: the strict warnings and -O3.  Measured on the 7-joint
#: Panda's 10 s loop (field called four times per step): -O1 compiles in half the time of -O3
#: (4.2 vs 8.0 s) but runs 1.8x slower (3.4 vs 1.9 s), -O2 sits between; -march=native gave
#: nothing measurable and would tie a cached library to one CPU.
SIM_FLAGS = STRICT_FLAGS + OPT_FLAGS
#: Period of the recorded trajectory rows [s] (one row per millisecond).
RECORD_PERIOD = 1e-3
#: Steps in one compiled block at most: bounds the generated code's work arrays whatever dt.
MAX_BLOCK = 1000
#: Recorded rows (t, y, tau: 1 + 5n doubles each) of one run at most [bytes].
MAX_RECORD_BYTES = 4e9


#: Recorded rows whose reference is evaluated at a time.
_REFERENCE_BLOCK = 50_000


def _largest_divisor(k: int, at_most: int) -> int:
    return max(d for d in range(1, at_most + 1) if k % d == 0)


def default_cache_dir() -> Path:
    """Where compiled simulators are cached: ``$FJRM_CG_CACHE`` or ``~/.cache/fjrm-cg``."""
    env = os.environ.get("FJRM_CG_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fjrm-cg"


class StepInputs(Protocol):
    """A per-step input sequence of a compiled loop (the sampled-data loop's noise draws):
    ``size`` entries per step, a pure function of the step index."""

    size: int

    def rows(self, k: int, m: int) -> np.ndarray:
        """The inputs of steps k, ..., k + m - 1: an array (size, m)."""


def _state_name(index: int, n: int, controller: Controller) -> tuple[str, int | None]:
    if index < 4 * n:
        return ("q", "dq", "qm", "dqm")[index // n], index % n + 1
    k = index - 4 * n
    start = 0
    for name, size in controller.layout.blocks:
        if k < start + size:
            return f"xi.{name}[{k - start}]", None
        start += size
    return f"xi[{k}]", None


class CompiledLoop:
    """Runs a step Function ``(x, t) -> (x_next, [e; de; tau])`` as compiled C, in chunks.

    One compiled call runs ``chunk_steps`` steps and returns the monitor
    [e; de; tau; sum(x_next)] of every step (so every step is checked) but the full state
    only once per millisecond (so little data crosses into Python).
    """

    def __init__(self, scenario: ScenarioParams, controller: Controller, step: ca.Function, *,
                 dt: float, x0: np.ndarray, library: str, cache_dir: Path | str | None,
                 chunk_steps: int, params: np.ndarray | None = None, inputs: StepInputs | None = None) -> None:
        """``step`` is ``(x, t) -> (x_next, mon)`` or, with ``params``, ``(x, t, p) -> ...``;
        p is then a runtime input of the compiled code (one library serves every p).  With
        ``inputs`` (and ``params``) it is ``(x, t, w, p) -> ...``: w (``inputs.size``,) is the
        step's entry of the sequence, passed to the compiled chunk column by column."""
        if inputs is not None and params is None:
            raise ValueError("a loop with per-step inputs needs params")
        if controller.n != scenario.n:
            raise ValueError(f"controller has {controller.n} joints, scenario has {scenario.n}")
        if chunk_steps < 1:
            raise ValueError(f"chunk_steps = {chunk_steps}: must be >= 1")
        self.scenario = scenario
        self.controller = controller
        self.dt = dt
        if not (math.isfinite(dt) and dt > 0 and scenario.T / dt <= MAX_STEPS):
            raise ParameterError(f"step {dt:g} s over T = {scenario.T:g} s: {scenario.T / dt:.3g} steps, at most "
                                 f"{MAX_STEPS:.0e} allowed (docs/reliability.md)")
        self.steps = int(round(scenario.T / dt))
        self._x0 = np.asarray(x0, dtype=float)
        self._reference = build_reference(scenario.reference)
        self.stride = max(1, int(round(RECORD_PERIOD / dt)))
        # A compiled block is at most MAX_BLOCK steps (its work arrays grow with it): one
        # recording stride, or, for a stride longer than that, its largest divisor that fits,
        # so every recorded step still starts a block.
        self.block = self.stride if self.stride <= MAX_BLOCK else _largest_divisor(self.stride, MAX_BLOCK)
        blocks = max(1, chunk_steps // self.stride) if self.block == self.stride else 1
        self.chunk_steps = blocks * self.block
        rows = self.steps // self.stride + 1
        need = rows * (1 + 5 * scenario.n) * 8
        if need > MAX_RECORD_BYTES:
            raise ParameterError(f"T = {scenario.T:g} s at dt = {dt:g} s records {rows} rows ({need / 1e9:.3g} GB), "
                                 f"more than the {MAX_RECORD_BYTES / 1e9:g} GB allowed (docs/reliability.md); "
                                 "lower T")
        self.nx = step.size1_in(0)
        # Without parameters a 1-entry dummy keeps every signature the same (CasADi's code for
        # an empty input does not compile with -Werror).
        self._p = np.zeros(1) if params is None else np.asarray(params, dtype=float)
        self._inputs = inputs
        # An MX step (one that calls an SX field: symbolic.closed_loop.build_rk4_step_calls) is
        # wrapped in MX, so that its calls stay calls; SX symbols would inline it whole.
        sym = ca.MX if step.is_a("MXFunction") else ca.SX
        x = sym.sym("x", self.nx)
        t = sym.sym("t")
        p = sym.sym("p", self._p.size)
        # the per-step inputs w sit between t and p (none: the signatures of before, unchanged)
        nw = 0 if inputs is None else inputs.size
        w = [sym.sym("w", nw)] if nw else []
        x_next, mon = step(x, t) if params is None else step(x, t, *w, p)
        # A non-finite entry anywhere in x_next makes its sum non-finite.
        full = ca.Function("fjrm_sim_step", [x, t, *w, p], [x_next, ca.vertcat(mon, ca.sum1(x_next))],
                           ["x", "t", *(["w"] if nw else []), "p"], ["x_next", "mon"])
        xb = ca.MX.sym("x", self.nx)
        tb = ca.MX.sym("t", 1, self.block)
        wb = [ca.MX.sym("w", nw, self.block)] if nw else []
        pb = ca.MX.sym("p", self._p.size)
        xs_b, mon_b = full.mapaccum("fjrm_sim_block_acc", self.block)(xb, tb, *wb, pb)
        block = ca.Function("fjrm_sim_block", [xb, tb, *wb, pb], [xs_b[:, -1], mon_b],
                            ["x", "t", *(["w"] if nw else []), "p"], ["x_end", "mon"])
        xc = ca.MX.sym("x0", self.nx)
        tc = ca.MX.sym("t", 1, self.chunk_steps)
        wc = [ca.MX.sym("w", nw, self.chunk_steps)] if nw else []
        pc = ca.MX.sym("p", self._p.size)
        chunk = ca.Function("fjrm_sim_chunk", [xc, tc, *wc, pc],
                            block.mapaccum("fjrm_sim_acc", blocks)(xc, tc, *wc, pc),
                            ["x0", "t", *(["w"] if nw else []), "p"], ["x_rec", "mon"])
        started = time.perf_counter()
        # a long build is announced just before it, never when the library is cached
        lib, loaded = compile_and_load([chunk, full], cache_dir if cache_dir is not None else default_cache_dir(),
                                       library, flags=SIM_FLAGS, notice=long_compile_notice(scenario.n))
        self.compile_s = time.perf_counter() - started
        self._chunk = loaded["fjrm_sim_chunk"]
        self._step = loaded["fjrm_sim_step"]
        self.library = lib

    def rebound(self, scenario: ScenarioParams, params: np.ndarray, *, x0: np.ndarray | None = None,
                inputs: StepInputs | None = None) -> "CompiledLoop":
        """The same compiled loop for another scenario that differs only in the runtime inputs
        ``params`` (same structure, T, dt, reference and initial state: checked), without
        building or loading anything again (Monte Carlo batches); ``x0`` replaces the initial
        closed-loop state (its controller part depends on runtime gains), ``inputs`` the
        per-step input sequence (of the same size)."""
        same = (scenario.T == self.scenario.T and scenario.dt == self.scenario.dt and scenario.n == self.scenario.n
                and scenario.reference == self.scenario.reference and scenario.initial == self.scenario.initial)
        p = np.asarray(params, dtype=float)
        if not same or p.shape != self._p.shape:
            raise ValueError("rebound: the scenario differs in more than the loop's runtime inputs")
        out = copy.copy(self)
        out.scenario = scenario
        out._p = p
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != self._x0.shape:
                raise ValueError(f"rebound: x0 has shape {x0.shape}, expected {self._x0.shape}")
            out._x0 = x0
        if inputs is not None:
            if self._inputs is None or inputs.size != self._inputs.size:
                raise ValueError("rebound: the per-step inputs differ in size from the loop's")
            out._inputs = inputs
        return out

    def _w(self, k: int, m: int = 1) -> list[np.ndarray]:
        """The per-step inputs of steps k .. k + m - 1 as the step's argument list ([] without)."""
        if self._inputs is None:
            return []
        w = np.asarray(self._inputs.rows(k, m), dtype=float)
        return [w[:, 0] if m == 1 else w]

    def step_once(self, x: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """One compiled step from state ``x`` (nx,) at step k (t = k dt): (x_next (nx,), mon
        [e; de; tau; sum(x_next)] (3n + 1,))."""
        out = self._step(x, k * self.dt, *self._w(k), self._p)
        return np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()

    def _reference_rows(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q_d and dq_d (rows, n) at the recorded times, evaluated in blocks (bounded memory)."""
        n = self.scenario.n
        qd, dqd = np.empty((t.size, n)), np.empty((t.size, n))
        block = max(1, min(t.size, _REFERENCE_BLOCK))
        f = self._reference.map(block)
        for a in range(0, t.size, block):
            tt = t[a:a + block]
            padded = np.concatenate([tt, np.full(block - tt.size, tt[-1])])
            out = f(padded[None, :])
            qd[a:a + tt.size] = np.asarray(out[0]).T[:tt.size]
            dqd[a:a + tt.size] = np.asarray(out[1]).T[:tt.size]
        return qd, dqd

    def initial_state(self) -> np.ndarray:
        """x0 = [y0; xi0]."""
        return self._x0.copy()

    def _nonfinite_state(self, x_start: np.ndarray, k_start: int, count: int) -> tuple[str, int | None]:
        """Replay ``count`` steps from ``x_start`` and name the first non-finite state entry."""
        x = x_start
        for k in range(k_start, k_start + count):
            x = np.asarray(self._step(x, k * self.dt, *self._w(k), self._p)[0]).ravel()
            bad = ~np.isfinite(x)
            if bad.any():
                return _state_name(int(np.argmax(bad)), self.scenario.n, self.controller)
        return "x", None

    def _check(self, t: np.ndarray, mon: np.ndarray, x_start: np.ndarray, k_start: int,
               stop_at_constraint: bool) -> bool:
        """Raise at the earliest failure in a chunk; return whether the constraint held.

        ``mon[:, j]`` is [e; de; tau] at t[j] and sum(x) at t[j] + dt.  Failures: a
        non-finite entry (:class:`Divergence`), and, if ``stop_at_constraint``,
        |e_i| >= ka_i (:class:`ConstraintViolation`).
        """
        n = self.scenario.n
        dt = self.dt
        events: list[tuple[float, SimulationError]] = []
        bad = ~np.isfinite(mon[:3 * n])
        if bad.any():
            col = int(np.argmax(bad.any(axis=0)))
            row = int(np.argmax(bad[:, col]))
            what = ("e", "de", "tau")[row // n]
            tt = float(t[col])
            events.append((tt, Divergence(
                f"run diverged: {what} of joint {row % n + 1} is non-finite at t = {tt:.6g} s",
                time=tt, joint=row % n + 1, kind="non-finite")))
        if mon.shape[0] > 3 * n:
            bad = ~np.isfinite(mon[3 * n])
            if bad.any():
                col = int(np.argmax(bad))
                tt = float(t[col] + dt)
                name, joint = self._nonfinite_state(x_start, k_start, col + 1)
                where = f" of joint {joint}" if joint is not None else ""
                events.append((tt, Divergence(
                    f"run diverged: state {name}{where} is non-finite at t = {tt:.6g} s",
                    time=tt, joint=joint, kind="non-finite")))
        ka = np.array(self.scenario.gains.ka)[:, None]
        over = np.abs(mon[:n]) >= ka
        held = not over.any()
        if not held and stop_at_constraint:
            col = int(np.argmax(over.any(axis=0)))
            joint = int(np.argmax(over[:, col])) + 1
            e = float(mon[joint - 1, col])
            tt = float(t[col])
            events.append((tt, ConstraintViolation(
                f"output constraint violated: |e_{joint}| = {abs(e):.6g} rad reached "
                f"ka_{joint} = {ka[joint - 1, 0]:g} rad at t = {tt:.6g} s",
                time=tt, joint=joint, kind="constraint")))
        if events:
            raise min(events, key=lambda ev: ev[0])[1]
        return held

    def run(self, *, progress: Callable[[float, float], None] | None = None,
            stop_at_constraint: bool = True, record_xi: bool = False) -> SimulationResult:
        """Integrate from t = 0 to T.

        Parameters
        ----------
        progress : callable(t, T), optional
            Called after every compiled chunk with the simulated time reached.
        stop_at_constraint : bool
            Raise :class:`ConstraintViolation` when |e_i| reaches ka_i (default); otherwise
            record ``constraint_held = False`` and go on.
        record_xi : bool
            Also keep the controller state at every recorded row (``result.xi``; by default
            None: it is most of the memory of a long run).

        Raises
        ------
        ConstraintViolation, Divergence
        """
        sc = self.scenario
        n = sc.n
        dt = self.dt
        steps = self.steps
        acc = MetricsAccumulator(n, 0.5 * sc.T, limit=sc.torque_limit, dt=dt)
        t_end = steps * dt
        env = EnvelopeAccumulator(n, 0.0, t_end)
        tail_env = EnvelopeAccumulator(n, 0.5 * sc.T, t_end)
        held = True
        x = self.initial_state()
        # Rows every `stride` steps, t = 0 and t = steps * dt included, preallocated: memory
        # is what is kept (t, y, tau; xi only when asked), not what is stepped.
        rows = steps // self.stride + 1
        rec_t = np.empty(rows)
        rec_y = np.empty((rows, 4 * n))
        rec_tau = np.empty((rows, n))
        rec_xi = np.empty((rows, self.nx - 4 * n)) if record_xi else None
        r = 0

        def record(k_at: np.ndarray, states: np.ndarray, taus: np.ndarray) -> None:
            nonlocal r
            keep = k_at % self.stride == 0
            m = int(keep.sum())
            if m:
                rec_t[r:r + m] = k_at[keep] * dt
                rec_y[r:r + m] = states[:4 * n, keep].T
                rec_tau[r:r + m] = taus[:, keep].T
                if rec_xi is not None:
                    rec_xi[r:r + m] = states[4 * n:, keep].T
                r += m

        started = time.perf_counter()
        call = _ChunkCall(self._chunk, self._p, inputs=self._inputs is not None)
        k = 0
        try:
            while k < steps:
                if steps - k >= self.chunk_steps:
                    m = self.chunk_steps
                    t = (k + np.arange(m)) * dt
                    x_rec, mon = call(x, t, *self._w(k, m))
                    # the states that start each block: x, then every block's end but the last;
                    # recorded before the check, so that a failed run keeps its rows up to the failure
                    starts = np.concatenate([x[:, None], x_rec[:, :-1]], axis=1)
                    offsets = np.arange(starts.shape[1]) * self.block
                    record(k + offsets, starts, mon[2 * n:3 * n, offsets])
                    held &= self._check(t, mon, x, k, stop_at_constraint)
                    x_next = x_rec[:, -1].copy()      # x_rec is overwritten by the next call
                else:
                    m = 1
                    t = np.array([k * dt])
                    x_next, mon = self._step(x, t[0], *self._w(k), self._p)
                    x_next, mon = np.asarray(x_next).ravel(), np.asarray(mon)
                    record(np.array([k]), x[:, None], mon[2 * n:3 * n])
                    held &= self._check(t, mon, x, k, stop_at_constraint)
                acc.add(t, mon[:n], mon[n:2 * n], mon[2 * n:3 * n])
                env.add(t, mon[:3 * n])
                tail_env.add(t, mon[:3 * n])
                x = x_next
                k += m
                if progress is not None and (m > 1 or k == steps):
                    progress(k * dt, sc.T)
            # Final sample at t = steps * dt.
            mon_end = np.asarray(self._step(x, t_end, *self._w(steps), self._p)[1]).reshape(-1, 1)[:3 * n]
            record(np.array([steps]), x[:, None], mon_end[2 * n:])
            held &= self._check(np.array([t_end]), mon_end, x, steps, stop_at_constraint)
            acc.add(np.array([t_end]), mon_end[:n], mon_end[n:2 * n], mon_end[2 * n:])
            env.add(np.array([t_end]), mon_end)
            tail_env.add(np.array([t_end]), mon_end)
        except SimulationError as exc:
            # the rows up to the failure, for the user to see it (issue 30 item 6: a failed
            # simulate wrote nothing to diagnose)
            keep = rec_t[:r] <= exc.time
            t_rows = rec_t[:r][keep]
            qd, dqd = self._reference_rows(t_rows)
            exc.partial = PartialRun(scenario=sc, controller=self.controller.name, t=t_rows, y=rec_y[:r][keep],
                                     qd=qd, dqd=dqd, tau=rec_tau[:r][keep],
                                     xi=rec_xi[:r][keep] if rec_xi is not None else None)
            raise
        wall = time.perf_counter() - started

        rec_t, rec_y, rec_tau = rec_t[:r], rec_y[:r], rec_tau[:r]
        qd, dqd = self._reference_rows(rec_t)
        metrics = acc.metrics(constraint_held=held, steps=steps, dt=dt, T=sc.T, wall_s=wall, compile_s=self.compile_s)
        return SimulationResult(
            scenario=sc, controller=self.controller.name, t=rec_t, y=rec_y, qd=qd, dqd=dqd, tau=rec_tau,
            xi=rec_xi[:r] if rec_xi is not None else None, metrics=metrics, envelope=env.result(),
            tail_envelope=tail_env.result())


class _ChunkCall:
    """One run's calls of the compiled chunk through a CasADi function buffer: inputs and
    outputs are numpy arrays the compiled code reads and writes in place.

    A plain call converts each output DM to numpy through a Python list of its entries; for a
    7-joint arm (679 states) that was a third of the run.  One buffer per run, so that runs of
    one loop (``rebound`` copies) in several threads do not share memory.
    """

    def __init__(self, chunk: ca.Function, p: np.ndarray, *, inputs: bool = False) -> None:
        self._buf, self._trigger = chunk.buffer()
        self._x = np.empty(chunk.nnz_in(0))
        self._t = np.empty(chunk.nnz_in(1))
        # the per-step inputs (size, steps), column-major: held as their transpose (C order)
        self._w = np.empty((chunk.size2_in(2), chunk.size1_in(2))) if inputs else None
        self._p = np.array(p, dtype=float).ravel()
        # column-major outputs, held as their transposes (C order)
        self._x_rec = np.empty((chunk.size2_out(0), chunk.size1_out(0)))
        self._mon = np.empty((chunk.size2_out(1), chunk.size1_out(1)))
        args = (self._x, self._t, self._p) if self._w is None else (self._x, self._t, self._w, self._p)
        for k, a in enumerate(args):
            self._buf.set_arg(k, memoryview(a))
        self._buf.set_res(0, memoryview(self._x_rec))
        self._buf.set_res(1, memoryview(self._mon))

    def __call__(self, x: np.ndarray, t: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(x_rec, mon) of the chunk from ``x`` at the times ``t`` (with the per-step inputs
        ``w`` (size, steps) of a loop that has them): x_rec a view overwritten by the next
        call, mon a C-ordered copy (the layout the metrics were always summed in)."""
        self._x[:] = x
        self._t[:] = t
        if self._w is not None:
            self._w[:] = np.asarray(w).T
        self._trigger()
        return self._x_rec.T, np.ascontiguousarray(self._mon.T)


class LoopRunner:
    """What a simulator that holds a :class:`CompiledLoop` (``self.loop``) offers: the
    controller, the compile time, the library, and :meth:`run`."""

    loop: CompiledLoop

    @property
    def controller(self) -> Controller:
        return self.loop.controller

    @property
    def compile_s(self) -> float:
        """Code generation + compilation [s] (0 when the library was cached)."""
        return self.loop.compile_s

    @property
    def library(self) -> Path:
        """The compiled library (shared by runs that differ only in runtime inputs)."""
        return self.loop.library

    def run(self, *, progress: Callable[[float, float], None] | None = None,
            stop_at_constraint: bool = True, record_xi: bool = False) -> SimulationResult:
        """Integrate from t = 0 to T (:meth:`CompiledLoop.run`)."""
        return self.loop.run(progress=progress, stop_at_constraint=stop_at_constraint, record_xi=record_xi)
