"""Run metrics over every integration step, accumulated chunk by chunk, and the result record
of a finished run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symbolic import ScenarioParams

__all__ = ["Metrics", "MetricsAccumulator", "SimulationResult", "PartialRun", "Envelope", "EnvelopeAccumulator",
           "result_from_rows",
           "ENVELOPE_BINS", "ENVELOPE_SIGNALS", "SETTLE_THRESHOLD", "run_metrics", "settle_times"]

#: |e_i| below this for the rest of the run counts as converged [rad].
SETTLE_THRESHOLD = 1e-3
#: |tau_i| within this relative distance of its limit counts as saturated (the saturation is
#: min/max, exact in floating point: only the comparison's own rounding needs room).
SATURATION_REL = 1e-12

#: Columns of an envelope: about one per pixel of a figure's axes (docs/study.md "Figures").
ENVELOPE_BINS = 1000
#: The signals an envelope holds, in order, n columns each.
ENVELOPE_SIGNALS = ("e", "de", "tau")


@dataclass(frozen=True)
class Envelope:
    """Min and max of e [rad], de [rad/s], tau [N m] over every integration step in each of
    ``bins`` equal time columns of [t0, t1]: what a figure needs to show every peak.

    Attributes
    ----------
    t0, t1 : the time span [s]; lo, hi : (bins, 3n), NaN where a column got no step.
    """

    t0: float
    t1: float
    lo: np.ndarray
    hi: np.ndarray

    @property
    def centres(self) -> np.ndarray:
        bins = self.lo.shape[0]
        return self.t0 + (np.arange(bins) + 0.5) * (self.t1 - self.t0) / bins

    def signal(self, name: str, joint: int) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of signal ``name`` ("e", "de", "tau") of ``joint`` (1-based)."""
        n = self.lo.shape[1] // len(ENVELOPE_SIGNALS)
        col = ENVELOPE_SIGNALS.index(name) * n + joint - 1
        return self.lo[:, col], self.hi[:, col]


class EnvelopeAccumulator:
    """Builds an ``Envelope`` chunk by chunk (steps arrive in time order)."""

    def __init__(self, n: int, t0: float, t1: float, bins: int = ENVELOPE_BINS) -> None:
        self.t0, self.t1, self.bins = t0, t1, bins
        self.lo = np.full((bins, 3 * n), np.inf)
        self.hi = np.full((bins, 3 * n), -np.inf)

    def add(self, t: np.ndarray, values: np.ndarray) -> None:
        """t (N,) increasing, values (3n, N)."""
        inside = (t >= self.t0) & (t <= self.t1)
        if not inside.any():
            return
        t, v = t[inside], values[:, inside].T
        idx = np.minimum(((t - self.t0) / (self.t1 - self.t0) * self.bins).astype(int), self.bins - 1)
        starts = np.concatenate([[0], np.flatnonzero(np.diff(idx)) + 1])     # one segment per column
        cols = idx[starts]
        self.lo[cols] = np.minimum(self.lo[cols], np.minimum.reduceat(v, starts, axis=0))
        self.hi[cols] = np.maximum(self.hi[cols], np.maximum.reduceat(v, starts, axis=0))

    def result(self) -> Envelope:
        lo, hi = self.lo.copy(), self.hi.copy()
        empty = ~np.isfinite(lo)
        lo[empty], hi[empty] = np.nan, np.nan
        return Envelope(t0=self.t0, t1=self.t1, lo=lo, hi=hi)


