"""The CO2 supply and gas accounting on their own (no robot): mass balance, ideal-gas costs,
the canister running out, the exergy formula, the per-step report."""
from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from maxloop.core.errors import UserError
from maxloop.sim.plant.energy import EnergyMark, energy_report
from maxloop.sim.plant.gas import (R_CO2_J_PER_KG_K, VALVE_BACK, VALVE_FRONT, VALVE_LATCH_INNER,
                     VALVE_LATCH_OUTER, GasSystem, Supply, isothermal_exergy_j, load_gas_params)

P = load_gas_params()
TAU_S = 0.25
DT_S = 1e-3


def fill(gas: GasSystem, valves: int, duration_s: float, pressures: list[float],
         contraction: tuple[float, float] = (0.1, 0.1)) -> list[float]:
    """First-order muscle pressures (as the pneumatics does) for `duration_s` with `valves`."""
    k = 1.0 - math.exp(-DT_S / TAU_S)
    if not gas.started:
        gas.start(0, pressures[0], pressures[1], *contraction)
    for _ in range(round(duration_s / DT_S)):
        for i in (0, 1):
            target = gas.delivered_pressure_pa if valves >> i & 1 else P.relief_pa
            pressures[i] += (target - pressures[i]) * k
        gas.update(valves, pressures[0], pressures[1], *contraction)
    return pressures


def test_gas_constant_and_exergy_of_the_reference_step() -> None:
    assert R_CO2_J_PER_KG_K == pytest.approx(8.314462 / 0.0440095, rel=1e-3)
    e = isothermal_exergy_j(208e-6, 0.6e6, 0.24e6, P.temperature_k)
    assert e == pytest.approx(208e-6 * 188.9 * P.temperature_k * math.log(2.5))
    assert e == pytest.approx(10.6, rel=0.01)          # the study's 10.6 J per step
    assert isothermal_exergy_j(1e-3, 0.2e6, 0.24e6, P.temperature_k) == 0.0
    s = Supply(P)
    s.draw(208e-6)                        # the supply books what it hands out by that formula
    assert s.exergy_j == pytest.approx(e, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 15), st.floats(0.001, 0.4),
                          st.floats(0.0, 0.3), st.floats(0.0, 0.3)), min_size=1, max_size=12),
       st.floats(0.0, 0.02))
def test_mass_balance_gas_drawn_equals_canister_loss(schedule, start_kg) -> None:
    gas = GasSystem(P, co2_kg=start_kg)
    pressures = [P.relief_pa, P.relief_pa]
    for valves, duration, e_front, e_back in schedule:
        fill(gas, valves, duration, pressures, (e_front, e_back))
    s = gas.supply
    assert s.drawn_kg == pytest.approx(start_kg - s.co2_left_kg, abs=1e-15)
    assert sum(gas.drawn_by_valve_kg) == pytest.approx(s.drawn_kg, rel=1e-9, abs=1e-15)
    assert s.co2_left_kg >= 0.0


def test_no_gas_drawn_while_valves_idle() -> None:
    gas = GasSystem(P)
    pressures = [0.5e6, 0.4e6]          # muscles still high from before: they only vent
    fill(gas, 0, 1.0, pressures, (0.25, 0.05))
    fill(gas, 0, 1.0, pressures, (0.02, 0.28))   # legs swinging, valves shut
    assert gas.supply.drawn_kg == 0.0
    assert gas.supply.co2_left_kg == P.canister_co2_kg


@pytest.mark.parametrize("t1_s, t2_s", [(0.05, 0.1), (0.1, 0.4), (0.2, 0.8)])
def test_longer_fill_pulse_costs_more_as_the_ideal_gas_law_says(t1_s, t2_s) -> None:
    costs, rises = [], []
    for t in (t1_s, t2_s):
        gas = GasSystem(P)
        p = fill(gas, 1 << VALVE_FRONT, t, [P.relief_pa, P.relief_pa])
        costs.append(gas.supply.drawn_kg)
        rises.append(p[0] - P.relief_pa)
        # the ideal gas law for the line at fixed contraction: dm = dp V / (R T)
        assert costs[-1] == pytest.approx(rises[-1] * P.line_volume_m3(0.1) / P.rt_j_per_kg,
                                          rel=1e-9)
    assert costs[1] > costs[0]
    expected = (1 - math.exp(-t2_s / TAU_S)) / (1 - math.exp(-t1_s / TAU_S))
    assert costs[1] / costs[0] == pytest.approx(expected, rel=0.01)


def test_higher_supply_pressure_costs_more_in_proportion_to_the_pressure_rise() -> None:
    costs = {}
    for stage2_mpa in (0.6, 0.7, 0.8):
        gas = GasSystem(replace(P, stage2_pa=stage2_mpa * 1e6))
        fill(gas, 1 << VALVE_BACK, 3.0, [P.relief_pa, P.relief_pa])   # 12 time constants
        costs[stage2_mpa] = gas.supply.drawn_kg
    for hi in (0.7, 0.8):
        assert costs[hi] / costs[0.6] == pytest.approx((hi - 0.24) / (0.6 - 0.24), rel=1e-4)


