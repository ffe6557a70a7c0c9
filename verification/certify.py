"""Certified bounds (``verify --certify``): lambda_min and lambda_max of M over the joint-limit
box as proven intervals, and every evaluable gain condition's margin as a ball.

For the planar chain (every q: it has no joint limits) three hand lemmas do most of the work
(docs/verification.md "Certified bounds" gives their arguments; the tests check them
numerically):

- **the closed form**: with theta_a = q_1 + ... + q_a and mu_c = sum_{k >= c} m_k,
  M_ij = J_i [i = j] + sum_{a >= i, b >= j} mu_max(a,b) l_a l_b cos(theta_a - theta_b), so M
  depends on q only through the relative angles q_2..q_n (the reduction q_1 = 0), is even in
  them (M(-phi) = M(phi)), and every entry is a nonnegative combination of cosines;
- **Perron**: hence |M_ij(q)| <= M_ij(0) entrywise and lambda_max(M(q)) <= rho(|M(q)|) <=
  rho(M(0)) = lambda_max(M(0)): the maximum over all q is at the stretched arm, certified by
  the Rayleigh quotient below and the Collatz-Wielandt bound above;
- **the Schur floor**: M = D + U^T (A o Cos) U with U_ai = [a >= i], A_ab = mu_max(a,b) l_a l_b
  (positive semidefinite: a sum of rank-one terms) and Cos_ab = cos(theta_a - theta_b) (a Gram
  matrix), so by Schur's product inequality M(q) >= D + lambda_min(A) U^T U for every q.

lambda_min is then found by a branch-and-bound **Taylor box search** over the relative angles:
on each box the closed-form M is enclosed by its mean-value form (the interval evaluator's
dual balls, :mod:`verification.interval`), rotated by an exactly orthogonal Householder matrix
(rational arithmetic) whose first column is the centre's eigenvector, and bounded below by a
Schur-complement argument (:func:`box_lower_bound`); the centre's Rayleigh quotient bounds the
minimum above.  A URDF arm takes the same search on its own CRBA graph over its joint-limit
box, for both extremes.  The search stops when the interval is narrow enough
(:data:`CERTIFY_REL_WIDTH`), when a caller's test says the verdicts are decided, or at the
stated time cap.
"""

from __future__ import annotations

import heapq
import itertools
import math
import sys
import time
from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from symbolic import ArmParams, DnismcoGains, PlantParams, build_plant

from .conditions import CONDITIONS, Condition, condition_inputs, plant_symbols
from .interval import compile_sx, evaluate, evaluate_dual, interval_ball, require_flint, switches

__all__ = ["CERTIFY_REL_WIDTH", "CERTIFY_TIME_CAP", "CERTIFY_BOX_BUDGET", "CertifiedInterval", "CertifiedInertia",
           "closed_form_mass_matrix", "schur_floor", "perron_lambda_max", "box_lower_bound", "lambda_min_search",
           "point_upper_bound", "certify_inertia", "CertifiedMargin", "certify_conditions", "lower_float", "upper_float",
           "CERTIFY_DECIDED_WIDTH", "CertifiedStudy", "certify_study"]

#: The search stops when (hi - lo) <= this fraction of |hi|: the issue asks 1e-3 for n <= 3.
CERTIFY_REL_WIDTH = 1e-4
#: Boxes each extreme's search evaluates at most (issue 33: a budget, not wall time, so that a run
#: gives the same interval on any machine and load).  n <= 3 needs a few hundred; the Panda's two
#: searches take about 2 x 55 s on 2 cores at this budget (docs/verification.md "Certified bounds").
CERTIFY_BOX_BUDGET = 10_000
#: No wall-time cap by default: ``--certify-time`` adds one (its result then depends on the machine).
CERTIFY_TIME_CAP = None
#: The caller's stop test is asked once per this many boxes (it evaluates every condition).
STOP_EVERY = 200


#: :func:`lower_float` steps down at most this many times (each step doubles): a bound in a
#: bounded number of steps, never a loop on a ball beyond the double range (issue 33).
LOWER_FLOAT_STEPS = 64


