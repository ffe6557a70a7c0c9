"""What a task asks of an arm, before any gain is chosen (docs/robot.md "Does your arm fit?"):
the motor torque the reference needs through the flexible-joint model against the torque
limit, the motor acceleration it needs against the limit's budget, and the error a start
away from the reference forces.

The motor torque of the flexible-joint model (1)-(2) along the reference, for the plant that
is simulated (the scenario's ``actual``, its friction and the disturbance tau_d(t) included):
the link side asks K (qm_d - q_d) = M(q_d) ddq_d + C(q_d, dq_d) dq_d + G(q_d) + F(dq_d) - tau_d(t)
=: tau_link, so qm_d = q_d + K^-1 tau_link, and the motor side tau_ff = Jm ddqm_d + tau_link
(De Luca and Spong's feedforward; ddqm_d by the chain rule along q_d and its first four
derivatives: CasADi's of sinusoids, scipy's of a spline reference, whose fourth is 0).  Any controller
that tracks the reference gives the plant about this torque; more than the limit and the task
does not fit, whatever the gains.

The start: an arm at rest given a reference already moving (dq(0) != dq_d(0)) falls behind
until its links have caught up.  The error that forces is estimated as a rigid arm pushed at
its limit would give it, joint by joint, plus the time the springs need to carry the torque:
e = dv t_s / 2 + dv^2 / (2 a), with dv = |dq_d,i(0) - dq_i(0)|, t_s = sqrt(2 Jm_i / K_i)
(the motor, accelerated by the whole limit, winds the spring to it in t_s), and a the link
acceleration the joint's limit gives beyond the reference's own: (L_i - s h_i) / M_ii - s
ddq_d,i(0), h = C dq + G + F - tau_d at the start and s the sign of the catch-up.  An
estimate, not a bound (the couplings of M, which other joints' torques could use, and the
springs' overshoot): stated as such, and a task is refused on it only when it reaches ka.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from symbolic import ScenarioParams, build_disturbance, build_plant, build_reference, controller_entry
from symbolic.signals import build_reference_jet

__all__ = ["TASK_RATE", "TAIL_TARGET", "JointNeed", "TaskNeeds", "task_needs", "JointSensing", "Sensing", "sensing"]

#: The tail error a deployment is judged by [rad] (the deployment study's bound, README
#: "Sampled-data deployment"): an encoder count larger than it cannot show the tail.
TAIL_TARGET = 1e-4
#: Signal -> the [sensors] key that provides it and what it is, for the messages.
_SIGNAL_SOURCE = {"q": ("link_position", "the link-side position q"), "dq": ("link_position", "the link velocity dq"),
                  "qm": ("motor_position", "the motor-side position qm"),
                  "dqm": ("motor_position", "the motor velocity dqm")}

#: A start velocity gap below this is the reference's rounding, not a gap [rad/s] (cos(pi/2)
#: is 6e-17, not 0).
START_GAP_TOL = 1e-9
#: Samples per second at which the task's torque is evaluated (a reference of a few Hz; the
#: peak is then within (2 pi f / 1000)^2 / 2 = 2e-5 relative of the true one at 1 Hz).
TASK_RATE = 1000.0


@dataclass(frozen=True)
class JointNeed:
    """One joint's needs along the task (units SI: N m, rad, s).

    Attributes
    ----------
    joint : str
        Its name.
    tau_peak, tau_peak_t, tau_rms : float
        max |tau_ff| [N m], where [s], and its RMS over the horizon [N m].
    link_peak : float
        max |tau_link| [N m] (the spring's share; the rest accelerates the rotor).
    limit : float or None
        The torque limit in force [N m] (None: unlimited).
    motor_acc_peak, motor_acc_budget : float, float or None
        max |ddqm_d| [rad/s^2], and the limit over Jm [rad/s^2].
    start_velocity_gap, start_accel_gap : float
        |dq_d(0) - dq(0)| [rad/s] and |ddq_d(0) - ddq(0)| [rad/s^2], ddq(0) the plant's at its
        initial state with the torque at rest.
    forced_error : float
        The estimated error the start forces [rad] (module docstring; 0 without a gap, inf
        when the limits cannot out-accelerate the reference).
    ka : float
        The output bound [rad].
    """

    joint: str
    tau_peak: float
    tau_peak_t: float
    tau_rms: float
    link_peak: float
    limit: float | None
    motor_acc_peak: float
    motor_acc_budget: float | None
    start_velocity_gap: float
    start_accel_gap: float
    forced_error: float
    ka: float

    @property
    def margin(self) -> float | None:
        """1 - tau_peak / limit (negative: the task needs more than the limit), or None."""
        return None if self.limit is None else 1.0 - self.tau_peak / self.limit

    @property
    def torque_fits(self) -> bool:
        return self.limit is None or self.tau_peak <= self.limit

    @property
    def start_fits(self) -> bool:
        return self.forced_error < self.ka


@dataclass(frozen=True)
class TaskNeeds:
    """The task's needs per joint (:class:`JointNeed`), the samples they were taken at, and
    why the task does not fit (one line per problem, empty when it does)."""

    joints: tuple[JointNeed, ...]
    samples: int
    rate: float
    method: str

    @property
    def problems(self) -> tuple[str, ...]:
        out = []
        for j in self.joints:
            if not j.torque_fits:
                out.append(f"{j.joint}: the task needs {j.tau_peak:.4g} N m at t = {j.tau_peak_t:.4g} s "
                           f"(inverse dynamics through the springs), over its limit {j.limit:.4g} N m by "
                           f"{-100 * j.margin:.0f}%")
            if not j.start_fits:
                out.append(f"{j.joint}: at t = 0 the reference runs {j.start_velocity_gap:.4g} rad/s faster than the "
                           f"arm; catching up within its limit forces an error of about "
                           f"{j.forced_error:.3g} rad, at least ka = {j.ka:g} rad (an estimate; start the reference at "
                           "rest, or give the initial state its velocity)")
        return tuple(out)

    @property
    def fits(self) -> bool:
        return not self.problems


def _reference_jet(scenario: ScenarioParams, ts: np.ndarray) -> list[np.ndarray]:
    """q_d and its first four time derivatives at ``ts``, each (n, len(ts)): CasADi's SX
    derivatives of the sinusoids, or scipy's of the cubic spline (the fourth is 0)."""
    ref = scenario.reference
    if ref.sampled:
        spline = ref.spline()
        return [np.asarray(spline(ts, nu), dtype=float).T for nu in range(4)] + [np.zeros((ref.n, ts.size))]
    f = build_reference_jet(ref)
    return [np.asarray(v, dtype=float) for v in f.map(ts.size)(ts[None, :])]


def _rest_acceleration(scenario: ScenarioParams) -> np.ndarray:
    """The link acceleration ddq(0) (n,) of the simulated plant at its initial state, the motor
    torque at 0 (the link side does not see the motor torque directly)."""
    plant = build_plant(scenario.actual)
    n = scenario.n
    y0 = np.array(scenario.initial.vector)
    tau_d = np.asarray(build_disturbance(scenario.disturbance)(0.0), dtype=float).ravel()
    dy = np.asarray(plant.ode(y0, np.zeros(n), tau_d), dtype=float).ravel()
    return dy[n:2 * n]


def task_needs(scenario: ScenarioParams, *, rate: float = TASK_RATE) -> TaskNeeds:
    """The needs of ``scenario``'s task (module docstring), sampled at ``rate`` [1/s] over
    [0, T], for its simulated plant with its friction and disturbance."""
    n = scenario.n
    plant = build_plant(scenario.actual)
    arm = scenario.actual
    K = np.asarray(arm.stiffness, dtype=float)
    Jm = np.asarray(arm.motor_inertias, dtype=float)
    reference = build_reference(scenario.reference)
    samples = int(math.floor(scenario.T * rate + 1e-9)) + 1
    ts = np.linspace(0.0, (samples - 1) / rate, samples)
    jet = _reference_jet(scenario, ts)                                        # (5, n, samples)
    # tau_link along the reference's jet Q0..Q4 (q_d and its four derivatives), and its second
    # time derivative by the chain rule, all in SX (no MX derivative of a spline: CasADi
    # aborted the process on the double Jacobian of its B-spline node)
    Q = [ca.SX.sym(f"Q{k}", n) for k in range(5)]
    t = ca.SX.sym("t")
    tau_d = build_disturbance(scenario.disturbance)(t)
    links = arm.links()          # M by CRBA and h = C dq + G by RNEA on a URDF arm (cheaper to differentiate)
    tau_link = (ca.mtimes(links.mass_matrix(Q[0]), Q[2]) + links.bias(Q[0], Q[1]) + plant.F(Q[1])
                - tau_d)                                                      # (1) along q_d

    wrt = ca.vertcat(t, *Q[:4])
    along = ca.vertcat(ca.SX(1), *Q[1:])

    def d_dt(expr: ca.SX) -> ca.SX:
        """The total time derivative of ``expr`` along the jet (Q_k' = Q_{k+1}, Q4 held): one
        forward-mode directional derivative (jtimes), not n-column Jacobians."""
        return ca.jtimes(expr, wrt, along)

    ddqmd = Q[2] + d_dt(d_dt(tau_link)) / ca.DM(K)
    tau_ff = ca.DM(Jm) * ddqmd + tau_link                                     # (2) along qm_d
    f = ca.Function("fjrm_task_needs", [t, *Q], [tau_ff, tau_link, ddqmd])
    ff, link, acc = (np.asarray(v, dtype=float) for v in f.map(samples)(ts[None, :], *jet))
    limit = scenario.torque_limit
    # the start (module docstring)
    q0 = np.array(scenario.initial.q)
    dq0 = np.array(scenario.initial.dq)
    _, dqd0, ddqd0 = (np.asarray(v, dtype=float).ravel() for v in reference(0.0))
    gap_v = dqd0 - dq0
    gap_a = ddqd0 - _rest_acceleration(scenario)
    M0 = np.asarray(plant.M(q0), dtype=float)
    bias = (np.asarray(plant.C(q0, dq0), dtype=float) @ dq0 + np.asarray(plant.G(q0), dtype=float).ravel()
            + np.asarray(plant.F(dq0), dtype=float).ravel()
            - np.asarray(build_disturbance(scenario.disturbance)(0.0), dtype=float).ravel())
    joints = []
    names = scenario.nominal.links().joint_names
    for i in range(n):
        forced = 0.0
        dv = abs(gap_v[i]) if abs(gap_v[i]) > START_GAP_TOL else 0.0
        if dv > 0:
            if limit is None:
                forced = 0.0
            else:
                s = math.copysign(1.0, gap_v[i])
                # the joint alone: its own limit against its own share of the bias, over M_ii
                reach = (limit[i] - s * bias[i]) / M0[i, i] - s * ddqd0[i]
                settle = math.sqrt(2.0 * Jm[i] / K[i])
                forced = dv * settle / 2 + (dv * dv / (2 * reach) if reach > 0 else math.inf)
        k = int(np.argmax(np.abs(ff[i])))
        joints.append(JointNeed(
            joint=names[i], tau_peak=float(np.abs(ff[i]).max()), tau_peak_t=float(ts[k]),
            tau_rms=float(np.sqrt(np.mean(ff[i] ** 2))), link_peak=float(np.abs(link[i]).max()),
            limit=None if limit is None else float(limit[i]), motor_acc_peak=float(np.abs(acc[i]).max()),
            motor_acc_budget=None if limit is None else float(limit[i] / Jm[i]),
            start_velocity_gap=float(dv), start_accel_gap=float(abs(gap_a[i])), forced_error=float(forced),
            ka=float(scenario.gains.ka[i])))
    method = (f"tau_ff = Jm ddqm_d + K (qm_d - q_d) along q_d of the simulated plant (friction and tau_d in), "
              f"{samples} samples at {rate:g}/s; the start's forced error a rigid-arm estimate with the springs' "
              "settling time (verification/task_needs.py)")
    return TaskNeeds(joints=tuple(joints), samples=samples, rate=rate, method=method)


@dataclass(frozen=True)
class JointSensing:
    """One joint's encoders against what the controller must resolve (None: counts not stated).

    Attributes
    ----------
    joint : str
    link_step, motor_step : float or None
        2 pi / counts [rad], the scenario's ``[sensors]`` counts.
    ka : float
        The output bound [rad].
    """

    joint: str
    link_step: float | None
    motor_step: float | None
    ka: float

    def line(self) -> str:
        def side(name: str, step: float | None) -> str:
            if step is None:
                return f"{name} encoder counts not stated"
            return (f"{name} encoder {2 * math.pi / step:,.0f} counts ({step:.3g} rad: ka is {self.ka / step:.3g} counts, "
                    f"the tail target {TAIL_TARGET:g} rad is {TAIL_TARGET / step:.3g} of a count)")
        return f"{self.joint}: {side('link', self.link_step)}; {side('motor', self.motor_step)}"


@dataclass(frozen=True)
class Sensing:
    """What the controller needs to sense against what the scenario's ``[sensors]`` declares:
    the joints' encoders (:class:`JointSensing`), what refuses the task (a signal the controller
    reads that the arm does not give, a position-only drive, a link count as coarse as ka) and
    what is only said (a count coarser than the tail target, differenced velocities)."""

    controller: str
    joints: tuple[JointSensing, ...]
    problems: tuple[str, ...]
    notes: tuple[str, ...]

    @property
    def fits(self) -> bool:
        return not self.problems


def sensing(scenario: ScenarioParams, controller: str | None = None) -> Sensing:
    """The sensing check of ``scenario`` for ``controller`` (default the scenario's): every
    signal of the registry entry's ``senses`` must be declared, the drive must take torque."""
    name = controller or scenario.controller
    entry = controller_entry(name)
    s = scenario.sensors
    problems, notes = [], []
    missing = [sig for sig in entry.senses if not s.has(sig)]
    if missing:
        keys = sorted({_SIGNAL_SOURCE[sig][0] for sig in missing})
        problems.append(f"{name} reads {', '.join(_SIGNAL_SOURCE[sig][1] for sig in missing)}, which [sensors] "
                        f"{' and '.join(keys)} = \"none\" says this arm does not measure (it needs both sides of each "
                        "spring: an encoder on the motor and one on the link)")
    if s.drive != "torque":
        problems.append(f"{name} commands motor torque, and [sensors] drive = \"{s.drive}\" says the drives take a "
                        "position set-point only (a hobby servo's own position loop): no torque controller fits them")
    names = scenario.nominal.links().joint_names
    steps = {side: None if counts is None else tuple(2 * math.pi / c for c in counts)
             for side, counts in (("link", s.counts_link), ("motor", s.counts_motor))}
    joints = []
    for i, joint in enumerate(names):
        link = None if steps["link"] is None else steps["link"][i]
        motor = None if steps["motor"] is None else steps["motor"][i]
        ka = float(scenario.gains.ka[i])
        joints.append(JointSensing(joint=joint, link_step=link, motor_step=motor, ka=ka))
        if link is not None and link >= ka:
            problems.append(f"{joint}: the link encoder's count of {link:.3g} rad is as coarse as ka = {ka:g} rad: "
                            "the output bound cannot be seen")
        elif link is not None and link > TAIL_TARGET:
            notes.append(f"{joint}: a link count of {link:.3g} rad is coarser than the tail target {TAIL_TARGET:g} rad: "
                         "the tail cannot be measured below about one count")
    if s.velocity == "differenced":
        notes.append("the velocities are differenced positions: each count becomes a velocity step of 2 pi / "
                     "(counts Ts); fjrm-cg deploy-study and tune --sampled --velocity differenced measure what it costs")
    return Sensing(controller=name, joints=tuple(joints), problems=tuple(problems), notes=tuple(notes))
