"""Levenberg-Marquardt over residuals that cost a walk each, evaluated in parallel batches.

The caller gives `evaluate(points) -> residual vectors` for a batch of points (a vector, or
None where the point cannot be evaluated: the model fell). Points are in scaled coordinates
z (each parameter in units of its finite-difference step, z = 0 the start), so one step of
one unit is a comparable change in every parameter. Each iteration is two batches:

1. the Jacobian by central differences, z +- e_i (2 p walks at once); a side that fails is
   replaced by the other one (a one-sided difference), and both failing is an error; a column
   whose two sides disagree (a jump of the figures within the step) is taken again over half
   the step (2 walks more each time, SIDES_AGREE);
2. the Marquardt step dz = -(J'J + lambda diag(J'J))^-1 J'r for DAMPING_TRIALS values of
   lambda at once (lambda/10, lambda, 10 lambda); the best that lowers the cost is taken
   and its lambda kept; if none does, lambda grows 100-fold and the step is tried again
   (without a new Jacobian).

It stops when a step moves every parameter by less than STEP_TOLERANCE_SD of its standard
deviation, or lowers the cost by less than COST_TOLERANCE of itself, or after
`max_iterations`; the Jacobian is then taken once more at the final point for the
uncertainty.

The uncertainty is the least-squares estimate's response to the noise of its residuals,

    cov(z) = c (J'J)^-1 J' (S_data + S_real + S_model) J (J'J)^-1

and not the textbook s^2 (J'J)^-1, which holds for independent residuals of equal variance.
These are not: the points of a trace move together, and so do a step's figures. Three noises:

- S_data, the covariance of the data's means (the caller's; for a log, from its per-step
  figures, in residual units: 1 on the diagonal);
- S_model, the model's own: a walk's figures are a rough function of the parameters. A change
  far below the finite-difference step moves the heel strikes against the telemetry's 20 ms
  frames and the counts' edges, and the figures jump by about their standard error (fitting
  a log of the simulator itself, the cost at the exact parameters is 1.7 over 128 residuals,
  and 50-700 a 0.06 % change away). So NOISE_PROBES points NOISE_PROBE_SIZE units from the fit
  in random (seeded) directions are walked, and S_model is the sample covariance of their
  residuals (the smooth part moves by about 0.01 J there: nothing);
- S_real, what the data's own realisation adds beyond S_data: the data is ONE walk, and its
  means carry one walk's jitter. S_data sees only the part that varies from step to step; a
  heel strike a millisecond off moves the steps after it together. The caller's
  `realisations(probes)` gives the residuals of the single walks the probes averaged (the
  model's one-walk scatter, S_one; without it the data is not a walk of the model, e.g. a
  study's published figures, and S_real = 0), and S_real = psd(S_one - S_data), the part of S_one that S_data does not already hold (eigenvalues
  clipped at 0): the data's variance is taken as the larger of its step scatter and a single
  walk's scatter, direction by direction. Left out, the 2-s.d. intervals of the coverage
  test held 33 of 40 times, the CoM's errors up to 3.7 s.d.; with it, 39 of 40 (docs/fit.md,
  "Coverage").

c = max(1, mean probe cost / trace(S_data + S_real + S_model)): the probes' cost is what the
noises explain when the model can match its data (c about 1) and more when it cannot, which
widens the interval in proportion, as s^2 does in the textbook formula (reported beside it,
`covariance_iid_z`: fitting the simulator's own log it gave the body CoM a 6 times smaller
s.d. than this, and put the fitted CoM 3.6 to 14 of its s.d. from the truth; docs/fit.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from maxloop.core.errors import UserError

DAMPING_TRIALS = (0.1, 1.0, 10.0)
START_DAMPING = 1e-2
MAX_DAMPING = 1e8
STEP_TOLERANCE_SD = 0.1
COST_TOLERANCE = 1e-4
NOISE_PROBES = 8             # at least; two per parameter if there are more
NOISE_PROBE_SIZE = 0.01      # units of z (a 0.03 % change of a parameter at the default 3 % step)
PROBE_SEED = 12
# A column's two one-sided differences farther apart in size than SIDES_AGREE times, and by
# more than JUMP_RMS standard errors rms over the residuals (a walk's jitter is about one:
# a parameter the figures barely see is not a jump), straddle a jump of the figures on one
# side (a smooth function's differ by its curvature and the jitter): the column is taken
# again over half the step, down to MIN_JACOBIAN_STEP. With the
# knee as built, 0.6 of a 3 % step below the recovery test's fit the figures jump (the one
# side's difference 5 times the other's), and the central difference over the jump made the
# stiffness's column 3 times its slope beside the fit and its s.d. a third (docs/fit.md,
# "A jump in the figures").
SIDES_AGREE = 2.0
JUMP_RMS = 3.0
MIN_JACOBIAN_STEP = 0.25

Evaluate = Callable[[Sequence[np.ndarray], str], list["np.ndarray | None"]]


@dataclass
class Iteration:
    iteration: int
    cost: float
    z: list[float]
    damping: float
    accepted: bool


@dataclass
class LeastSquaresResult:
    z: np.ndarray                    # the fitted point, scaled coordinates
    residuals: np.ndarray            # at z
    jacobian: np.ndarray             # d residual / d z at z, (m, p)
    cost: float                      # sum of squared residuals at z
    start_cost: float
    s2: float                        # cost / (m - p) at the fitted point (the search's pick)
    misfit: float                    # c: mean probe cost / trace(S_data + S_real + S_model)
    probe_costs: list[float]
    covariance_iid_z: np.ndarray     # the textbook s^2 (J'J)^-1, for comparison
    covariance_z: np.ndarray         # the module text's (pseudo-inverse if J'J is singular)
    determined: np.ndarray           # bool per parameter: J'J has rank in its direction
    jacobian_steps_z: np.ndarray     # the final Jacobian's step per column (1, or less at a jump)
    iterations: list[Iteration] = field(default_factory=list)
    converged: bool = False
    stop_reason: str = ""
    evaluations: int = 0

    @property
    def dof(self) -> int:
        return len(self.residuals) - len(self.z)

    @property
    def sd_z(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.covariance_z), 0.0))


def _cost(r: np.ndarray | None) -> float:
    return exact_dot(r, r) if r is not None and np.all(np.isfinite(r)) else math.inf


# ---- the search's arithmetic, the same on every machine --------------------------------------
# The search's path (which step is taken, where the next walks go) is computed without BLAS:
# OpenBLAS picks its kernel by CPU (OPENBLAS_CORETYPE), and its kernels add a dot product's
# terms in different orders, so `J.T @ J` and `solve` differ in the last bit between them. On
# this objective a last-bit change of a candidate point moves a heel strike by a millisecond
# and its figures by a standard error, and the fits under the Zen and SkylakeX kernels ended
# 2.9 s.d. apart (the recovery test passed under one and failed under the other). A sum of
# products rounded once (math.fsum of the exactly rounded products) and a Cholesky solve in
# Python floats (IEEE double, one order) give the same bits on every x86-64 CPU.
def exact_dot(a: np.ndarray, b: np.ndarray) -> float:
    """sum(a * b), correctly rounded: independent of the order of the terms."""
    return math.fsum((np.asarray(a, dtype=float) * np.asarray(b, dtype=float)).tolist())


def normal_equations(J: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J'J, J'r), each entry an exact_dot."""
    p = J.shape[1]
    A = np.empty((p, p))
    for i in range(p):
        for j in range(i, p):
            A[i, j] = A[j, i] = exact_dot(J[:, i], J[:, j])
    return A, np.array([exact_dot(J[:, i], r) for i in range(p)])


def solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x of A x = b for a symmetric positive definite A (the damped normal equations: the
    damping keeps them definite), by Cholesky in a fixed order of Python float operations."""
    n = len(b)
    a = [[float(v) for v in row] for row in A]
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = a[i][j] - math.fsum(low[i][k] * low[j][k] for k in range(j))
            if i == j:
                if not s > 0.0:
                    raise np.linalg.LinAlgError("not positive definite")
                low[i][i] = math.sqrt(s)
            else:
                low[i][j] = s / low[j][j]
    y = [0.0] * n
    for i in range(n):
        y[i] = (float(b[i]) - math.fsum(low[i][k] * y[k] for k in range(i))) / low[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - math.fsum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
    return np.array(x)


def jacobian(evaluate: Evaluate, z: np.ndarray, r0: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
    """Central differences in z (unit steps), one batch, and for a column whose two sides
    disagree (a jump in the figures within the step on one side) again over half the step,
    down to MIN_JACOBIAN_STEP; (J, walks, each column's step in units of z)."""
    p = len(z)
    h = np.ones(p)
    J = np.zeros((len(r0), p))
    todo, walks = list(range(p)), 0
    while todo:
        points = []
        for i in todo:
            e = np.zeros(p)
            e[i] = h[i]
            points += [z + e, z - e]
        rs = evaluate(points, "Jacobian")
        walks += len(points)
        again = []
        for k, i in enumerate(todo):
            J[:, i], smooth = _difference(rs[2 * k], rs[2 * k + 1], r0, h[i], i)
            if not smooth and h[i] / 2.0 >= MIN_JACOBIAN_STEP:
                h[i] /= 2.0
                again.append(i)
        todo = again
    return J, walks, h


def _difference(up: np.ndarray | None, down: np.ndarray | None, r0: np.ndarray, h: float,
                i: int) -> tuple[np.ndarray, bool]:
    """(the column i of J from the residuals h either side, whether its sides agree)."""
    ok_up, ok_down = math.isfinite(_cost(up)), math.isfinite(_cost(down))
    if ok_up and ok_down:
        assert up is not None and down is not None
        a, b = math.sqrt(_cost(up - r0)), math.sqrt(_cost(r0 - down))
        jump = max(a, b) > SIDES_AGREE * min(a, b) and abs(a - b) > JUMP_RMS * math.sqrt(len(r0))
        return (up - down) / (2.0 * h), not jump
    if ok_up:
        assert up is not None
        return (up - r0) / h, True
    if ok_down:
        assert down is not None
        return (r0 - down) / h, True
    raise UserError(f"the model cannot be evaluated a step either side of parameter {i + 1} "
                    "(it falls or stops)",
                    "give that parameter a smaller step (NAME:STEP) or start from a "
                    "parameter file nearer the log")


def _covariance(J: np.ndarray, cost: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(s^2 (J'J)^-1, determined, s^2) for s^2 = cost / (m - p)."""
    m, p = J.shape
    s2 = cost / (m - p) if m > p else math.inf
    inv, determined = _inverse(J)
    return s2 * inv, determined, s2


def _inverse(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((J'J)^-1, determined): nan rows and columns for a parameter in a direction the
    residuals do not see (a column of zeros, or columns in proportion)."""
    A, _ = normal_equations(J, np.zeros(len(J)))
    w, v = np.linalg.eigh(A)
    tiny = w <= 1e-12 * max(float(w.max()), 1e-300)
    determined = ~np.any(np.abs(v[:, tiny]) > 1e-6, axis=1) if tiny.any() else np.ones(len(A), bool)
    inv = np.linalg.pinv(A)
    for i in np.flatnonzero(~determined):
        inv[i, :] = inv[:, i] = math.nan
    return inv, determined


def noise_covariance(J: np.ndarray, probe_residuals: Sequence[np.ndarray],
                     data_covariance: np.ndarray,
                     single_residuals: Sequence[np.ndarray] | None = None,
                     misfit: bool = True) -> tuple[np.ndarray, float, np.ndarray]:
    """(cov(z), c, determined) of the module text from the probes' residual vectors and those of
    the single walks they averaged (None: the data is no walk of the model, S_real = 0).
    `misfit` False: c = 1, the
    noises alone (away from the minimum, as at a fit's start, the probes' cost is the distance
    to it, not noise)."""
    inv, determined = _inverse(J)
    R = np.array(probe_residuals)
    s_model = np.cov(R, rowvar=False) if len(R) > 1 else np.zeros_like(data_covariance)
    s_real = np.zeros_like(data_covariance)
    if single_residuals is not None and len(single_residuals) > 1:
        s_real = positive_part(np.cov(np.array(single_residuals), rowvar=False) - data_covariance)
    total = data_covariance + s_real + s_model
    c = max(1.0, float(np.mean(np.sum(R * R, axis=1))) / float(np.trace(total))) if misfit else 1.0
    B = np.nan_to_num(inv) @ J.T
    cov = c * (B @ total @ B.T)
    for i in np.flatnonzero(~determined):
        cov[i, :] = cov[:, i] = math.nan
    return cov, c, determined


def positive_part(M: np.ndarray) -> np.ndarray:
    """M with its negative eigenvalues set to 0 (M symmetric)."""
    w, v = np.linalg.eigh((M + M.T) / 2.0)
    return (v * np.maximum(w, 0.0)) @ v.T


def levenberg_marquardt(evaluate: Evaluate, p: int, *, data_covariance: np.ndarray | None = None,
                        realisations: Callable[[Sequence[np.ndarray]], Sequence[np.ndarray]] | None = None,
                        max_iterations: int = 20,
                        log: Callable[[Iteration], None] | None = None) -> LeastSquaresResult:
    """Fit from z = 0 (module text). `evaluate(points, what)` runs one batch; `what` names it
    ("start", "Jacobian", "step", "noise") for a progress display. `data_covariance`: S_data
    in residual units (default: the identity, independent residuals). `realisations(probes)`:
    the residual vectors of the single walks behind the probes' (already evaluated) residuals,
    for S_real (default: none, the data is no walk of the model)."""
    z = np.zeros(p)
    (r,) = evaluate([z], "start")
    walks = 1
    if not math.isfinite(_cost(r)):
        raise UserError("the model cannot be evaluated at the start (it falls or stops before "
                        "the log's steps are done)",
                        "start from a parameter file whose walker walks as long as the log "
                        "(--params), or fit a shorter log")
    assert r is not None
    cost = start_cost = _cost(r)
    damping = START_DAMPING
    history = [Iteration(0, cost, z.tolist(), damping, True)]
    if log:
        log(history[-1])
    J, n, steps_z = jacobian(evaluate, z, r)
    walks += n
    converged, reason = False, f"{max_iterations} iterations"
    for it in range(1, max_iterations + 1):
        A, g = normal_equations(J, r)
        D = np.diag(np.maximum(np.diag(A), 1e-12))
        while True:
            trials = [damping * f for f in DAMPING_TRIALS]
            steps = [-solve_spd(A + lam * D, g) for lam in trials]
            rs = evaluate([z + dz for dz in steps], "step")
            walks += len(rs)
            costs = [_cost(x) for x in rs]
            best = int(np.argmin(costs))
            if costs[best] < cost:
                break
            damping *= 100.0
            if damping > MAX_DAMPING:
                converged, reason = True, "no step lowers the cost (at a minimum)"
                break
        if converged:
            break
        dz, new_r, new_cost = steps[best], rs[best], costs[best]
        assert new_r is not None
        damping = trials[best]
        z = z + dz
        drop = cost - new_cost
        old_cost, cost, r = cost, new_cost, new_r
        history.append(Iteration(it, cost, z.tolist(), damping, True))
        if log:
            log(history[-1])
        J, n, steps_z = jacobian(evaluate, z, r)   # at the new point: the next step, or the sd
        walks += n
        cov, _, _ = _covariance(J, cost)
        sd = np.sqrt(np.abs(np.diag(cov)))
        with np.errstate(invalid="ignore", divide="ignore"):
            small = np.all(np.abs(dz) < STEP_TOLERANCE_SD * np.where(np.isfinite(sd), sd, np.inf))
        if small:
            converged, reason = True, f"the last step was under {STEP_TOLERANCE_SD} s.d. in every parameter"
            break
        if drop < COST_TOLERANCE * old_cost:
            converged, reason = True, f"the last step lowered the cost by under {COST_TOLERANCE:g} of it"
            break
    probes = probe_points(z)
    probe_r = evaluate(probes, "noise")
    walks += len(probes)
    probe_costs = [_cost(x) for x in probe_r]
    good = [x for x in probe_r if x is not None and math.isfinite(_cost(x))]
    if len(good) < 2:
        raise UserError("the model cannot be walked beside the fitted point (it falls or stops)",
                        "fit from another start (--params) or fewer parameters")
    m = len(r)
    s_data = data_covariance if data_covariance is not None else np.eye(m)
    singles = realisations([q for q, x in zip(probes, probe_r) if x is not None
                            and math.isfinite(_cost(x))]) if realisations is not None else None
    cov, misfit, determined = noise_covariance(J, good, s_data, singles)
    cov_iid, _, s2 = _covariance(J, cost)
    return LeastSquaresResult(z=z, residuals=r, jacobian=J, cost=cost, start_cost=start_cost, s2=s2,
                              misfit=misfit, probe_costs=probe_costs, covariance_iid_z=cov_iid,
                              covariance_z=cov, determined=determined, jacobian_steps_z=steps_z,
                              iterations=history,
                              converged=converged, stop_reason=reason, evaluations=walks)


def probe_points(z: np.ndarray) -> list[np.ndarray]:
    """NOISE_PROBES (or two per parameter) points NOISE_PROBE_SIZE from z, random directions."""
    rng = np.random.default_rng(PROBE_SEED)
    out = []
    for _ in range(max(NOISE_PROBES, 2 * len(z))):
        u = rng.normal(size=len(z))
        out.append(z + NOISE_PROBE_SIZE * u / math.sqrt(exact_dot(u, u)))
    return out