@dataclass(frozen=True)
class Metrics:
    """Run metrics over every integration step (per-joint tuples, joint 1 first).

    The tail is the second half of the run, t >= T/2.
    """

    max_abs_e: tuple[float, ...]        # [rad], whole run
    tail_max_abs_e: tuple[float, ...]   # [rad]
    tail_rms_e: tuple[float, ...]       # [rad]
    tail_rms_de: tuple[float, ...]      # [rad/s]
    max_abs_tau: tuple[float, ...]      # [N m]
    tail_tv_tau_per_s: tuple[float, ...]  # total variation of tau per second in the tail [N m/s]
    tail_tv_de_per_s: tuple[float, ...]   # total variation of de per second in the tail [rad/s^2]
    constraint_held: bool               # |e_i| < ka_i at every step
    steps: int
    dt: float                           # [s]
    T: float                            # [s]
    wall_s: float                       # stepping wall time, compilation excluded [s]
    compile_s: float                    # code generation + compilation (0 when cached) [s]
    max_rate_tau_per_s: tuple[float, ...] | None = None  # peak |dtau/dt| over the steps [N m/s]
    saturated_s: tuple[float, ...] | None = None        # time at the torque limit [s]; None: no limit
    tail_saturated_s: tuple[float, ...] | None = None   # of it, in the tail [s]

    def as_dict(self) -> dict:
        return {
            "status": "ok",
            "max_abs_e": list(self.max_abs_e),
            "tail_max_abs_e": list(self.tail_max_abs_e),
            "tail_rms_e": list(self.tail_rms_e),
            "tail_rms_de": list(self.tail_rms_de),
            "max_abs_tau": list(self.max_abs_tau),
            "tail_tv_tau_per_s": list(self.tail_tv_tau_per_s),
            "tail_tv_de_per_s": list(self.tail_tv_de_per_s),
            "constraint_held": self.constraint_held,
            "steps": self.steps,
            "dt": self.dt,
            "T": self.T,
            "wall_s": self.wall_s,
            "compile_s": self.compile_s,
            "max_rate_tau_per_s": None if self.max_rate_tau_per_s is None else list(self.max_rate_tau_per_s),
            "saturated_s": None if self.saturated_s is None else list(self.saturated_s),
            "tail_saturated_s": None if self.tail_saturated_s is None else list(self.tail_saturated_s),
        }


@dataclass(frozen=True)
class PartialRun:
    """A run's recorded rows; alone, those a run recorded before it stopped (a failed run's
    ``SimulationError.partial``, up to the failure's time), and the base of
    :class:`SimulationResult`, which adds the metrics and envelopes of a whole run."""

    scenario: ScenarioParams
    controller: str
    t: np.ndarray
    y: np.ndarray
    qd: np.ndarray
    dqd: np.ndarray
    tau: np.ndarray
    xi: np.ndarray | None

    @property
    def n(self) -> int:
        return self.scenario.n

    @property
    def e(self) -> np.ndarray:
        return self.y[:, :self.n] - self.qd

    @property
    def de(self) -> np.ndarray:
        return self.y[:, self.n:2 * self.n] - self.dqd


@dataclass(frozen=True)
class SimulationResult(PartialRun):
    """A finished run: trajectory rows every ``RECORD_PERIOD`` and the metrics.

    Attributes
    ----------
    t : (rows,) [s]
    y : (rows, 4n) plant state [q, dq, qm, dqm]
    qd, dqd : (rows, n) reference [rad], [rad/s]
    tau : (rows, n) torque [N m]
    xi : (rows, nx) controller state, or None (recorded only when asked: ``run(record_xi=True)``)
    envelope, tail_envelope : ``Envelope`` of e, de, tau over every step, of the whole
        run and of its second half (the figures draw these).
    """

    metrics: Metrics
    envelope: Envelope | None = None
    tail_envelope: Envelope | None = None


