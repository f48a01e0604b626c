"""Facts about the point-mass walker with a bisecting upper body (sim/pointmass, docs/pointmass.md)."""
from __future__ import annotations

import json
from math import sin

import numpy as np
import pytest

from maxloop.host.cli import main
from maxloop.core.errors import UserError
from maxloop.sim.pointmass.basin import BasinGrid, _box_points, basin, converges
from maxloop.sim.pointmass.cycle import gait
from maxloop.sim.pointmass.match import match
from maxloop.sim.pointmass.model import (kinetic_energy, positions, potential_energy,
                                 stance_rhs, velocities, energy)
from maxloop.sim.pointmass.params import load_params, load_reference_cycle
from maxloop.sim.pointmass.stepmap import step, walk
from maxloop.sim.pointmass.sweeps import sweep_k


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def reference():
    return load_reference_cycle()


@pytest.fixture(scope="module")
def cycle(params, reference):
    # start Newton visibly away from Table II so the test checks the search, not the start
    return gait(reference.state() + np.array([0.01, -0.01, 0.01]), params)


def test_table_ii_limit_cycle_to_three_decimals(cycle, reference):
    found = np.array([cycle.theta0_rad, 2 * cycle.theta0_rad, cycle.theta0_rate, cycle.phi0_rate])
    table = np.array([reference.theta0_rad, reference.phi0_rad, reference.theta0_rate, reference.phi0_rate])
    assert np.max(np.abs(found - table)) < 5e-4


def test_fixed_point_is_a_fixed_point(cycle, params):
    s = step(cycle.state, params)
    assert s.ok
    assert np.max(np.abs(s.z1 - cycle.state)) < 1e-9


def test_multipliers_inside_unit_circle(cycle):
    assert len(cycle.multipliers) == 3
    assert cycle.max_multiplier < 1.0


def test_energy_balance_per_step(cycle, params):
    """Impact loss equals the potential energy the slope releases in one step."""
    s = step(cycle.state, params)
    loss = s.impact["kinetic_energy_before"] - s.impact["kinetic_energy_after"]
    released = params.total_mass * s.step_length * sin(params.slope_rad)
    assert loss == pytest.approx(released, rel=1e-7)
    assert cycle.specific_resistance == pytest.approx(sin(params.slope_rad), rel=1e-7)


@pytest.mark.parametrize("changes", [{}, {"hip_spring": 0.25, "body_mass": 0.3, "body_length": 0.9}])
def test_stance_energy_is_conserved(params, cycle, changes):
    p = params.replace(**changes)
    s, (ts, xs) = step(cycle.state, p, trajectory=True)
    e = np.array([energy(x, p) for x in xs.T])
    assert np.max(np.abs(e - e[0])) < 1e-8


def _lagrange_residual(x, qdd, p, h=1e-5):
    """Lagrange's equations by finite differences of T(q, qd) and V(q), independent of the
    virtual-power form the model uses."""
    q, qd = np.array(x[:2], float), np.array(x[2:], float)

    def T(q_, qd_):
        return kinetic_energy(np.concatenate([q_, qd_]), p)

    def V(q_):
        return potential_energy(np.concatenate([q_, [0.0, 0.0]]), p)

    res = np.zeros(2)
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        # d/dt dT/dqd_i = sum_j d2T/dqd_i dq_j qd_j + d2T/dqd_i dqd_j qdd_j
        def dT_dqd(q_, qd_):
            return (T(q_, qd_ + e) - T(q_, qd_ - e)) / (2 * h)
        ddt = 0.0
        for j in range(2):
            f = np.zeros(2)
            f[j] = h
            ddt += (dT_dqd(q + f, qd) - dT_dqd(q - f, qd)) / (2 * h) * qd[j]
            ddt += (dT_dqd(q, qd + f) - dT_dqd(q, qd - f)) / (2 * h) * qdd[j]
        dT_dq = (T(q + e, qd) - T(q - e, qd)) / (2 * h)
        dV_dq = (V(q + e) - V(q - e)) / (2 * h)
        res[i] = ddt - dT_dq + dV_dq
    return res


def test_equations_of_motion_satisfy_lagrange(params):
    p = params.replace(hip_spring=0.3, body_mass=0.5, body_length=0.7, foot_mass=0.15)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0, 2)])
        qdd = np.array(stance_rhs(0.0, x, p)[2:])
        assert np.max(np.abs(_lagrange_residual(x, qdd, p))) < 1e-5


