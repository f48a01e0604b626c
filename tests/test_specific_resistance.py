"""Table IV's specific resistance, computed from a walk (sim/plant/resistance.py).

Facts: the CO2 drawn per step expanding adiabatically from the second stage to the relief,
over weight x distance, is Table IV's 0.2 (within 10 %: the gas per step is calibrated to the
study's within 10 %, tests/test_gas_walk.py); an adiabatic expansion does less work than the
isothermal one (the exergy candidate is the cost of transport of the same walk); on level
floor the energy dissipated per steady step is the muscles' net work (within 5 %).
"""
from __future__ import annotations

import math

import pytest

from maxloop.host.walk_summary import walk_summary
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.spread import SOURCES
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.plant.dissipation import DissipationObserver
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.gas import R_CO2_J_PER_KG_K, gas_params_of
from maxloop.sim.plant.params import load_params
from maxloop.sim.plant.resistance import CO2_HEAT_CAPACITY_RATIO, isentropic_work_j

P = load_params()


@pytest.fixture(scope="module")
def summary():
    cosim = Cosim(P, load_loop_config().without_spread(SOURCES), seed=0,
                  observers=[GasObserver(), DissipationObserver()])
    return walk_summary(cosim.run(max_time_s=20.0), P, "host")


def test_isentropic_gas_work_over_weight_and_distance_is_table_iv_s_0_2(summary):
    assert P.gait.specific_resistance == 0.2
    assert summary["specific_resistance"] == pytest.approx(P.gait.specific_resistance, rel=0.10)
    found = summary["specific_resistance_candidates"]
    assert found["definition"] == "gas_isentropic" and found["reference"] == 0.2


def test_the_candidates_are_the_walk_s_energies_over_one_weight_and_distance(summary):
    found = summary["specific_resistance_candidates"]
    assert found["gas_exergy"]["specific_resistance"] == pytest.approx(summary["cost_of_transport"], rel=1e-9)
    assert found["muscle_net_work"]["specific_resistance"] == pytest.approx(
        summary["mechanical_cost_of_transport"], rel=1e-9)
    # adiabatic expansion between the same pressures does less work than the isothermal one
    assert found["gas_isentropic"]["energy_per_step_j"] < found["gas_exergy"]["energy_per_step_j"]
    # steady level walking: what the muscles put in per step is what the impacts and damping take
    assert found["dissipated"]["energy_per_step_j"] == pytest.approx(
        found["muscle_net_work"]["energy_per_step_j"], rel=0.05)


def test_isentropic_work_is_a_closed_volume_s_adiabatic_expansion():
    g = gas_params_of(P)
    rt = R_CO2_J_PER_KG_K * g.temperature_k
    # a closed volume's adiabatic work p dV is V dp / k for a small expansion (dV = -V dp / (k p)),
    # the isothermal's V dp divided by the heat capacity ratio
    small = isentropic_work_j(1e-3, 1.001e6, 1e6, g.temperature_k)
    assert small == pytest.approx(1e-3 * rt * math.log(1.001) / CO2_HEAT_CAPACITY_RATIO, rel=1e-3)
    # and to the isothermal at any pressure ratio as k -> 1
    assert isentropic_work_j(1e-3, 6e5, 2.4e5, g.temperature_k, ratio=1.0 + 1e-7) == pytest.approx(
        1e-3 * rt * math.log(2.5), rel=1e-5)
    assert 1.25 < CO2_HEAT_CAPACITY_RATIO < 1.32            # CO2 near room temperature
    with pytest.raises(ValueError):
        isentropic_work_j(1e-3, 2e5, 6e5, g.temperature_k)