def lower_float(x) -> float:
    """A double below every point of the arb ball ``x`` (a certified lower bound): -inf for a
    ball that is not finite or reaches below the doubles, the largest double for one wholly
    above them."""
    arb = require_flint().arb
    if not x.is_finite():
        return -math.inf
    big = sys.float_info.max
    if arb(big) <= x:               # every point above the largest double: it is a lower bound
        return big
    f = float(x.mid()) - float(x.rad())     # may round to -inf or +-big: checked below
    if not math.isfinite(f):
        return -math.inf
    step = max(abs(f) * 2.0 ** -50, 2.0 ** -1070)
    for _ in range(LOWER_FLOAT_STEPS):
        if arb(f) <= x:             # arb's <= is certain: f is below every point of x
            return f
        f -= step
        step *= 2.0
        if not math.isfinite(f):
            break
    return -math.inf


def upper_float(x) -> float:
    """The smallest double found above every point of the arb ball ``x`` (a certified upper bound)."""
    return -lower_float(-x)


@dataclass(frozen=True)
class CertifiedInterval:
    """A proven enclosure lo <= value <= hi and how it was obtained."""

    lo: float
    hi: float
    method: str
    boxes: int = 0
    seconds: float = 0.0
    capped: bool = False          # the time (or box) cap stopped the search before the target width

    @property
    def rel_width(self) -> float:
        return (self.hi - self.lo) / max(abs(self.hi), 1e-300)

    def as_dict(self) -> dict:
        return {**asdict(self), "rel_width": self.rel_width}


@dataclass(frozen=True)
class CertifiedInertia:
    """Certified lambda_min and lambda_max of M over ``domain``."""

    lambda_min: CertifiedInterval
    lambda_max: CertifiedInterval
    domain: str

    def as_dict(self) -> dict:
        return {"lambda_min": self.lambda_min.as_dict(), "lambda_max": self.lambda_max.as_dict(),
                "domain": self.domain}


# ---- the planar chain's closed form ---------------------------------------------------------------

def closed_form_mass_matrix(n: int) -> ca.Function:
    """M of the planar chain (eq. (1), docs/readings.md) in the closed form of the module
    docstring, as ``M(phi, l, m, J)``: phi (n-1,) the relative angles q_2..q_n, l, m, J (n,) the
    lengths, tip masses and link inertias (inputs, so that a certificate uses the plant's doubles
    exactly instead of rounded products)."""
    phi = ca.SX.sym("phi", max(n - 1, 1))
    l, m, J = ca.SX.sym("l", n), ca.SX.sym("m", n), ca.SX.sym("J", n)
    mu = [sum(m[k] for k in range(c, n)) for c in range(n)]

    def cos_ab(a: int, b: int):
        """cos(theta_a - theta_b) = cos(phi_{min+1} + ... + phi_max) (0-based links a, b)."""
        lo_, hi_ = min(a, b), max(a, b)
        if lo_ == hi_:
            return 1
        return ca.cos(sum(phi[k - 1] for k in range(lo_ + 1, hi_ + 1)))

    M = ca.SX(n, n)
    for i in range(n):
        for j in range(i, n):
            e = J[i] if i == j else ca.SX(0)
            for a in range(i, n):
                for b in range(j, n):
                    e = e + mu[max(a, b)] * l[a] * l[b] * cos_ab(a, b)
            M[i, j] = e
            M[j, i] = e
    return ca.Function("fjrm_closed_form_M", [phi, l, m, J], [M], ["phi", "l", "m", "J"], ["M"])


def _exact_balls(values: Sequence[float]) -> list:
    arb = require_flint().arb
    return [arb(float(v)) for v in values]


def _ball_matrix(entries: list, n: int):
    """An arb_mat from a column-major list of n*n balls."""
    flint = require_flint()
    return flint.arb_mat([[entries[i + n * j] for j in range(n)] for i in range(n)])