def test_contracting_muscle_draws_its_growing_volume() -> None:
    gas = GasSystem(P)
    pressures = fill(gas, 0, 0.1, [P.relief_pa, P.relief_pa], (0.02, 0.02))
    assert P.muscle_volume_m3(0.25) > P.muscle_volume_m3(0.02)   # McKibbens fatten as they shorten
    pressures = fill(gas, 1 << VALVE_FRONT, 3.0, pressures, (0.25, 0.02))
    expected = (pressures[0] * P.line_volume_m3(0.25)
                - P.relief_pa * P.line_volume_m3(0.02)) / P.rt_j_per_kg
    assert gas.supply.drawn_kg == pytest.approx(expected, rel=1e-6)


def test_latch_stroke_draws_bore_times_stroke_once_per_switch_on() -> None:
    gas = GasSystem(P)
    pressures = [P.relief_pa, P.relief_pa]
    one = (P.cylinders_per_valve * math.pi * (P.cylinder_bore_m / 2) ** 2 * P.cylinder_stroke_m
           * P.stage2_pa / P.rt_j_per_kg)
    fill(gas, 1 << VALVE_LATCH_OUTER, 0.05, pressures)      # held: still one stroke
    fill(gas, 0, 0.05, pressures)
    fill(gas, 1 << VALVE_LATCH_INNER, 0.02, pressures)
    assert gas.supply.drawn_kg == pytest.approx(2 * one, rel=1e-9)
    assert gas.switch_on_counts == [0, 0, 1, 1]


def test_canister_holds_saturation_while_liquid_then_pressure_falls() -> None:
    s = Supply(P)
    assert s.canister_pressure_pa == P.saturation_pa and s.liquid_left
    s.draw(P.canister_co2_kg - P.liquid_gone_below_kg - 1e-6)
    assert s.canister_pressure_pa == P.saturation_pa     # liquid still boiling off
    s.draw(2e-6)
    assert not s.liquid_left and s.canister_pressure_pa < P.saturation_pa
    assert s.delivered_pressure_pa == P.stage2_pa        # regulators still hold
    fails_below_kg = P.stage2_pa * P.canister_volume_m3 / P.rt_j_per_kg
    s.draw(s.co2_left_kg - fails_below_kg + 1e-6)        # just past the point of failing
    assert not s.holding_regulation
    assert s.delivered_pressure_pa < P.stage2_pa
    assert s.delivered_pressure_pa == pytest.approx(s.canister_pressure_pa)
    assert s.canister_pressure_pa == pytest.approx(s.co2_left_kg * P.rt_j_per_kg
                                                   / P.canister_volume_m3)


def test_empty_canister_makes_the_delivered_pressure_and_the_fill_fall() -> None:
    near_empty = 0.6 * P.stage2_pa * P.canister_volume_m3 / P.rt_j_per_kg
    gas = GasSystem(P, co2_kg=near_empty)
    assert gas.delivered_pressure_pa < P.stage2_pa
    peaks = []
    pressures = [P.relief_pa, P.relief_pa]
    for _ in range(6):                                     # alternate fills, as in walking
        for valves in (1 << VALVE_FRONT, 1 << VALVE_BACK):
            fill(gas, valves, 0.8, pressures)
            peaks.append(max(pressures))
    assert peaks[0] < 0.61 * P.stage2_pa                   # the fill reaches only what is left
    assert all(b < a for a, b in zip(peaks, peaks[1:]))    # and each fill less than the last
    assert peaks[-1] == pytest.approx(gas.delivered_pressure_pa, rel=0.05)
    assert gas.supply.co2_left_kg >= 0.0


def test_usable_gas_and_canister_life_at_the_reference_step() -> None:
    # 450 g, all but the vapour left below 0.6 MPa, at 208 mg per step and 1.2 steps/s
    minutes = P.usable_co2_kg / 208e-6 / 1.2 / 60.0
    assert minutes == pytest.approx(30.0, rel=0.15)
    assert P.usable_co2_kg < P.canister_co2_kg


def test_energy_report_from_marks() -> None:
    marks = [EnergyMark(time_s=k / 1.2, hip_x_m=0.35 * k, co2_kg=208e-6 * k,
                        exergy_j=10.6 * k, muscle_work_j=0.5 * k) for k in range(11)]
    r = energy_report(marks, weight_n=10.0 * 9.81, usable_co2_kg=0.45, skip_steps=2)
    assert r is not None and r.steps == 8
    assert r.co2_per_step_mg == pytest.approx(208.0)
    assert r.cost_of_transport == pytest.approx(10.6 / (98.1 * 0.35))
    assert r.mechanical_cost_of_transport == pytest.approx(0.5 / (98.1 * 0.35))
    assert r.canister_life_min == pytest.approx(0.45 / 208e-6 / 1.2 / 60.0)
    assert energy_report(marks[:2], 98.1, 0.45, skip_steps=1) is None


def test_ledger_books_net_and_gross_positive_muscle_work() -> None:
    from oracle.energy import EnergyLedger
    from oracle.gas import GasSystem
    ledger = EnergyLedger(GasSystem(P))
    for power in (2.0, -3.0, 1.0):
        ledger.add_muscle_power(power, 0.5)
    assert ledger.muscle_work_j == pytest.approx(0.0)          # net
    assert ledger.muscle_positive_work_j == pytest.approx(1.5)  # gross positive


def test_bad_pressure_order_is_a_user_error() -> None:
    with pytest.raises(UserError, match="pressures must fall"):
        replace(P, relief_pa=0.7e6)
