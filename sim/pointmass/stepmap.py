"""The step-to-step map on the states just after heel strike.

Map state z = (theta0, theta0_rate, phi0_rate); phi0 = 2 theta0 is implied (both feet on the
slope). One step: integrate the stance phase until heel strike, then apply the impact map.

Heel strike is the swing foot reaching the slope from above with the stance leg past the
normal: phi = 2 theta with theta < 0, crossing so that the foot goes from above to below
(phi - 2 theta rising, since for theta < 0 the foot height is about sin(theta)(phi - 2 theta)).
The swing foot may dip below the slope near mid-stance (the point foot's scuff); that is not
an impact. The stance phase is split at theta = 0, so the zero of phi - 2 theta at the start
of the step is never mistaken for a heel strike.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import pi

import numpy as np
from scipy.integrate import solve_ivp

from maxloop.sim.pointmass.model import heel_strike, stance_rhs
from maxloop.sim.pointmass.params import PointMassParams

RTOL = 1e-10
ATOL = 1e-10
MAX_STEP_TIME = 15.0          # scaled time; the default step takes about 1.8
FALLEN_THETA_RAD = 0.5 * pi   # hip on the slope


@dataclass(frozen=True)
class Step:
    """One step from z0. `fall` is None for a step that ends in a heel strike, else why not."""

    z0: np.ndarray
    z1: np.ndarray | None           # state just after the next heel strike
    step_time: float                 # scaled time to heel strike (or to the fall)
    x_minus: np.ndarray | None       # (theta, phi, rates) just before heel strike
    x_plus: np.ndarray | None        # stance state just after heel strike, legs swapped
    impact: dict | None
    fall: str | None

    @property
    def ok(self) -> bool:
        return self.fall is None

    @property
    def step_length(self) -> float:
        """Distance between the feet at heel strike (leg lengths): 2 sin|theta-|."""
        return float(2.0 * np.sin(abs(self.x_minus[0]))) if self.x_minus is not None else float("nan")


def _event(fun, direction: float):
    fun.terminal = True
    fun.direction = direction
    return fun


def _integrate(p, x0, t0, events, dense=False):
    return solve_ivp(stance_rhs, (t0, MAX_STEP_TIME), x0, method="DOP853", args=(p,),
                     events=events, rtol=RTOL, atol=ATOL, dense_output=dense)


def step(z0, p: PointMassParams, *, trajectory: bool = False):
    """Take one step from post-heel-strike state z0. With trajectory=True also return the
    (t, x) samples of the stance phase (for plots)."""
    z0 = np.asarray(z0, dtype=float)
    th0, thd0, phd0 = z0
    if th0 <= 0.0:
        raise ValueError(f"theta0 must be > 0 just after heel strike, got {th0}")
    x0 = np.array([th0, 2.0 * th0, thd0, phd0])
    samples = []

    def done(z1=None, t=0.0, xm=None, xp=None, info=None, fall=None):
        s = Step(z0, z1, t, xm, xp, info, fall)
        if trajectory:
            ts = [np.linspace(r.t[0], r.t[-1], 120) for r in samples]
            xs = [r.sol(t) for r, t in zip(samples, ts)]
            ts = np.concatenate(ts) if ts else np.array([0.0])
            xs = np.concatenate(xs, axis=1) if xs else x0[:, None]
            return s, (ts, xs)
        return s

    if thd0 >= 0.0:
        return done(fall="falls backward (theta0_rate >= 0)")
    # phase 1: until the stance leg passes the normal; stopping first means falling back
    mid = _event(lambda t, x, p: x[0], -1.0)
    stop = _event(lambda t, x, p: x[2], +1.0)
    r1 = _integrate(p, x0, 0.0, [mid, stop], trajectory)
    samples.append(r1)
    if r1.t_events[1].size:
        return done(t=float(r1.t_events[1][0]), fall="falls backward (stopped before mid-stance)")
    if not r1.t_events[0].size:
        return done(t=float(r1.t[-1]), fall="no mid-stance within the time limit")
    t1, x1 = float(r1.t_events[0][0]), r1.y_events[0][0]
    # phase 2: until heel strike; a fall forward or a reversal ends the step
    strike = _event(lambda t, x, p: x[1] - 2.0 * x[0], +1.0)
    fallen = _event(lambda t, x, p: x[0] + FALLEN_THETA_RAD, -1.0)
    back = _event(lambda t, x, p: x[2], +1.0)
    r2 = _integrate(p, x1, t1, [strike, fallen, back], trajectory)
    samples.append(r2)
    if r2.t_events[0].size:
        t_hs, xm = float(r2.t_events[0][0]), np.array(r2.y_events[0][0])
        xp, info = heel_strike(xm, p)
        return done(np.array([xp[0], xp[2], xp[3]]), t_hs, xm, xp, info)
    if r2.t_events[1].size:
        return done(t=float(r2.t_events[1][0]), fall="falls forward (hip reaches the slope)")
    if r2.t_events[2].size:
        return done(t=float(r2.t_events[2][0]), fall="falls backward (reverses after mid-stance)")
    return done(t=float(r2.t[-1]), fall="no heel strike within the time limit")


def walk(z0, p: PointMassParams, n_steps: int) -> tuple[np.ndarray, str | None]:
    """Iterate the map; returns the states (n+1 rows, fewer if it fell) and the fall reason."""
    zs = [np.asarray(z0, dtype=float)]
    for _ in range(n_steps):
        if zs[-1][0] <= 0.0:
            return np.array(zs), "no forward step (theta0 <= 0)"
        s = step(zs[-1], p)
        if not s.ok:
            return np.array(zs), s.fall
        zs.append(s.z1)
    return np.array(zs), None