def _householder(v: np.ndarray):
    """An exactly orthogonal symmetric H (rationals, as an arb_mat) whose first column is
    -+v/|v| up to the rounding of v: H = I - 2 u u^T / u^T u, u = v + sign(v_1) |v| e_1 in fmpq."""
    flint = require_flint()
    fmpq = flint.fmpq
    n = len(v)
    vq = [fmpq(*float(x).as_integer_ratio()) for x in v]
    s = 1 if v[0] >= 0 else -1
    norm = float(np.linalg.norm(v))
    u = list(vq)
    u[0] = u[0] + s * fmpq(*norm.as_integer_ratio())     # any rational here keeps H exactly orthogonal
    uu = sum(x * x for x in u)
    H = flint.fmpq_mat(n, n)
    for i in range(n):
        for j in range(n):
            H[i, j] = (1 if i == j else 0) - 2 * u[i] * u[j] / uu
    return flint.arb_mat(H)


def _gershgorin_lower(N, start: int = 0) -> object:
    """min_i (N_ii - sum_{j != i} |N_ij|) over rows i >= start of the trailing block (an arb)."""
    n = N.nrows()
    best = None
    for i in range(start, n):
        r = N[i, i]
        for j in range(start, n):
            if j != i:
                r = r - abs(N[i, j])
        best = r if best is None else best.min(r)
    return best


def _mid_array(N) -> np.ndarray:
    n = N.nrows()
    return np.array([[float(N[i, j].mid()) for j in range(n)] for i in range(n)])


def _ball_lambda_min_lower(N, *, rotate: bool = True) -> object:
    """A certified lower bound (an arb) of lambda_min over every symmetric matrix in the ball
    matrix N.  With ``rotate``, N is first turned by the exactly orthogonal Householder matrix
    of its midpoint's least eigenvector (the spectrum is kept); then with alpha = N_11,
    b = N_2:,1 and C = N_2:,2: and c <= lambda_min(C) (this function again, on C), every
    t <= alpha - |b|^2/(c - alpha) keeps N - t I positive semidefinite (Schur complement)
    when c > alpha; the Gershgorin bound of N is taken when it is higher."""
    arb = require_flint().arb
    n = N.nrows()
    if n == 1:
        return N[0, 0]
    if rotate:
        _, V = np.linalg.eigh(_mid_array(N))
        H = _householder(V[:, 0])
        N = H * N * H
    gersh = _gershgorin_lower(N)
    alpha_lo = arb(lower_float(N[0, 0]))
    beta2 = arb(0)
    for i in range(1, n):
        beta2 = beta2 + arb(upper_float(abs(N[i, 0]))) ** 2
    C = require_flint().arb_mat([[N[i, j] for j in range(1, n)] for i in range(1, n)])
    c_lo = arb(lower_float(_ball_lambda_min_lower(C)))
    if c_lo > alpha_lo:
        t = alpha_lo - beta2 / (c_lo - alpha_lo)
        return t.max(gersh)
    return gersh


def box_lower_bound(comp, params: list, lo: Sequence[float], hi: Sequence[float], M_num: Callable,
                    sign: float = 1.0) -> tuple[float, float]:
    """(certified lower bound of lambda_min(sign M) over the box [lo, hi], certified upper bound
    of lambda_min(sign M) at the box's centre) for ``comp`` a compiled Function
    M(x, *params) (x the box's variables).

    M over the box is enclosed by its mean-value form M(c) + sum_k dM/dx_k(box)(x_k - c_k),
    rotated by an exactly orthogonal Householder H whose first column is the centre's least
    eigenvector (so H M H keeps the spectrum), and bounded by :func:`_ball_lambda_min_lower`."""
    arb = require_flint().arb
    k = len(lo)
    centre = [0.5 * (a + b) for a, b in zip(lo, hi)]
    Mc = sign * np.asarray(M_num(centre))
    n = Mc.shape[0]
    w, V = np.linalg.eigh(0.5 * (Mc + Mc.T))
    H = _householder(V[:, 0])
    vals_c = evaluate(comp, [[arb(x) for x in centre], *params])[0]
    box = [interval_ball(a, b) for a, b in zip(lo, hi)]
    vals_b, grads = evaluate_dual(comp, [box, *params], [(0, i) for i in range(k)])
    s = arb(sign)
    Nc = H * _ball_matrix([s * v for v in vals_c], n) * H
    plain = H * _ball_matrix([s * v for v in vals_b[0]], n) * H
    poisoned = any(not g.is_finite() for row in grads[0] for g in row)
    if poisoned:          # a branch inside the box: the plain enclosure
        N, score = plain, [b - a for a, b in zip(lo, hi)]
    else:
        N = Nc
        for i in range(k):
            d = _ball_matrix([s * g[i] for g in grads[0]], n)
            N = N + (H * d * H) * (box[i] - arb(centre[i]))
        # Both contain the range of H M H over the box: their intersection does too, and on a
        # large box (sin, cos over a wide angle) the plain one is the tighter in places.
        N = require_flint().arb_mat([[N[i, j].intersection(plain[i, j]) for j in range(n)] for i in range(n)])
        # What each side adds to the enclosure's width: the largest |dM/dx_k| over the box times
        # its width (the search splits the side that adds the most, not the widest).
        score = [max(float(abs(g[i]).upper()) for g in grads[0]) * (b - a) for i, (a, b) in enumerate(zip(lo, hi))]
    low = _ball_lambda_min_lower(N, rotate=False)
    return lower_float(low), upper_float(Nc[0, 0]), score


