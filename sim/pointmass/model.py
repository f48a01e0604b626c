"""Equations of motion and impact map of the point-mass walker (derivation: docs/pointmass.md).

Slope frame: x along the slope in the walking (downhill) direction, y along the slope normal,
stance foot at the origin. Gravity is (sin gamma, -cos gamma). Generalised coordinates
q = (theta, phi):

    theta  stance-leg angle, counter-clockwise from the slope normal
    phi    swing leg relative to stance leg, clockwise; swing-leg angle alpha = theta - phi
    psi    body angle, clockwise from the normal, held by the bisector: psi = phi/2 - theta

Point masses: pelvis 1 - m_b at the hip H, body m_b at B, feet m_f at the swing foot F (and
at the stance foot S, which is at rest during stance). The equations follow from virtual
power (the TMT method of the study): M(q) qdd = sum_i m_i J_i^T (g - c_i) - dV_spring/dq,
with J_i the Jacobian of mass i's position and c_i = Jdot_i qdot its convective acceleration.
"""
from __future__ import annotations

from math import cos, sin

import numpy as np

from maxloop.sim.pointmass.params import PointMassParams

# Stance-phase state vector x = (theta, phi, theta_rate, phi_rate).


def positions(x: np.ndarray, p: PointMassParams) -> dict[str, np.ndarray]:
    """Positions of hip, body and swing foot in the slope frame (stance foot at the origin)."""
    th, ph = float(x[0]), float(x[1])
    psi, al = 0.5 * ph - th, th - ph
    hip = np.array([-sin(th), cos(th)])
    body = hip + p.body_length * np.array([sin(psi), cos(psi)])
    swing = hip + np.array([sin(al), -cos(al)])
    return {"stance_foot": np.zeros(2), "hip": hip, "body": body, "swing_foot": swing}


def _jacobians(th: float, ph: float, lb: float):
    """Jacobians d(position)/d(theta, phi) of hip, body and swing foot, as 4-tuples
    (dx/dtheta, dx/dphi, dy/dtheta, dy/dphi)."""
    psi, al = 0.5 * ph - th, th - ph
    ch, sh = cos(th), sin(th)
    cp, sp = cos(psi), sin(psi)
    ca, sa = cos(al), sin(al)
    jh = (-ch, 0.0, -sh, 0.0)
    jb = (-ch - lb * cp, 0.5 * lb * cp, -sh + lb * sp, -0.5 * lb * sp)
    jf = (-ch + ca, -ca, -sh + sa, -sa)
    return jh, jb, jf


def stance_rhs(t: float, x, p: PointMassParams) -> list[float]:
    """Time derivative of the stance-phase state (pure floats: the step map calls it a lot)."""
    th, ph, thd, phd = x[0], x[1], x[2], x[3]
    lb = p.body_length
    psi, al = 0.5 * ph - th, th - ph
    psid, ald = 0.5 * phd - thd, thd - phd
    gx, gy = sin(p.slope_rad), -cos(p.slope_rad)
    jh, jb, jf = _jacobians(th, ph, lb)
    # convective accelerations Jdot qdot
    chx, chy = sin(th) * thd * thd, -cos(th) * thd * thd
    cbx = chx - lb * sin(psi) * psid * psid
    cby = chy - lb * cos(psi) * psid * psid
    cfx = chx - sin(al) * ald * ald
    cfy = chy + cos(al) * ald * ald
    m11 = m12 = m22 = 0.0
    f1, f2 = 0.0, -p.hip_spring * ph
    for m, j, cx, cy in ((p.hip_mass, jh, chx, chy), (p.body_mass, jb, cbx, cby),
                         (p.foot_mass, jf, cfx, cfy)):
        a1, a2, b1, b2 = j
        m11 += m * (a1 * a1 + b1 * b1)
        m12 += m * (a1 * a2 + b1 * b2)
        m22 += m * (a2 * a2 + b2 * b2)
        ex, ey = gx - cx, gy - cy
        f1 += m * (a1 * ex + b1 * ey)
        f2 += m * (a2 * ex + b2 * ey)
    det = m11 * m22 - m12 * m12
    return [thd, phd, (m22 * f1 - m12 * f2) / det, (m11 * f2 - m12 * f1) / det]


