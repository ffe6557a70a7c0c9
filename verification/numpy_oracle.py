"""An independent plain-numpy implementation of the plant and DNISMCO (the oracle).

Nothing here uses CasADi: M(q) is written in closed form from the planar kinematics
(M_ij = J_i d_ij + sum_k m_k sum_{a=i..k} sum_{b=j..k} l_a l_b cos(phi_a - phi_b),
phi_a = q_1 + ... + q_a), its partial derivatives by hand, C from them by the
Christoffel formula, G from the potential, and the controller directly from the
paper's equations.  It is used to cross-check the symbolic model and as the peer
of the compiled simulator in the benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symbolic import (DisturbanceParams, DnismcoGains, PlantParams, ReferenceParams,
                      ScenarioParams)

__all__ = [
    "section4_M", "section4_C", "section4_G",
    "mass_matrix", "mass_matrix_partials", "coriolis_matrix", "gravity_vector", "plant_ode",
    "reference", "disturbance", "rbf_basis", "NumpyClosedLoop", "FamilyOracle", "DscOracle",
]


def section4_M(p: PlantParams, q: np.ndarray) -> np.ndarray:
    """The printed Section 4 inertia matrix (n = 2)."""
    (l1, l2), (m1, m2), (J1, J2) = p.lengths, p.masses, p.link_inertias
    c2 = np.cos(q[1])
    M11 = (m1 + m2) * l1 ** 2 + m2 * l2 ** 2 + 2 * m2 * l1 * l2 * c2 + J1
    M12 = m2 * l2 ** 2 + m2 * l1 * l2 * c2
    return np.array([[M11, M12], [M12, m2 * l2 ** 2 + J2]])


def section4_C(p: PlantParams, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """The printed Section 4 Coriolis matrix (n = 2)."""
    h = p.masses[1] * p.lengths[0] * p.lengths[1] * np.sin(q[1])
    return np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])


def section4_G(p: PlantParams, q: np.ndarray) -> np.ndarray:
    """The printed Section 4 gravity vector (n = 2)."""
    (l1, l2), (m1, m2), g = p.lengths, p.masses, p.gravity
    return np.array([(m1 + m2) * l1 * g * np.cos(q[0]) + m2 * l2 * g * np.cos(q[0] + q[1]),
                     m2 * l2 * g * np.cos(q[0] + q[1])])


def mass_matrix(p: PlantParams, q: np.ndarray) -> np.ndarray:
    """M(q) of the n-link planar chain in closed form (n, n)."""
    n = p.n
    phi = np.cumsum(q)
    l = np.asarray(p.lengths)
    M = np.diag(np.asarray(p.link_inertias, dtype=float))
    for k in range(n):
        for i in range(k + 1):
            for j in range(k + 1):
                a = np.arange(i, k + 1)[:, None]
                b = np.arange(j, k + 1)[None, :]
                M[i, j] += p.masses[k] * np.sum(l[a] * l[b] * np.cos(phi[a] - phi[b]))
    return M


def mass_matrix_partials(p: PlantParams, q: np.ndarray) -> np.ndarray:
    """dM/dq_c for c = 0..n-1, shape (n, n, n) indexed [c, i, j]."""
    n = p.n
    phi = np.cumsum(q)
    l = np.asarray(p.lengths)
    dM = np.zeros((n, n, n))
    for c in range(n):
        for k in range(n):
            for i in range(k + 1):
                for j in range(k + 1):
                    a = np.arange(i, k + 1)[:, None]
                    b = np.arange(j, k + 1)[None, :]
                    dphi = (c <= a).astype(float) - (c <= b).astype(float)
                    dM[c, i, j] -= p.masses[k] * np.sum(l[a] * l[b] * np.sin(phi[a] - phi[b]) * dphi)
    return dM


def coriolis_matrix(p: PlantParams, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) dq_i."""
    dM = mass_matrix_partials(p, q)
    Gam = 0.5 * (dM.transpose(1, 2, 0) + dM.transpose(1, 0, 2) - dM)   # [k, j, i]
    # dM.transpose(1,2,0)[k,j,i] = dM[i,k,j]; dM.transpose(1,0,2)[k,j,i] = dM[j,k,i];
    # dM[k,j,i] read as dM_{ji}/dq_k = dM_{ij}/dq_k by symmetry.
    return Gam @ dq