def point_upper_bound(comp, params: list, x: Sequence[float], M_num: Callable, sign: float = 1.0) -> float:
    """A certified upper bound of lambda_min(sign M(x)) at the point x: the Rayleigh quotient of
    the first column of an exactly orthogonal Householder matrix (a unit vector in exact
    arithmetic) built from the numerical least eigenvector."""
    arb = require_flint().arb
    Mx = sign * np.asarray(M_num(list(x)))
    _, V = np.linalg.eigh(0.5 * (Mx + Mx.T))
    H = _householder(V[:, 0])
    vals = evaluate(comp, [[arb(float(v)) for v in x], *params])[0]
    return upper_float((H * _ball_matrix([arb(sign) * v for v in vals], Mx.shape[0]) * H)[0, 0])


def lambda_min_search(M: ca.Function, params: Sequence[Sequence[float]], lo: Sequence[float], hi: Sequence[float],
                      *, sign: float = 1.0, rel_width: float = CERTIFY_REL_WIDTH, time_cap: float | None = CERTIFY_TIME_CAP,
                      max_boxes: int = CERTIFY_BOX_BUDGET, floor: float = -math.inf,
                      stop: Callable[[float, float], bool] | None = None, what: str = "",
                      candidates: Sequence[Sequence[float]] = ()) -> CertifiedInterval:
    """Certified min over the box [lo, hi] of lambda_min(sign M(x, *params)) by branch and
    bound on :func:`box_lower_bound`: the box of lowest bound is split in two along the side that
    adds the most to its enclosure (largest |dM/dx_k| over the box times the width: a side M does
    not depend on is never split) until the lowest bound is within ``rel_width`` of the best
    centre value, or ``stop(lo, hi)`` says the interval is enough, or ``max_boxes`` boxes (the
    deterministic budget) or the optional ``time_cap`` seconds pass.
    ``floor`` is a lower bound known otherwise (the Schur floor), used when it is higher;
    ``candidates`` are points whose certified Rayleigh quotients start the upper bound (the
    box's corners are natural ones).  ``stop`` is asked every :data:`STOP_EVERY` boxes."""
    comp = compile_sx(M)
    sw = switches(comp)
    if sw:      # poisoned derivatives there (verification/interval.py): the plain enclosure on those boxes
        what += f"; the graph has switches ({', '.join(sw)}): a box across one takes the plain enclosure"
    pballs = [_exact_balls(p) for p in params]
    M_num = lambda x: M(x, *params)      # noqa: E731
    t0 = time.perf_counter()
    L, U, score = box_lower_bound(comp, pballs, lo, hi, M_num, sign)
    heap = [(L, tuple(lo), tuple(hi), tuple(score))]
    best_upper = U
    for x in candidates:
        best_upper = min(best_upper, point_upper_bound(comp, pballs, x, M_num, sign))
    boxes = 1
    capped = False
    reason = "the target width reached"
    while True:
        lowest = heap[0][0]
        gap = best_upper - max(lowest, floor)
        if gap <= rel_width * abs(best_upper):
            break
        if stop is not None and boxes % STOP_EVERY < 2 and stop(max(lowest, floor), best_upper):
            reason = "every verdict that uses it decided"
            break
        if boxes >= max_boxes:
            capped, reason = True, f"the budget of {max_boxes} boxes"
            break
        if time_cap is not None and time.perf_counter() - t0 > time_cap:
            capped, reason = True, f"the {time_cap:g} s cap (machine-dependent)"
            break
        _, blo, bhi, bscore = heapq.heappop(heap)
        d = int(np.argmax(bscore))
        mid = 0.5 * (blo[d] + bhi[d])
        for a, b in ((blo[d], mid), (mid, bhi[d])):
            nlo, nhi = list(blo), list(bhi)
            nlo[d], nhi[d] = a, b
            L, U, score = box_lower_bound(comp, pballs, nlo, nhi, M_num, sign)
            boxes += 1
            best_upper = min(best_upper, U)
            heapq.heappush(heap, (L, tuple(nlo), tuple(nhi), tuple(score)))
    lowest = max(heap[0][0], floor)
    return CertifiedInterval(lo=min(lowest, best_upper), hi=best_upper,
                             method=f"Taylor box search{what}: boxes {boxes}, mean-value form of M on each box, "
                                    "Householder rotation to the centre's eigenvector and a Schur-complement "
                                    f"bound; the centre's Rayleigh quotient above; stopped by {reason}",
                             boxes=boxes, seconds=time.perf_counter() - t0, capped=capped)


