"""The sensors of the sampled-data loop as they are (issue 23 item 5): encoder quantisation,
white measurement noise, a one-sample computation delay and velocities from differenced
positions (docs/deployment.md "Sensors and timing").

Simulation only: the controller does not know its sensors, so the model is a record of the
application, not of ``symbolic``.  :class:`SensorModel` is the record;
:func:`sensor_function` the measurement as a CasADi Function that the compiled sampled step
calls (:class:`fjrm_cg.run.sampled.SampledDataSimulator`); :class:`NoiseSequence` the seeded
standard-normal draws passed to the compiled chunks, a pure function of the seed and the step.

The measurement of sample k, per joint (res = 2 pi / counts, sd per signal, w standard normal):

- positions: q_k = round((q(t_k) + sd_q w) / res) res (motor side the same with its own
  encoder); without an encoder (counts None, res = 0 at run time) q(t_k) + sd_q w;
- velocities, ``velocity = "measured"``: the plant's dq(t_k) + sd_dq w (the observer's own);
  ``"differenced"``: (q_k - q_{k-1}) / Ts from the measured positions, q_{k-1} kept in the
  loop state (before the first sample: the noise-free reading of q(0) - Ts dq(0)).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symbolic import ParameterError
from symbolic.declare import COUNT, COUNTS, MAX_COUNTS, REAL, ChoiceKind, Record, param

__all__ = ["SensorModel", "sensor_variants", "SENSOR_VELOCITIES", "MAX_COUNTS", "MAX_SEED", "NOISE_BLOCK", "NoiseSequence",
           "sensor_function", "sensor_runtime_size"]

#: How the controller's velocities are obtained: the plant's (plus noise), or differenced positions.
SENSOR_VELOCITIES = ("measured", "differenced")
#: Largest noise seed (numpy's SeedSequence takes any integer >= 0; the bound keeps it a C long).
MAX_SEED = 2**63 - 1
#: Steps of noise drawn per generator: block b of the sequence comes from default_rng([seed, b]),
#: so a step's draw does not depend on how the loop is chunked.
NOISE_BLOCK = 4096




@dataclass(frozen=True, kw_only=True)
class SensorModel(Record):
    """The sensors of a sampled-data run (all defaults: the ideal sensors of before, exact and
    without delay).

    Attributes
    ----------
    counts_q, counts_qm : tuple of int (n,) or None
        Link-side and motor-side encoder counts per revolution per joint; the measured angle
        is rounded to the resolution 2 pi / counts [rad].  None: no quantisation.
    noise_q, noise_dq, noise_qm, noise_dqm : float
        Standard deviations of the white measurement noise of each signal, every joint
        [rad, rad/s, rad, rad/s]; the velocities' only with ``velocity = "measured"``.
    seed : int
        Seed of the noise (numpy ``default_rng``); the same seed gives the same run, byte for byte.
    delay : int
        Computation delay in samples: 0, or 1 (the torque computed from sample k is applied
        over sample k + 1; over the first sample the torque is 0).
    velocity : str
        ``"measured"`` (the plant's velocities, plus their noise) or ``"differenced"``
        ((q_k - q_{k-1}) / Ts of the measured positions, both sides).
    """

    counts_q: tuple[int, ...] | None = param(COUNTS, None, doc="link-side encoder counts per revolution "
                                             "(None: exact)", unit="1/rev")
    counts_qm: tuple[int, ...] | None = param(COUNTS, None, doc="motor-side encoder counts per revolution "
                                              "(None: exact)", unit="1/rev")
    noise_q: float = param(REAL, 0.0, doc="standard deviation of the noise on q", unit="rad", lower=0.0,
                           lower_strict=False)
    noise_dq: float = param(REAL, 0.0, doc="standard deviation of the noise on dq (measured velocities)",
                            unit="rad/s", lower=0.0, lower_strict=False)
    noise_qm: float = param(REAL, 0.0, doc="standard deviation of the noise on qm", unit="rad", lower=0.0,
                            lower_strict=False)
    noise_dqm: float = param(REAL, 0.0, doc="standard deviation of the noise on dqm (measured velocities)",
                             unit="rad/s", lower=0.0, lower_strict=False)
    seed: int = param(COUNT, 0, doc="seed of the noise", lower=0, lower_strict=False, upper=MAX_SEED)
    delay: int = param(COUNT, 0, doc="computation delay in samples (0 or 1)", lower=0, lower_strict=False,
                       upper=1, upper_strict=False)
    velocity: str = param(ChoiceKind(SENSOR_VELOCITIES), "measured",
                          doc="velocities: the plant's (measured) or differenced measured positions")

    def describe(self) -> str:
        """The sensors in words (the run's console line, tune's report)."""
        if self.ideal:
            return "exact measurements"
        counts = "exact positions" if self.counts_q is None else f"{self.counts_q[0]:,} counts/rev"
        return (f"{counts}, noise {self.noise_q:g} rad, {self.velocity} velocities, delay {self.delay} sample, "
                f"noise seed {self.seed}")

    def _check(self) -> None:
        if self.velocity == "differenced":
            for name in ("noise_dq", "noise_dqm"):
                if getattr(self, name) > 0:
                    raise ParameterError(f"SensorModel.{name} = {getattr(self, name)}: must be 0 with velocity = "
                                         "'differenced' (the velocities then come from the noisy positions)")

    @property
    def ideal(self) -> bool:
        """Exact, noise-free, undelayed, measured velocities: the sampled-data loop of before."""
        return (self.counts_q is None and self.counts_qm is None and not self.noisy and self.delay == 0
                and self.velocity == "measured")

    @property
    def noisy(self) -> bool:
        """Whether any signal has noise."""
        return any(v > 0 for v in (self.noise_q, self.noise_dq, self.noise_qm, self.noise_dqm))

    @property
    def structure(self) -> tuple[int, str]:
        """What the compiled loop's shape depends on, (delay, velocity); counts and noise are
        runtime inputs, so one library serves every encoder and noise level."""
        return (self.delay, self.velocity)

    def runtime(self, n: int) -> np.ndarray:
        """The runtime vector of the measurement (``2 n + 4``,): link-side and motor-side
        resolutions [rad] (0: no quantisation), then the standard deviations of q, dq, qm, dqm.

        Raises
        ------
        ParameterError
            A counts field has other than ``n`` entries.
        """
        res = []
        for name in ("counts_q", "counts_qm"):
            counts = getattr(self, name)
            if counts is None:
                res.append(np.zeros(n))
                continue
            if len(counts) != n:
                raise ParameterError(f"sensors.{name}: has {len(counts)} entries, expected {n} (the scenario's "
                                     "joints)")
            res.append(2 * math.pi / np.array(counts, dtype=float))
        sd = [self.noise_q, self.noise_dq, self.noise_qm, self.noise_dqm]
        return np.concatenate(res + [np.array(sd, dtype=float)])

    def label(self) -> str:
        """A short description for tables: ``counts 4096/4096, noise q 1e-05 rad, delay 1, differenced``."""
        parts = []
        if self.counts_q is not None or self.counts_qm is not None:
            fmt = lambda c: "exact" if c is None else "/".join(f"{v:g}" for v in sorted(set(c)))  # noqa: E731
            parts.append(f"counts {fmt(self.counts_q)} (link), {fmt(self.counts_qm)} (motor)")
        for name, unit in (("q", "rad"), ("dq", "rad/s"), ("qm", "rad"), ("dqm", "rad/s")):
            sd = getattr(self, f"noise_{name}")
            if sd > 0:
                parts.append(f"noise {name} {sd:g} {unit}")
        parts.append(f"delay {self.delay}")
        parts.append(f"{self.velocity} velocities")
        return ", ".join(parts)


def sensor_runtime_size(n: int) -> int:
    """Entries of :meth:`SensorModel.runtime` for ``n`` joints."""
    return 2 * n + 4


def _quantise(x: ca.SX, res: ca.SX) -> ca.SX:
    """x rounded to a multiple of ``res`` (elementwise, half away from zero by floor(x/res + 1/2));
    x itself where res = 0 (the divisor is then 1, so nothing non-finite is formed)."""
    on = res > 0
    return ca.if_else(on, ca.floor(x / ca.if_else(on, res, 1) + 0.5) * res, x)


def sensor_function(n: int, velocity: str) -> ca.Function:
    """The measurement of one sample as a CasADi Function.

    Parameters
    ----------
    n : int
        Joints.
    velocity : str
        One of :data:`SENSOR_VELOCITIES`.

    Returns
    -------
    casadi.Function
        ``"measured"``: ``(y, w, r) -> y_meas``; ``"differenced"``: ``(y, w, r, mem, Ts) ->
        (y_meas, mem_next)``.  y (4n,) = [q; dq; qm; dqm] the plant's state [rad, rad/s]; w (4n,)
        standard normal draws; r (2n + 4,) :meth:`SensorModel.runtime`; mem (2n,) the previous
        measured [q; qm] [rad]; Ts the sample time [s]; y_meas (4n,) what the controller gets.
    """
    if velocity not in SENSOR_VELOCITIES:
        raise ParameterError(f"velocity = {velocity!r}: must be one of {', '.join(SENSOR_VELOCITIES)}")
    y = ca.SX.sym("y", 4 * n)
    w = ca.SX.sym("w", 4 * n)
    r = ca.SX.sym("r", sensor_runtime_size(n))
    res_q, res_qm, sd = r[:n], r[n:2 * n], r[2 * n:]
    q, dq, qm, dqm = (y[k * n:(k + 1) * n] for k in range(4))
    wq, wdq, wqm, wdqm = (w[k * n:(k + 1) * n] for k in range(4))
    q_meas = _quantise(q + sd[0] * wq, res_q)
    qm_meas = _quantise(qm + sd[2] * wqm, res_qm)
    if velocity == "measured":
        out = ca.vertcat(q_meas, dq + sd[1] * wdq, qm_meas, dqm + sd[3] * wdqm)
        return ca.Function("fjrm_sensors", [y, w, r], [out], ["y", "w", "r"], ["y_meas"], {"cse": True})
    mem = ca.SX.sym("mem", 2 * n)
    Ts = ca.SX.sym("Ts")
    out = ca.vertcat(q_meas, (q_meas - mem[:n]) / Ts, qm_meas, (qm_meas - mem[n:]) / Ts)
    return ca.Function("fjrm_sensors", [y, w, r, mem, Ts], [out, ca.vertcat(q_meas, qm_meas)],
                       ["y", "w", "r", "mem", "Ts"], ["y_meas", "mem_next"], {"cse": True})


class NoiseSequence:
    """Standard normal draws, ``size`` per step, as a pure function of (seed, step): steps
    [b B, (b + 1) B) come from ``numpy.random.default_rng([seed, b])`` (B = :data:`NOISE_BLOCK`),
    so the draws do not depend on how a loop is chunked (a :class:`~fjrm_cg.run.loop.StepInputs`).

    Parameters
    ----------
    seed : int
        >= 0.
    size : int
        Draws per step (4n: one per measured signal and joint).
    """

    def __init__(self, seed: int, size: int) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
            raise ParameterError(f"noise seed = {seed!r}: must be an integer from 0 to {MAX_SEED:,}")
        self.seed = int(seed)
        self.size = int(size)
        self._cached: tuple[int, np.ndarray] | None = None

    def _block(self, b: int) -> np.ndarray:
        """Block b, (NOISE_BLOCK, size)."""
        if self._cached is None or self._cached[0] != b:
            self._cached = (b, np.random.default_rng([self.seed, b]).standard_normal((NOISE_BLOCK, self.size)))
        return self._cached[1]

    def rows(self, k: int, m: int) -> np.ndarray:
        """The draws of steps k .. k + m - 1, an array (size, m)."""
        out = np.empty((m, self.size))
        j = 0
        while j < m:
            b, offset = divmod(k + j, NOISE_BLOCK)
            take = min(m - j, NOISE_BLOCK - offset)
            out[j:j + take] = self._block(b)[offset:offset + take]
            j += take
        return out.T


def sensor_variants(sensors: SensorModel | None) -> tuple[SensorModel | None, ...]:
    """The sensor models a robust tune runs beside ``sensors`` (None: ideal), one factor changed
    at a time (issue 30 item 3): the encoder 2 bits coarser and 2 bits finer (when counts are
    given), the other delay, the other velocity mode, and no noise (when noise is given)."""
    base = sensors if sensors is not None else SensorModel()
    out: list[SensorModel] = []
    if base.counts_q is not None:
        for factor in (0.25, 4.0):
            scale = lambda c: None if c is None else tuple(max(1, min(MAX_COUNTS, int(round(v * factor))))  # noqa: E731
                                                            for v in c)
            out.append(dataclasses.replace(base, counts_q=scale(base.counts_q), counts_qm=scale(base.counts_qm)))
    out.append(dataclasses.replace(base, delay=1 - base.delay))
    # differenced velocities have no velocity noise of their own (their positions' is theirs)
    out.append(dataclasses.replace(base, velocity="differenced", noise_dq=0.0, noise_dqm=0.0)
               if base.velocity == "measured" else dataclasses.replace(base, velocity="measured"))
    if base.noisy:
        out.append(dataclasses.replace(base, noise_q=0.0, noise_dq=0.0, noise_qm=0.0, noise_dqm=0.0))
    return tuple(None if v.ideal else v for v in out)