class MetricsAccumulator:
    """Running per-joint metrics over chunks of per-step samples.

    ``limit`` (n,) [N m] are the torque limits in force (None: unlimited), ``dt`` [s] the step:
    each step at a limit counts dt towards the time saturated."""

    def __init__(self, n: int, t_tail: float, *, limit=None, dt: float = 0.0) -> None:
        self.t_tail = t_tail
        self.limit = None if limit is None else np.asarray(limit, dtype=float)[:, None]
        self.dt = dt
        self.saturated_steps = np.zeros(n, dtype=np.int64)
        self.tail_saturated_steps = np.zeros(n, dtype=np.int64)
        self.max_rate = np.zeros(n)
        self._prev_tau: np.ndarray | None = None       # tau of the last step added (n, 1)
        self.max_e = np.zeros(n)
        self.tail_max_e = np.zeros(n)
        self.tail_sq_e = np.zeros(n)
        self.tail_sq_de = np.zeros(n)
        self.tail_count = 0
        self.max_tau = np.zeros(n)
        self.tail_tv_tau = np.zeros(n)
        self.tail_tv_de = np.zeros(n)
        self._last: tuple[np.ndarray, np.ndarray] | None = None   # (tau, de) of the last tail step

    def add(self, t: np.ndarray, e: np.ndarray, de: np.ndarray, tau: np.ndarray) -> None:
        """t (N,), e/de/tau (n, N)."""
        ae = np.abs(e)
        self.max_e = np.maximum(self.max_e, ae.max(axis=1))
        self.max_tau = np.maximum(self.max_tau, np.abs(tau).max(axis=1))
        tail = t >= self.t_tail
        with_prev = tau if self._prev_tau is None else np.concatenate([self._prev_tau, tau], axis=1)
        if with_prev.shape[1] > 1 and self.dt > 0:
            self.max_rate = np.maximum(self.max_rate, np.abs(np.diff(with_prev, axis=1)).max(axis=1) / self.dt)
        self._prev_tau = tau[:, -1:]
        if self.limit is not None:
            at = np.abs(tau) >= self.limit * (1 - SATURATION_REL)
            self.saturated_steps += at.sum(axis=1)
            self.tail_saturated_steps += at[:, tail].sum(axis=1)
        if tail.any():
            self.tail_max_e = np.maximum(self.tail_max_e, ae[:, tail].max(axis=1))
            self.tail_sq_e += (e[:, tail] ** 2).sum(axis=1)
            self.tail_sq_de += (de[:, tail] ** 2).sum(axis=1)
            self.tail_count += int(tail.sum())
            tt, dt_ = tau[:, tail], de[:, tail]
            if self._last is not None:
                tt = np.concatenate([self._last[0], tt], axis=1)
                dt_ = np.concatenate([self._last[1], dt_], axis=1)
            self.tail_tv_tau += np.abs(np.diff(tt, axis=1)).sum(axis=1)
            self.tail_tv_de += np.abs(np.diff(dt_, axis=1)).sum(axis=1)
            self._last = (tau[:, tail][:, -1:], de[:, tail][:, -1:])

    def metrics(self, *, constraint_held: bool, steps: int, dt: float, T: float, wall_s: float,
                compile_s: float) -> Metrics:
        """The :class:`Metrics` of the steps added (the tail's totals per second of the tail, T / 2)."""
        count = max(self.tail_count, 1)
        return Metrics(
            max_abs_e=tuple(self.max_e.tolist()), tail_max_abs_e=tuple(self.tail_max_e.tolist()),
            tail_rms_e=tuple(np.sqrt(self.tail_sq_e / count).tolist()),
            tail_rms_de=tuple(np.sqrt(self.tail_sq_de / count).tolist()),
            max_abs_tau=tuple(self.max_tau.tolist()),
            tail_tv_tau_per_s=tuple((self.tail_tv_tau / (0.5 * T)).tolist()),
            tail_tv_de_per_s=tuple((self.tail_tv_de / (0.5 * T)).tolist()), constraint_held=bool(constraint_held),
            steps=steps, dt=dt, T=T, wall_s=wall_s, compile_s=compile_s, **self.saturation())

    def saturation(self) -> dict:
        """The Metrics fields of the torque rate and the time saturated."""
        limited = self.limit is not None
        return {"max_rate_tau_per_s": tuple(self.max_rate.tolist()),
                "saturated_s": tuple((self.saturated_steps * self.dt).tolist()) if limited else None,
                "tail_saturated_s": tuple((self.tail_saturated_steps * self.dt).tolist()) if limited else None}