def _plant_vectors(plant: PlantParams) -> list[list[float]]:
    return [list(plant.lengths), list(plant.masses), list(plant.link_inertias)]


def perron_lambda_max(plant: PlantParams) -> CertifiedInterval:
    """lambda_max of M over all q for the planar chain: lambda_max(M(0)) (the Perron lemma of the
    module docstring), enclosed by the Rayleigh quotient of the Perron vector x below and the
    Collatz-Wielandt bound max_i (M(0) x)_i / x_i above."""
    flint = require_flint()
    arb = flint.arb
    n = plant.n
    t0 = time.perf_counter()
    comp = compile_sx(closed_form_mass_matrix(n))
    vals = evaluate(comp, [_exact_balls([0.0] * max(n - 1, 1)), *map(_exact_balls, _plant_vectors(plant))])[0]
    A = _ball_matrix(vals, n)
    if not all(A[i, j] >= 0 for i in range(n) for j in range(n)):
        raise ValueError("perron_lambda_max: M(0) has an entry not proven nonnegative")
    Mn = np.asarray(closed_form_mass_matrix(n)([0.0] * max(n - 1, 1), *_plant_vectors(plant)))
    w, V = np.linalg.eigh(Mn)
    x = np.abs(V[:, -1]) + 1e-300
    xb = [arb(float(v)) for v in x]
    Ax = [sum((A[i, j] * xb[j] for j in range(n)), arb(0)) for i in range(n)]
    upper = max(upper_float(Ax[i] / xb[i]) for i in range(n))
    rq = sum((xb[i] * Ax[i] for i in range(n)), arb(0)) / sum((v * v for v in xb), arb(0))
    return CertifiedInterval(lo=lower_float(rq), hi=upper, method="Perron: lambda_max(M(q)) <= rho(M(0)) for all q "
                             "(M(0) >= |M(q)| entrywise, closed form); Rayleigh quotient of the Perron vector below, "
                             "Collatz-Wielandt bound above", boxes=0, seconds=time.perf_counter() - t0)


def schur_floor(plant: PlantParams) -> float:
    """A certified lower bound of lambda_min(M(q)) over all q for the planar chain:
    lambda_min(D + lambda_min(A) U^T U) (the Schur lemma of the module docstring), with
    lambda_min(A) >= 0 floored at 0 (A is positive semidefinite by construction)."""
    flint = require_flint()
    arb = flint.arb
    n = plant.n
    l, m, J = (_exact_balls(v) for v in _plant_vectors(plant))
    mu = [sum(m[c:], arb(0)) for c in range(n)]
    A = flint.arb_mat([[mu[max(a, b)] * l[a] * l[b] for b in range(n)] for a in range(n)])
    lam_A = _ball_lambda_min_lower(A)
    lam_A = arb(max(lower_float(lam_A), 0.0))
    U = flint.arb_mat([[arb(1) if a >= i else arb(0) for i in range(n)] for a in range(n)])
    F = U.transpose() * U * lam_A
    for i in range(n):
        F[i, i] = F[i, i] + J[i]
    return lower_float(_ball_lambda_min_lower(F))