def test_heel_strike_conserves_angular_momentum_about_the_new_foot(cycle, params):
    s = step(cycle.state, params)
    xm, xp = s.x_minus, s.x_plus
    pos_m, vel_m = positions(xm, params), velocities(xm, params)
    pos_p, vel_p = positions(xp, params), velocities(xp, params)
    masses = {"hip": params.hip_mass, "body": params.body_mass, "swing_foot": params.foot_mass}

    def cross(r, v):
        return r[0] * v[1] - r[1] * v[0]

    foot = pos_m["swing_foot"]
    before = sum(m * cross(pos_m[n] - foot, vel_m[n]) for n, m in masses.items())  # old stance foot at rest
    after = sum(m * cross(pos_p[n], vel_p[n]) for n, m in masses.items())         # new stance foot at rest
    assert xm[1] - 2 * xm[0] == pytest.approx(0.0, abs=1e-9) and xm[0] < 0.0    # phi = 2 theta, theta < 0
    assert abs(foot[1]) < 1e-9                                                  # the foot is on the slope
    assert after == pytest.approx(before, rel=1e-9)
    assert 0.5 * float(sum(m * vel_p[n] @ vel_p[n] for n, m in masses.items())) == pytest.approx(
        s.impact["kinetic_energy_after"], rel=1e-9)
    assert s.impact["old_stance_foot_rate_normal"] > 0.0          # the trailing foot lifts off


def test_scuff_near_mid_stance_is_not_a_heel_strike(cycle, params):
    s, (ts, xs) = step(cycle.state, params, trajectory=True)
    mid = np.abs(xs[0]) < 0.05
    # the swing foot passes the slope near mid-stance, yet the step lasts until theta < 0 strike
    assert np.min(np.cos(xs[0][mid]) - np.cos(xs[0][mid] - xs[1][mid])) < 1e-2
    assert s.x_minus[0] < -0.3


def test_clearly_falling_states_fall(params, cycle):
    assert not step(np.array([cycle.theta0_rad, -0.02, cycle.phi0_rate]), params).ok   # too slow: back
    zs, fall = walk(np.array([cycle.theta0_rad, -1.2, cycle.phi0_rate]), params, 5)   # too fast
    assert fall is not None


def test_basin_contains_fixed_point_and_excludes_falls(params, cycle):
    grid = BasinGrid((0.25, 0.60, 6), (-0.65, -0.15, 6), (-0.60, 0.80, 5))
    b = basin(params, cycle.state, grid)
    assert b.contains(cycle.state)
    assert 0.0 < b.fraction < 0.5
    falling = np.array([0.55, -0.19, cycle.phi0_rate])   # a cell centre region that falls back
    assert not step(falling, params).ok
    assert not b.contains(falling)


def test_basin_on_the_studies_process_pool_is_the_serial_one(params, cycle):
    from maxloop.sim.studies.executor import Executor
    grid = BasinGrid((0.25, 0.60, 4), (-0.65, -0.15, 4), (-0.60, 0.80, 3))
    with Executor(2) as ex:
        pooled = basin(params, cycle.state, grid, mapper=ex.map)
    serial = basin(params, cycle.state, grid)
    assert (pooled.successor == serial.successor).all() and (pooled.label == serial.label).all()
    assert pooled.contains(cycle.state)


def test_uniform_relative_error_box(params, cycle):
    """The walker recovers from every 2 % box point and falls from some 30 % box point."""
    z = cycle.state
    assert all(converges(q, z, params) for q in _box_points(z, 0.02))
    assert not all(converges(q, z, params, max_steps=60) for q in _box_points(z, 0.30))


def test_match_reproduces_target_step(params, cycle):
    m = match(params, cycle.state, {"body_mass": 0.5, "body_length": 0.6},
              cycle.step_length, cycle.step_time, stages=2)
    assert m.params.body_mass == 0.5 and m.params.body_length == 0.6
    assert m.gait.step_length == pytest.approx(cycle.step_length, abs=1e-6)
    assert m.gait.step_time == pytest.approx(cycle.step_time, abs=1e-6)
    again = gait(m.gait.state, m.params)                     # independent re-solve
    assert again.step_time == pytest.approx(cycle.step_time, abs=1e-6)


