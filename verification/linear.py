"""Linear analysis with python-control: ISS error polynomial, filter and DO transfer
functions, and the closed loop linearised (CasADi Jacobian) along a trajectory."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import casadi as ca
import control
import numpy as np

from symbolic import Controller, ScenarioParams, build_disturbance, build_plant, build_reference
from symbolic.closed_loop import closed_loop_field, closed_loop_symbols

__all__ = ["IssAnalysis", "iss_analysis", "FilterAnalysis", "filter_analysis", "LinearisedPoint",
           "linearised_closed_loop", "filter_transfer_functions", "DISTURBANCE_FREQUENCY"]

#: The fast disturbance component of Section 4 [rad/s].
DISTURBANCE_FREQUENCY = 200.0


@dataclass(frozen=True)
class IssAnalysis:
    """Roots of s^2 + k1 s + k2 (the error dynamics on s = 0 with int e as state)."""

    k1: float
    k2: float
    roots: tuple[complex, ...]
    damping: tuple[float, ...]
    natural_frequency: tuple[float, ...]   # [rad/s]

    def as_dict(self) -> dict:
        d = asdict(self)
        d["roots"] = [[r.real, r.imag] for r in self.roots]
        return d


def iss_analysis(k1: float, k2: float) -> IssAnalysis:
    """Roots, damping and natural frequency [rad/s] of the ISS error polynomial s^2 + k1 s + k2
    (python-control)."""
    sys = control.tf([1.0], [1.0, k1, k2])
    wn, zeta, poles = control.damp(sys, doprint=False)
    return IssAnalysis(k1=k1, k2=k2, roots=tuple(complex(p) for p in poles),
                       damping=tuple(float(z) for z in zeta), natural_frequency=tuple(float(w) for w in wn))


def filter_transfer_functions(zeta1: float, zeta2: float, Ko: float) -> dict[str, control.TransferFunction]:
    """Estimate / true signal, as transfer functions:

    - ``dqmd_hat/dqmd = 1/(zeta1 s + 1)`` (FOF1 (33) as a differentiator),
    - ``ddqmd_hat/ddqmd = 1/((zeta1 s + 1)(zeta2 s + 1))`` (FOF1 then FOF2 (35)),
    - ``Delta_hat/Delta = Ko/(s + Ko)`` (the DO error dynamics of (46)-(47)).
    """
    return {
        "FOF1: dqmd_hat / dqmd": control.tf([1.0], [zeta1, 1.0]),
        "FOF1+FOF2: ddqmd_hat / ddqmd": control.tf([1.0], np.polymul([zeta1, 1.0], [zeta2, 1.0])),
        "DO: Delta_hat / Delta": control.tf([Ko], [1.0, Ko]),
    }


@dataclass(frozen=True)
class FilterAnalysis:
    """One estimator as a transfer function: -3 dB bandwidth [rad/s], gain, phase [deg] and
    relative error |1 - H| at the disturbance frequency."""
    name: str
    bandwidth: float              # [rad/s], -3 dB
    gain_at_disturbance: float    # |H(j 200)|
    phase_at_disturbance: float   # [deg]
    error_at_disturbance: float   # |1 - H(j 200)|: relative estimation error of a 200 rad/s signal

    def as_dict(self) -> dict:
        return asdict(self)


def filter_analysis(zeta1: float, zeta2: float, Ko: float) -> list[FilterAnalysis]:
    """FOF1 (33), the filter cascade (35) and the DO (46)-(47) as estimators: zeta1, zeta2 [s],
    Ko [1/s]."""
    out = []
    for name, tf in filter_transfer_functions(zeta1, zeta2, Ko).items():
        h = complex(tf(1j * DISTURBANCE_FREQUENCY))
        out.append(FilterAnalysis(name=name, bandwidth=float(control.bandwidth(tf)), gain_at_disturbance=abs(h),
                                  phase_at_disturbance=float(np.degrees(np.angle(h))),
                                  error_at_disturbance=abs(1 - h)))
    return out


@dataclass(frozen=True)
class LinearisedPoint:
    """The closed loop linearised at one point of a trajectory."""

    t: float
    n_states: int
    poles: tuple[complex, ...]
    max_real: float
    min_real: float
    slowest: float                # smallest |Re| among the poles [1/s]
    unstable: int                 # poles with Re > 1e-9 |pole| scale

    def as_dict(self) -> dict:
        d = asdict(self)
        d["poles"] = [[p.real, p.imag] for p in self.poles]
        return d


def linearised_closed_loop(scenario: ScenarioParams, controller: Controller, times: np.ndarray,
                           states: np.ndarray) -> list[tuple[LinearisedPoint, control.StateSpace]]:
    """``control.ss(A, B, C, 0)`` at each (t, x): A = df/dx of the closed loop (CasADi
    Jacobian), B = df/d(tau_d) (an extra disturbance input), C = de/dx (e = q - q_d)."""
    n = scenario.n
    plant = build_plant(scenario.actual)
    t, x, _, _ = closed_loop_symbols(controller)
    w = ca.SX.sym("w", n)
    f = closed_loop_field(plant, controller, build_disturbance(scenario.disturbance), t, x, w)
    e = x[:n] - build_reference(scenario.reference)(t)[0]
    jac = ca.Function("fjrm_linearise", [t, x, w], [ca.jacobian(f, x), ca.jacobian(f, w), ca.jacobian(e, x)])
    out = []
    for tk, xk in zip(times, states):
        A, Bm, Cm = (np.asarray(v) for v in jac(tk, xk, np.zeros(n)))
        sys = control.ss(A, Bm, Cm, np.zeros((n, n)))
        poles = np.asarray(sys.poles())
        scale = max(1.0, float(np.abs(poles).max()))
        re = poles.real
        out.append((LinearisedPoint(t=float(tk), n_states=A.shape[0], poles=tuple(complex(p) for p in poles),
                                    max_real=float(re.max()), min_real=float(re.min()),
                                    slowest=float(np.abs(re).min()), unstable=int((re > 1e-9 * scale).sum())),
                    sys))
    return out