def velocities(x, p: PointMassParams) -> dict[str, np.ndarray]:
    """Velocities of hip, body and swing foot in the slope frame (stance foot at rest)."""
    jh, jb, jf = _jacobians(float(x[0]), float(x[1]), p.body_length)
    qd = np.array([x[2], x[3]], dtype=float)
    return {name: np.array([[j[0], j[1]], [j[2], j[3]]]) @ qd
            for name, j in (("hip", jh), ("body", jb), ("swing_foot", jf))}


def mass_matrix(x, p: PointMassParams) -> np.ndarray:
    """2x2 stance-phase mass matrix M(q)."""
    jh, jb, jf = _jacobians(float(x[0]), float(x[1]), p.body_length)
    m = np.zeros((2, 2))
    for mass, j in ((p.hip_mass, jh), (p.body_mass, jb), (p.foot_mass, jf)):
        jac = np.array([[j[0], j[1]], [j[2], j[3]]])
        m += mass * jac.T @ jac
    return m


def kinetic_energy(x, p: PointMassParams) -> float:
    qd = np.array([x[2], x[3]], dtype=float)
    return 0.5 * float(qd @ mass_matrix(x, p) @ qd)


def potential_energy(x, p: PointMassParams) -> float:
    """Gravity (all masses, stance foot at the origin) plus the hip spring, k phi^2 / 2."""
    pos = positions(x, p)
    g = np.array([sin(p.slope_rad), -cos(p.slope_rad)])
    v = -p.hip_mass * g @ pos["hip"] - p.body_mass * g @ pos["body"] - p.foot_mass * g @ pos["swing_foot"]
    return float(v) + 0.5 * p.hip_spring * float(x[1]) ** 2


def energy(x, p: PointMassParams) -> float:
    return kinetic_energy(x, p) + potential_energy(x, p)


def _extended_jacobians(th: float, ph: float, lb: float) -> list[tuple[float, np.ndarray]]:
    """Mass and 2x4 Jacobian of every point mass w.r.t. (x_s, y_s, theta, phi): the stance
    foot position (x_s, y_s) freed, so the impact can set the old stance foot moving."""
    jh, jb, jf = _jacobians(th, ph, lb)

    def ext(j):
        return np.array([[1.0, 0.0, j[0], j[1]], [0.0, 1.0, j[2], j[3]]])

    return [("stance_foot", np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])),
            ("hip", ext(jh)), ("body", ext(jb)), ("swing_foot", ext(jf))]


def heel_strike(x_minus, p: PointMassParams) -> tuple[np.ndarray, dict[str, float]]:
    """Inelastic heel strike of the swing foot, then the swap of legs.

    The only impulse acts at the swing foot, which sticks (velocity zero after the impact);
    the old stance foot is free to leave the floor. Solves, on the extended coordinates
    v = (xs_dot, ys_dot, theta_dot, phi_dot):

        M4 (v+ - v-) = J_F^T P,   J_F v+ = 0,   v- = (0, 0, theta_dot-, phi_dot-)

    and relabels: theta' = theta - phi, phi' = -phi, theta_dot' = theta_dot+ - phi_dot+,
    phi_dot' = -phi_dot+. Returns the new stance-phase state and impact figures
    (impulse components, old stance foot's velocity, kinetic energy before and after).
    """
    th, ph, thd, phd = (float(v) for v in x_minus)
    jacs = _extended_jacobians(th, ph, p.body_length)
    masses = {"stance_foot": p.foot_mass, "hip": p.hip_mass, "body": p.body_mass,
              "swing_foot": p.foot_mass}
    m4 = sum(masses[name] * j.T @ j for name, j in jacs)
    jf = jacs[3][1]
    v_minus = np.array([0.0, 0.0, thd, phd])
    a = np.zeros((6, 6))
    a[:4, :4] = m4
    a[:4, 4:] = -jf.T
    a[4:, :4] = jf
    sol = np.linalg.solve(a, np.concatenate([m4 @ v_minus, [0.0, 0.0]]))
    v_plus, impulse = sol[:4], sol[4:]
    x_plus = np.array([th - ph, -ph, v_plus[2] - v_plus[3], -v_plus[3]])
    info = {
        "impulse_along": float(impulse[0]),
        "impulse_normal": float(impulse[1]),
        "old_stance_foot_rate_along": float(v_plus[0]),
        "old_stance_foot_rate_normal": float(v_plus[1]),
        "kinetic_energy_before": float(0.5 * v_minus @ m4 @ v_minus),
        "kinetic_energy_after": float(0.5 * v_plus @ m4 @ v_plus),
    }
    return x_plus, info