def test_lowering_k_loses_period_one_by_period_doubling(params, cycle):
    r = sweep_k(params, cycle.state, [0.40, 0.30, 0.26, 0.20], transient=60, record=16)
    first, last = r.points[0], r.points[-1]
    assert first.gait.stable and first.attractor.period == 1
    assert not last.gait.stable and last.gait.multipliers[0].real < -1.0
    assert last.attractor.period == 2
    stable = [pt.value for pt in r.points if pt.gait.stable]
    unstable = [pt.value for pt in r.points if not pt.gait.stable]
    assert max(unstable) < r.k_period_one_lost < min(stable)
    assert r.lost_multiplier.real == pytest.approx(-1.0, abs=2e-3)
    assert r.k_lowest_periodic == 0.20 and r.k_lowest_walking is None   # nothing fell on this grid


def test_cli_floquet_json(tmp_path):
    out = tmp_path / "f.json"
    assert main(["pointmass", "floquet", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["stable"] and max(data["moduli"]) < 1.0


def test_cli_slope_sweep_steeper_slope_gives_longer_steps(tmp_path):
    out = tmp_path / "s.json"
    assert main(["pointmass", "sweep", "--param", "slope_rad", "--from", "0.070", "--to", "0.075",
                 "--steps", "2", "--json", str(out)]) == 0
    pts = json.loads(out.read_text())["points"]
    lengths = [pt["period_one"]["step_length"] for pt in pts]
    assert lengths[1] > lengths[0]
    for pt in pts:   # every periodic gait pays exactly the slope's specific resistance
        assert pt["period_one"]["specific_resistance"] == pytest.approx(sin(pt["value"]), rel=1e-6)


def test_cli_basin_small_grid(tmp_path):
    out = tmp_path / "b.json"
    assert main(["pointmass", "basin", "--cells", "4", "--theta0", "0.30", "0.46", "--theta0-rate",
                 "-0.45", "-0.25", "--phi0-rate", "-0.10", "0.25", "--workers", "1",
                 "--no-uniform-error", "--json", str(out), "--plot", str(tmp_path / "b.png")]) == 0
    data = json.loads(out.read_text())
    cells = np.array(data["in_basin"])
    assert cells.shape == (4, 4, 4) and cells.sum() == data["cells_in_basin"]
    idx = tuple(int((z - lo) / (hi - lo) * n) for z, (lo, hi, n) in
                zip(data["fixed_point"], (data["grid"][a] for a in ("theta0", "theta0_rate", "phi0_rate"))))
    assert idx == (2, 1, 1) and cells[idx] == 1      # the fixed point's own cell is in the basin
    assert (tmp_path / "b.png").stat().st_size > 0


def test_cli_bad_parameter_is_a_user_error(capsys):
    assert main(["pointmass", "cycle", "--set", "hip_sprung=0.3"]) == 2
    assert "fix:" in capsys.readouterr().err


def test_bad_parameter_file_is_a_user_error(tmp_path):
    bad = tmp_path / "p.toml"
    bad.write_text("[parameters]\nfoot_mass = 0.1\n")
    with pytest.raises(UserError):
        load_params(bad)


def _closed_form_rhs(x, p):
    """The explicit Lagrange equations written out in docs/pointmass.md (section 2)."""
    th, ph, thd, phd = x
    mf, mb, lb, k, gam = p.foot_mass, p.body_mass, p.body_length, p.hip_spring, p.slope_rad
    psi = ph / 2 - th
    a = 1 + mb * (lb ** 2 + 2 * lb * np.cos(ph / 2)) + 2 * mf * (1 - np.cos(ph))
    b = -mb * (lb ** 2 + lb * np.cos(ph / 2)) / 2 - mf * (1 - np.cos(ph))
    c = mb * lb ** 2 / 4 + mf
    da = -mb * lb * np.sin(ph / 2) + 2 * mf * np.sin(ph)
    db = mb * lb * np.sin(ph / 2) / 4 - mf * np.sin(ph)
    r1 = (1 + mf) * np.sin(th - gam) - mb * lb * np.sin(psi + gam) - mf * np.sin(th - ph - gam) \
        - da * thd * phd - db * phd ** 2
    r2 = mb * lb * np.sin(psi + gam) / 2 + mf * np.sin(th - ph - gam) - k * ph + da * thd ** 2 / 2
    return np.linalg.solve([[a, b], [b, c]], [r1, r2])


def test_model_matches_the_documented_equations(params):
    p = params.replace(hip_spring=0.3, body_mass=0.5, body_length=0.7, foot_mass=0.15)
    rng = np.random.default_rng(11)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-0.6, 0.6, 2), rng.uniform(-1.0, 1.0, 2)])
        assert np.allclose(stance_rhs(0.0, x, p)[2:], _closed_form_rhs(x, p), rtol=1e-12, atol=1e-12)