def _arm_box(plant: ArmParams) -> tuple[np.ndarray, np.ndarray]:
    lim = plant.links().limits
    lo = np.array([a if np.isfinite(a) else -np.pi for a in lim.lower])
    hi = np.array([b if np.isfinite(b) else np.pi for b in lim.upper])
    return lo, hi


def certify_inertia(plant: PlantParams | ArmParams, *, time_cap: float | None = CERTIFY_TIME_CAP,
                    max_boxes: int = CERTIFY_BOX_BUDGET, rel_width: float = CERTIFY_REL_WIDTH,
                    stop_min: Callable[[float, float], bool] | None = None,
                    stop_max: Callable[[float, float], bool] | None = None,
                    on_extreme: Callable[[str, CertifiedInterval], None] | None = None) -> CertifiedInertia:
    """Certified lambda_min and lambda_max of M: over all q for the planar chain (lambda_max by
    :func:`perron_lambda_max`, lambda_min by :func:`lambda_min_search` over the relative angles,
    phi_2 in [0, pi] by M(-phi) = M(phi), floored by :func:`schur_floor`), over the joint-limit
    box for a URDF arm (both by the box search on its CRBA graph; a continuous joint over one
    turn; lambda_max first, so that the lambda_min search's stop test knows it).  Each search
    evaluates at most ``max_boxes`` boxes.  ``stop_min``/``stop_max`` end a search early when
    its interval decides what the caller needs; ``on_extreme("lmin" | "lmax", interval)`` is
    told each extreme once it is known (so that the other search's stop test can use it)."""
    tell = on_extreme if on_extreme is not None else (lambda which, ci: None)
    n = plant.n
    if isinstance(plant, ArmParams):
        q = ca.SX.sym("q", n)
        M = ca.Function("fjrm_arm_M", [q], [build_plant(plant).M(q)])
        lo, hi = _arm_box(plant)
        corners = [list(c) for c in itertools.product(*zip(lo, hi))] if n <= 10 else []
        neg = lambda_min_search(M, [], lo, hi, sign=-1.0, rel_width=rel_width, time_cap=time_cap, max_boxes=max_boxes,
                                candidates=corners, stop=None if stop_max is None else (lambda a, b: stop_max(-b, -a)),
                                what=f" of -M over the joint-limit box ({n} joints, CRBA graph)")
        lmax = CertifiedInterval(lo=-neg.hi, hi=-neg.lo, method=neg.method, boxes=neg.boxes, seconds=neg.seconds,
                                 capped=neg.capped)
        tell("lmax", lmax)
        lmin = lambda_min_search(M, [], lo, hi, rel_width=rel_width, time_cap=time_cap, max_boxes=max_boxes,
                                 stop=stop_min, candidates=corners,
                                 what=f" over the joint-limit box ({n} joints, CRBA graph)")
        tell("lmin", lmin)
        return CertifiedInertia(lambda_min=lmin, lambda_max=lmax, domain="over the joint-limit box (certified)")
    if n == 1:
        v = plant.link_inertias[0] + plant.masses[0] * plant.lengths[0] ** 2
        arb = require_flint().arb
        b = arb(plant.link_inertias[0]) + arb(plant.masses[0]) * arb(plant.lengths[0]) ** 2
        ci = CertifiedInterval(lo=lower_float(b), hi=upper_float(b), method=f"one link: M = J + m l^2 = {v:.6g}")
        return CertifiedInertia(lambda_min=ci, lambda_max=ci, domain="over all q (certified)")
    lmax = perron_lambda_max(plant)
    tell("lmax", lmax)
    floor = schur_floor(plant)
    lo = [0.0] + [-math.pi] * (n - 2)
    hi = [math.pi] * (n - 1)
    found = lambda_min_search(closed_form_mass_matrix(n), _plant_vectors(plant), lo, hi, rel_width=rel_width,
                              time_cap=time_cap, max_boxes=max_boxes, floor=floor, stop=stop_min,
                              candidates=[list(c) for c in itertools.product((0.0, math.pi), repeat=n - 1)],
                              what=f" over the relative angle{'s q2..q' + str(n) if n > 2 else ' q2'} (q2 in [0, pi] by symmetry), closed form")
    method = found.method + f"; the Schur floor {floor:.6g} below" + (" (it sets the lower end)"
                                                                         if found.lo <= floor else "")
    lmin = CertifiedInterval(lo=max(found.lo, floor), hi=found.hi, method=method, boxes=found.boxes,
                             seconds=found.seconds, capped=found.capped)
    return CertifiedInertia(lambda_min=lmin, lambda_max=lmax, domain="over all q (certified)")


