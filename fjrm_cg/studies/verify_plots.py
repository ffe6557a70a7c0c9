"""The plots of ``fjrm-cg verify``: the filters' and the DO's Bode plots, the linearised poles,
the eigenvalues of M(q) (and, from :mod:`fjrm_cg.studies.lyapunov_study`, V3 along the runs)."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np

from symbolic import ArmParams, DnismcoGains, ScenarioParams, build_plant
from verification.linear import DISTURBANCE_FREQUENCY, filter_transfer_functions

from .lyapunov_study import plot_lyapunov
from ..io.outputs import save_figure
from ..report.plotting import pyplot
from .verify import VerifyReport

__all__ = ["verify_plots"]


def verify_plots(report: VerifyReport, gains: DnismcoGains, out: Path) -> list[Path]:
    """Write the report's plots into ``out`` (PNG); returns their paths."""
    paths = _plots(report, gains, out)
    if report.lyapunov and any(r.status == "ok" for r in report.lyapunov):
        paths.append(plot_lyapunov(report.lyapunov, out / "lyapunov.png"))
    return paths


def _plots(report: VerifyReport, gains: DnismcoGains, out: Path) -> list[Path]:
    plt = pyplot()
    paths = []
    tfs = filter_transfer_functions(gains.zeta1, gains.zeta2, min(gains.Ko))
    omega = np.logspace(0, 6, 600)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    for name, tf in tfs.items():
        mag, phase, w = control.frequency_response(tf, omega)
        ax_m.semilogx(w, 20 * np.log10(np.abs(mag)), label=name)
        ax_p.semilogx(w, np.degrees(phase), label=name)
    for ax in (ax_m, ax_p):
        ax.axvline(DISTURBANCE_FREQUENCY, color="k", ls="--", lw=0.8)
        ax.grid(True, which="both", alpha=0.3)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s] (dashed: the 200 rad/s disturbance)")
    ax_m.set_title("Estimate / true signal: filters (33)-(36) and the DO (46)-(47)")
    ax_m.legend(fontsize=8)
    fig.tight_layout()
    paths.append(save_figure(fig, out / "bode_filters_do.png"))

    if report.linear:
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        for p in report.linear:
            poles = np.array(p.poles)
            ax.scatter(-poles.real, poles.imag, s=10, label=f"t = {p.t:g} s")
        ax.set_xscale("log")
        ax.set_xlabel("-Re(pole) [1/s] (log scale; all poles in the left half plane)")
        ax.set_ylabel("Im(pole) [rad/s]")
        ax.set_title("Closed loop linearised along the Section 4 trajectory")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(save_figure(fig, out / "poles.png"))

    if report.inertia_actual is None:       # the conditions stage was not run
        return paths
    sc = report.scenario if report.scenario is not None else ScenarioParams.section4()
    M = build_plant(sc.actual).M
    n = sc.n
    ia = report.inertia_actual
    arm = isinstance(sc.actual, ArmParams)
    if arm:     # an arm's extremes are full configurations inside the joint-limit box
        lim = sc.actual.links().limits
        q2 = np.linspace(max(lim.lower[1], -np.pi), min(lim.upper[1], np.pi), 721)
    else:
        q2 = np.linspace(-np.pi, np.pi, 721)

    def eig_along(at: tuple[float, ...]) -> np.ndarray:
        # q2 swept, the other angles held where the extreme was found (a planar chain's
        # extremes are its relative angles q2..qn, an arm's every joint)
        full = (lambda v: np.array([*at[:1], v, *at[2:]])) if arm else (lambda v: np.array([0.0, v, *at[1:]]))
        return np.array([np.linalg.eigvalsh(np.asarray(M(full(v)))) for v in q2])
    fig, ax = plt.subplots(figsize=(7.5, 4))
    if n >= 2:
        lo, hi = eig_along(ia.q_at_min), eig_along(ia.q_at_max)
        ax.plot(q2, lo[:, 0], label="lambda_min(M)")
        ax.plot(q2, hi[:, -1], label="lambda_max(M)")
    ax.axhline(ia.lambda_min, color="C0", ls=":", lw=0.8)
    ax.axhline(ia.lambda_max, color="C1", ls=":", lw=0.8)
    ax.set_xlabel("q2 [rad]" + (" (the other joints held at each extreme's angles)" if n > 2 else ""))
    ax.set_ylabel("eigenvalue [kg m^2]")
    ax.set_title("Eigenvalues of the actual M(q); dotted: the global extremes" if n != 2 else
                 "Eigenvalues of the actual M(q) (depends on q2 only)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    paths.append(save_figure(fig, out / "inertia_eigenvalues.png"))
    return paths