def gravity_vector(p: PlantParams, q: np.ndarray) -> np.ndarray:
    """G_c = dU/dq_c = sum_k m_k g sum_{a=c..k} l_a cos(phi_a)."""
    n = p.n
    phi = np.cumsum(q)
    l = np.asarray(p.lengths)
    G = np.zeros(n)
    for c in range(n):
        for k in range(c, n):
            G[c] += p.masses[k] * p.gravity * np.sum(l[c:k + 1] * np.cos(phi[c:k + 1]))
    return G


def plant_ode(p: PlantParams, y: np.ndarray, tau: np.ndarray, tau_d: np.ndarray) -> np.ndarray:
    """dy of (1)-(2) for y = [q, dq, qm, dqm]."""
    n = p.n
    q, dq, qm, dqm = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:]
    K = np.asarray(p.stiffness)
    spring = K * (qm - q)
    rhs = spring + tau_d - coriolis_matrix(p, q, dq) @ dq - gravity_vector(p, q) - p.friction * np.sign(dq)
    ddq = np.linalg.solve(mass_matrix(p, q), rhs)
    ddqm = (tau - spring) / np.asarray(p.motor_inertias)
    return np.concatenate([dq, ddq, dqm, ddqm])


def reference(p: ReferenceParams, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d, dq_d, ddq_d at t from the analytic derivatives of the sinusoids."""
    qd = np.array(p.offsets, dtype=float)
    dqd = np.zeros(p.n)
    ddqd = np.zeros(p.n)
    for i, terms in enumerate(p.terms):
        for s in terms:
            arg = s.frequency * t + s.phase
            qd[i] += s.amplitude * np.sin(arg)
            dqd[i] += s.amplitude * s.frequency * np.cos(arg)
            ddqd[i] -= s.amplitude * s.frequency ** 2 * np.sin(arg)
    return qd, dqd, ddqd


def disturbance(p: DisturbanceParams, t: float) -> np.ndarray:
    """tau_d(t) (n,) [N m], the sums of sinusoids of ``p``."""
    return np.array([sum(s.amplitude * np.sin(s.frequency * t + s.phase) for s in terms)
                     for terms in p.terms], dtype=float)


def _phi1(y: np.ndarray | float) -> np.ndarray:
    """(e^y - 1)/y, 1 at y = 0."""
    y = np.asarray(y, dtype=float)
    return np.where(np.abs(y) < 1e-8, 1 + y / 2, np.expm1(y) / np.where(y == 0, 1, y))


def _phi2(y: np.ndarray | float) -> np.ndarray:
    """(e^y - 1 - y)/y^2, 1/2 at y = 0."""
    y = np.asarray(y, dtype=float)
    safe = np.where(np.abs(y) < 1e-4, 1.0, y)
    return np.where(np.abs(y) < 1e-4, 0.5 + y / 6 + y ** 2 / 24, (np.expm1(safe) - safe) / safe ** 2)


def rbf_basis(z: np.ndarray, mu: np.ndarray, b: float) -> np.ndarray:
    """The Gaussian basis of eq. (7)-(9) by its plain formula, h_k = exp(-|z - mu_k 1|^2 / (2 b^2)),
    (l,) for z (dim,) and centre values mu (l,): the reference of the controller's recurrence."""
    return np.exp(-((z[:, None] - mu[None, :]) ** 2).sum(axis=0) / (2 * b ** 2))


@dataclass(frozen=True)
class FamilyOracle:
    """DNISMCO and the baselines of its family written directly in numpy from (5), (21),
    (38)-(49), (25), (33)-(36) and docs/study.md "The baselines", independent of the CasADi code:

    ``dnismco``; LSS (s = de + k1 e, s_m = de_m + k1 e_m, no integral terms); NNC
    (tauD_hat = 0); NN-TSMD (terminal sliding-mode observer instead of the DO); SNNC (one
    RBFNN per joint for the lumped term C_NN (...) + G_NN).  State layouts as in
    :func:`symbolic.dnismco_layout`.
    """

    nominal: PlantParams
    gains: DnismcoGains
    ref: ReferenceParams
    variant: str = "dnismco"                       # "dnismco", "lss", "nnc", "nn_tsmd", "snnc"
    tsmdo: tuple[float, float, float] = (50.0, 0.6, 20.0)   # beta, p/q, l_d + eta_o

    @property
    def n(self) -> int:
        return self.nominal.n

    def _sizes(self) -> list[tuple[str, int]]:
        n, l = self.nominal.n, self.gains.nodes
        nn = [("W_S", n * l)] if self.variant == "snnc" else [("W_C", n * n * l), ("W_G", n * l)]
        obs = {"nnc": [], "nn_tsmd": [("zeta_o", n), ("int_sig", n)]}.get(self.variant, [("p", n)])
        return [("int_e", n), ("int_em", n)] + nn + obs + [("a", n), ("b", n)]

    @property
    def nx(self) -> int:
        return sum(s for _, s in self._sizes())

    def _split(self, xi: np.ndarray) -> dict[str, np.ndarray]:
        parts, off = {}, 0
        for name, size in self._sizes():
            parts[name] = xi[off:off + size]
            off += size
        return parts

    def evaluate(self, t: float, y: np.ndarray, xi: np.ndarray) -> dict[str, np.ndarray]:
        """All signals, the torque ``tau`` and the state derivative ``dxi``."""
        n, g, l = self.nominal.n, self.gains, self.gains.nodes
        parts = self._split(xi)
        q, dq, qm, dqm = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:]
        qd, dqd, ddqd = reference(self.ref, t)
        K, Jm = np.asarray(self.nominal.stiffness), np.asarray(self.nominal.motor_inertias)
        K1, K2 = np.asarray(g.K1), np.asarray(g.K2)
        Lam, Ko, ka = np.asarray(g.Lambda), np.asarray(g.Ko), np.asarray(g.ka)
        k1 = g.k1
        k2 = 0.0 if self.variant == "lss" else g.k2
        M_no = mass_matrix(self.nominal, q)
        mu = np.linspace(g.centre_span[0], g.centre_span[1], l)

        def basis(z: np.ndarray) -> np.ndarray:
            return rbf_basis(z, mu, g.b)

        e, de = q - qd, dq - dqd
        int_e, int_em = parts["int_e"], parts["int_em"]
        s = de + k1 * e + k2 * int_e
        Psi = e / (ka ** 2 - e ** 2)
        r, dqr = -de - Lam * e, dqd - Lam * e
        if self.variant == "snnc":
            hS = basis(np.concatenate([q, dq]))
            WS = parts["W_S"].reshape(n, l)
            G_NN = WS @ hS
            C_NN = np.zeros((n, n))
            term, accel_model = G_NN, G_NN
            drives = [(g.gamma_G * (r[:, None] * hS[None, :])).ravel()]
            dW = [drives[0] - g.gamma_G * g.eta_G * WS.ravel()]
        else:
            hC, hG = basis(np.concatenate([q, dq])), basis(q)
            WC, WG = parts["W_C"].reshape(n, n, l), parts["W_G"].reshape(n, l)
            C_NN, G_NN = WC @ hC, WG @ hG
            term = C_NN @ (dqd - k1 * e - k2 * int_e) + G_NN
            accel_model = C_NN @ dq + G_NN
            drives = [(g.gamma_C * hC[None, None, :] * (r[:, None] * dqr[None, :])[:, :, None]).ravel(),
                      (g.gamma_G * r[:, None] * hG[None, :]).ravel()]
            dW = [drives[0] - g.gamma_C * g.eta_C * WC.ravel(), drives[1] - g.gamma_G * g.eta_G * WG.ravel()]
        na = np.linalg.solve(M_no, K * (qm - q) - accel_model)
        do_input = np.zeros(n)
        if self.variant == "nnc":
            Dh, obs = np.zeros(n), []
        elif self.variant == "nn_tsmd":
            beta, power, sw = self.tsmdo
            z = dq - parts["zeta_o"]
            sz = np.sign(z) * np.abs(z) ** power
            so = z + beta * parts["int_sig"]
            Dh = beta * sz + sw * np.sign(so)
            obs = [na + Dh, sz]
        else:
            Dh = parts["p"] + Ko * dq
            obs = [-Ko * (na + Dh)]
            do_input = -Ko * (na + Ko * dq)
        tauD_hat = M_no @ Dh
        qmd = (-K1 * s - Psi + M_no @ (ddqd - k1 * de - k2 * e) + term - tauD_hat) / K + qd
        a, b = parts["a"], parts["b"]
        dqmd = (qmd - a) / g.zeta1
        ddqmd = (dqmd - b) / g.zeta2
        em, dem = qm - qmd, dqm - dqmd
        sm = dem + k1 * em + k2 * int_em
        tau = -K2 * sm - em + Jm * (ddqmd - k1 * dem - k2 * em) + K * (qmd - qd)
        dxi = np.concatenate([e, em, *dW, *obs, dqmd, ddqmd])
        out = dict(e=e, de=de, s=s, Psi=Psi, qmd=qmd, dqmd_hat=dqmd, ddqmd_hat=ddqmd, em=em, dem=dem, sm=sm,
                   Delta_hat=Dh, tauD_hat=tauD_hat, C_NN=C_NN.ravel(), G_NN=G_NN, r=r, dqr=dqr, tau=tau, dxi=dxi,
                   do_input=do_input)
        out.update(zip(("drive_C", "drive_G") if self.variant != "snnc" else ("drive_S",), drives))
        return out

    def sampled_step(self, t: float, y: np.ndarray, xs: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
        """(tau, xs_next) of the sampled-data DNISMCO, xs = [xi; qmd_prev; do_input_prev]:
        rectangle-rule integrals, exponential Euler weights, ETD2 observer, FOH filters."""
        if self.variant != "dnismco":
            raise ValueError(f"sampled_step: written for dnismco, not {self.variant}")
        n, g = self.n, self.gains
        xi, qmd_prev, c_prev = xs[:self.nx], xs[self.nx:self.nx + n], xs[self.nx + n:]
        x = self._split(xi)
        sig = self.evaluate(t, y, xi)
        Ko = np.asarray(g.Ko)
        lam_C, lam_G = g.gamma_C * g.eta_C, g.gamma_G * g.eta_G
        W_C1 = np.exp(-lam_C * Ts) * x["W_C"] + Ts * _phi1(-lam_C * Ts) * sig["drive_C"]
        W_G1 = np.exp(-lam_G * Ts) * x["W_G"] + Ts * _phi1(-lam_G * Ts) * sig["drive_G"]
        c = sig["do_input"]
        p1 = np.exp(-Ko * Ts) * x["p"] + Ts * _phi1(-Ko * Ts) * c + Ts * _phi2(-Ko * Ts) * (c - c_prev)
        l1, l2 = 1 / g.zeta1, 1 / g.zeta2
        E1, E2 = np.exp(-l1 * Ts), np.exp(-l2 * Ts)
        a, b = x["a"], x["b"]
        u = sig["qmd"]
        v = (u - qmd_prev) / Ts
        w0 = (u - a) * l1
        a1 = u + v * Ts - g.zeta1 * (v + (w0 - v) * E1)
        b1 = E2 * b + (1 - E2) * v + (w0 - v) * l2 * (E1 - E2) / (l2 - l1) if l1 != l2 else \
            E2 * b + (1 - E2) * v + (w0 - v) * l2 * Ts * E2
        xs1 = np.concatenate([x["int_e"] + Ts * sig["e"], x["int_em"] + Ts * sig["em"], W_C1, W_G1, p1, a1, b1,
                              u, c])
        return sig["tau"], xs1

    def init(self, t0: float, y0: np.ndarray) -> np.ndarray:
        """xi0 of DNISMCO: zero integrals and weights, p = -Ko dq0, a = qmd(0), b = 0."""
        if self.variant != "dnismco":
            raise ValueError(f"init: written for dnismco, not {self.variant}")
        n = self.n
        xi = np.zeros(self.nx)
        sizes = np.cumsum([n, n, n * n * self.gains.nodes, n * self.gains.nodes])
        xi[sizes[-1]:sizes[-1] + n] = -np.asarray(self.gains.Ko) * y0[n:2 * n]
        xi[sizes[-1] + n:sizes[-1] + 2 * n] = self.evaluate(t0, y0, xi)["qmd"]
        return xi


@dataclass(frozen=True)
class NumpyClosedLoop:
    """The closed loop of a scenario in numpy, integrated by RK4 in a Python loop."""

    scenario: ScenarioParams

    @property
    def controller(self) -> FamilyOracle:
        sc = self.scenario
        return FamilyOracle(nominal=sc.nominal, gains=sc.gains, ref=sc.reference)

    def rhs(self, ctrl: FamilyOracle, t: float, x: np.ndarray) -> np.ndarray:
        sc = self.scenario
        n4 = 4 * sc.n
        y, xi = x[:n4], x[n4:]
        sig = ctrl.evaluate(t, y, xi)
        return np.concatenate([plant_ode(sc.actual, y, sig["tau"], disturbance(sc.disturbance, t)),
                               sig["dxi"]])

    def initial_state(self) -> np.ndarray:
        y0 = np.array(self.scenario.initial.vector)
        return np.concatenate([y0, self.controller.init(0.0, y0)])

    def run(self, steps: int) -> np.ndarray:
        """Integrate ``steps`` RK4 steps of size dt from t = 0; returns the final state."""
        ctrl = self.controller
        dt = self.scenario.dt
        x = self.initial_state()
        for k in range(steps):
            t = k * dt
            k1 = self.rhs(ctrl, t, x)
            k2 = self.rhs(ctrl, t + dt / 2, x + dt / 2 * k1)
            k3 = self.rhs(ctrl, t + dt / 2, x + dt / 2 * k2)
            k4 = self.rhs(ctrl, t + dt, x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x


@dataclass(frozen=True)
class DscOracle:
    """The DSC baseline in numpy (equations of :mod:`symbolic.dsc`)."""

    nominal: PlantParams
    c: tuple[float, float, float, float]      # c1..c4
    tau_f: float
    gamma: float
    eta: float
    b: float
    nodes: int
    span: tuple[float, float]
    ref: ReferenceParams

    @property
    def nx(self) -> int:
        n = self.nominal.n
        return n * self.nodes + 3 * n

    def evaluate(self, t: float, y: np.ndarray, xi: np.ndarray) -> dict[str, np.ndarray]:
        n, l = self.nominal.n, self.nodes
        q, dq, qm, dqm = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:]
        W = xi[:n * l].reshape(n, l)
        x2c, x3c, x4c = xi[n * l:n * l + n], xi[n * l + n:n * l + 2 * n], xi[n * l + 2 * n:]
        qd, dqd, _ = reference(self.ref, t)
        K, Jm = np.asarray(self.nominal.stiffness), np.asarray(self.nominal.motor_inertias)
        c1, c2, c3, c4 = self.c
        mu = np.linspace(self.span[0], self.span[1], l)
        z = np.concatenate([q, dq])
        h = rbf_basis(z, mu, self.b)
        f = W @ h
        z1 = q - qd
        a1 = dqd - c1 * z1
        dx2c = (a1 - x2c) / self.tau_f
        z2 = dq - x2c
        a2 = q + (mass_matrix(self.nominal, q) @ (dx2c - c2 * z2) + f - z1) / K
        dx3c = (a2 - x3c) / self.tau_f
        z3 = qm - x3c
        a3 = dx3c - c3 * z3 - K * z2
        dx4c = (a3 - x4c) / self.tau_f
        z4 = dqm - x4c
        tau = K * (qm - q) + Jm * (dx4c - c4 * z4 - z3)
        dW = -self.gamma * (z2[:, None] * h[None, :] + self.eta * W)
        return {"tau": tau, "dxi": np.concatenate([dW.ravel(), dx2c, dx3c, dx4c])}