# ---- certified margins ----------------------------------------------------------------------------

@dataclass(frozen=True)
class CertifiedMargin:
    """A condition's margin lhs - rhs as a proven interval for one gain set, and the verdict:
    ``proven holds``, ``proven violated``, ``undecided`` or ``not evaluable``.  For a per-joint
    condition the interval is the hardest entry's (lowest upper end)."""

    key: str
    gain_set: str
    lo: float | None
    hi: float | None
    verdict: str
    entry: int | None = None
    note: str = ""              # why an end is infinite (a ball beyond the double range)

    def as_dict(self) -> dict:
        return asdict(self)


def _verdict(lo: float, hi: float, strict: bool) -> str:
    if (lo > 0) if strict else (lo >= 0):
        return "proven holds"
    if (hi <= 0) if strict else (hi < 0):
        return "proven violated"
    return "undecided"


def certify_conditions(gains: DnismcoGains, plant: PlantParams | ArmParams, gain_set: str,
                       inertia: CertifiedInertia, *,
                       conditions: tuple[Condition, ...] = CONDITIONS) -> list[CertifiedMargin]:
    """Every condition's margin as a ball: the condition graph replayed by the interval
    evaluator with the gains and Jm, K as exact doubles and lambda_min, lambda_max as the
    certified intervals of ``inertia``."""
    arb = require_flint().arb
    n = plant.n
    sym = condition_inputs(type(gains), n)
    psym = plant_symbols(n)
    ins = list(sym.values()) + list(psym.values())
    pl = {"lmin": [interval_ball(inertia.lambda_min.lo, inertia.lambda_min.hi)],
          "lmax": [interval_ball(inertia.lambda_max.lo, inertia.lambda_max.hi)],
          "Jm": _exact_balls(plant.motor_inertias), "K": _exact_balls(plant.stiffness)}
    args = [_exact_balls(np.atleast_1d(np.asarray(getattr(gains, k), dtype=float))) for k in sym] + [pl[k] for k in psym]
    out = []
    for c in conditions:
        if not c.evaluable or c.build is None:
            out.append(CertifiedMargin(key=c.key, gain_set=gain_set, lo=None, hi=None, verdict="not evaluable"))
            continue
        lhs, rhs = (ca.SX(v) for v in c.build(sym, psym))
        m = max(lhs.numel(), rhs.numel())
        lhs = lhs if lhs.numel() == m else ca.repmat(lhs, m, 1)
        rhs = rhs if rhs.numel() == m else ca.repmat(rhs, m, 1)
        f = ca.Function("fjrm_condition_margin", ins, [lhs - rhs])
        balls = evaluate(f, args)[0]
        ends = [(lower_float(b), upper_float(b)) for b in balls]
        verdicts = [_verdict(a, b, c.strict) for a, b in ends]
        if "proven violated" in verdicts:
            i = verdicts.index("proven violated")
            v = "proven violated"
        elif all(x == "proven holds" for x in verdicts):
            i = int(np.argmin([a for a, _ in ends]))
            v = "proven holds"
        else:
            i = verdicts.index("undecided")
            v = "undecided"
        lo_i, hi_i = ends[i]
        note = ("" if math.isfinite(lo_i) and math.isfinite(hi_i) and abs(lo_i) < sys.float_info.max
                and abs(hi_i) < sys.float_info.max else
                "the margin's ball reaches beyond the double range: its ends are the nearest certified doubles "
                "(-inf/+inf, or +-1.8e308 for a ball wholly beyond them)")
        out.append(CertifiedMargin(key=c.key, gain_set=gain_set, lo=lo_i, hi=hi_i, verdict=v,
                                   entry=i + 1 if m > 1 else None, note=note))
    return out