def settle_times(result: SimulationResult) -> list[float]:
    """Per joint, the time after which |e_i| stays below :data:`SETTLE_THRESHOLD` [s]
    (0 if it always did, inf if it never settles within the run)."""
    out = []
    for i in range(result.n):
        above = np.nonzero(np.abs(result.e[:, i]) >= SETTLE_THRESHOLD)[0]
        out.append(float(result.t[above[-1] + 1]) if above.size and above[-1] + 1 < result.t.size else
                   (0.0 if not above.size else float("inf")))
    return out


def run_metrics(result: SimulationResult) -> dict:
    """Per-joint metrics of one run for the comparison: the simulator's metrics plus
    convergence time, zero crossings and the sign share of the tail error."""
    m = result.metrics
    e = result.e
    tail = result.t >= 0.5 * m.T
    settle = settle_times(result)
    et = e[tail]
    crossings = [int(np.count_nonzero(np.diff(np.sign(et[:, i])) != 0)) for i in range(result.n)]
    negative = [float(np.mean(et[:, i] < 0)) for i in range(result.n)]
    return {"tail_max_abs_e": list(m.tail_max_abs_e), "tail_rms_e": list(m.tail_rms_e),
            "tail_rms_de": list(m.tail_rms_de), "max_abs_tau": list(m.max_abs_tau),
            "tail_tv_tau_per_s": list(m.tail_tv_tau_per_s), "tail_tv_de_per_s": list(m.tail_tv_de_per_s),
            "settle_time": settle, "tail_zero_crossings": crossings, "tail_negative_share": negative,
            "constraint_held": m.constraint_held, "saturated_s": m.saturated_s,
            "max_rate_tau_per_s": m.max_rate_tau_per_s}


def result_from_rows(scenario: ScenarioParams, controller: str, t: np.ndarray, y: np.ndarray, qd: np.ndarray,
                     dqd: np.ndarray, tau: np.ndarray, *, wall_s: float, compile_s: float) -> SimulationResult:
    """A run recorded as rows only (another engine's, a program's CSV), as a
    :class:`SimulationResult`: its metrics and envelopes over the rows, ``dt`` their spacing.

    Parameters
    ----------
    t : (rows,) [s], evenly spaced from 0 to the horizon.
    y : (rows, 4n) plant state [q, dq, qm, dqm]; qd, dqd : (rows, n) reference; tau : (rows, n) [N m].
    """
    n = scenario.n
    dt = float(t[1] - t[0]) if t.size > 1 else scenario.dt
    e, de = (y[:, :n] - qd).T, (y[:, n:2 * n] - dqd).T
    acc = MetricsAccumulator(n, 0.5 * scenario.T, limit=scenario.torque_limit, dt=dt)
    acc.add(t, e, de, tau.T)
    t_end = float(t[-1]) if t.size else scenario.T
    env, tail_env = EnvelopeAccumulator(n, 0.0, t_end), EnvelopeAccumulator(n, 0.5 * scenario.T, t_end)
    values = np.concatenate([e, de, tau.T], axis=0)
    env.add(t, values)
    tail_env.add(t, values)
    held = bool(np.all(np.abs(e) < np.asarray(scenario.gains.ka, dtype=float)[:, None]))
    metrics = acc.metrics(constraint_held=held, steps=int(t.size) - 1, dt=dt, T=scenario.T, wall_s=wall_s,
                          compile_s=compile_s)
    return SimulationResult(scenario=scenario, controller=controller, t=t, y=y, qd=qd, dqd=dqd, tau=tau, xi=None,
                            metrics=metrics, envelope=env.result(), tail_envelope=tail_env.result())