#: A search whose verdicts are all decided still runs until its interval is this narrow
#: (relative): the issue asks lambda intervals at most 1e-3 wide for n <= 3.
CERTIFY_DECIDED_WIDTH = 1e-3


@dataclass(frozen=True)
class CertifiedStudy:
    """``verify --certify``: the certified lambda(M) intervals and every gain set's certified
    margins, with the time taken and the cap each search had."""

    inertia: CertifiedInertia
    margins: dict[str, list[CertifiedMargin]]
    seconds: float
    time_cap: float | None
    max_boxes: int = CERTIFY_BOX_BUDGET

    @property
    def undecided(self) -> list[tuple[str, str]]:
        """(gain set, condition key) of every evaluable condition left undecided."""
        return [(name, m.key) for name, rows in self.margins.items() for m in rows if m.verdict == "undecided"]

    def as_dict(self) -> dict:
        return {"inertia": self.inertia.as_dict(), "margins": self.margins, "seconds": self.seconds,
                "time_cap": self.time_cap, "max_boxes": self.max_boxes, "undecided": self.undecided}


def _uses(which: str, conditions: tuple[Condition, ...], gains_type: type, n: int) -> tuple[Condition, ...]:
    sym, psym = condition_inputs(gains_type, n), plant_symbols(n)
    return tuple(c for c in conditions if c.evaluable and c.build is not None
                 and ca.depends_on(ca.vertcat(*(ca.SX(v) for v in c.build(sym, psym))), psym[which]))


def certify_study(gain_sets: dict[str, DnismcoGains], plant: PlantParams | ArmParams, *,
                  time_cap: float | None = CERTIFY_TIME_CAP, max_boxes: int = CERTIFY_BOX_BUDGET,
                  conditions: tuple[Condition, ...] = CONDITIONS) -> CertifiedStudy:
    """Certified lambda_min, lambda_max of M (:func:`certify_inertia`) and every gain set's
    certified margins (:func:`certify_conditions`).  Each box search stops once every condition
    that uses its extreme is decided for every gain set (and, for n <= 3, its interval is within
    :data:`CERTIFY_DECIDED_WIDTH` relative), at its target width, after ``max_boxes`` boxes, or
    at the optional ``time_cap`` seconds."""
    t0 = time.perf_counter()
    n = plant.n
    gtype = type(next(iter(gain_sets.values())))
    wide = CertifiedInterval(lo=-1e300, hi=1e300, method="")
    known: dict[str, CertifiedInterval] = {}

    def decider(which: str):
        users = _uses(which, conditions, gtype, n)

        def stop(lo: float, hi: float) -> bool:
            if n <= 3 and (hi - lo) > CERTIFY_DECIDED_WIDTH * abs(hi):
                return False
            ci = CertifiedInterval(lo=lo, hi=hi, method="")
            inertia = CertifiedInertia(lambda_min=ci if which == "lmin" else known.get("lmin", wide),
                                       lambda_max=ci if which == "lmax" else known.get("lmax", wide), domain="")
            return all(m.verdict != "undecided" for name, g in gain_sets.items()
                       for m in certify_conditions(g, plant, name, inertia, conditions=users))
        return stop

    inertia = certify_inertia(plant, time_cap=time_cap, max_boxes=max_boxes, stop_min=decider("lmin"),
                              stop_max=decider("lmax"), on_extreme=known.__setitem__)
    margins = {name: certify_conditions(g, plant, name, inertia, conditions=conditions) for name, g in gain_sets.items()}
    return CertifiedStudy(inertia=inertia, margins=margins, seconds=time.perf_counter() - t0, time_cap=time_cap,
                          max_boxes=max_boxes)
