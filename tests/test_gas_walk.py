"""The gas bill of the walking robot, in closed loop (firmware + plant, sim.loop.cosim).

Targets from `[energy]` of sim/config/max.toml (the study, Sect. VII-D): 208 mg of CO2 per step
(the dead volume is calibrated to it: within 10 %); exergy per step, cost of transport and
minutes per canister are predictions (within 15 %). The telemetry estimate of a simulated run
agrees with the plant's own account; a walk to an empty canister ends in a detected fall.
"""
from __future__ import annotations

import bisect

import pytest

from maxloop.host.telemetry import decode_all
from maxloop.host.telemetry_gas import estimate_co2_for
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.gas import gas_params_of
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.plant.params import load_params

pytestmark = pytest.mark.slow

P = load_params()
REF = P.raw["energy"]
WALK_S = 40.0


class DrawnTrace:
    """Observer recording the plant's cumulative CO2 at every physics step (tests only)."""

    def __init__(self, gas_observer: GasObserver) -> None:
        self.gas = gas_observer
        self.t_s: list[float] = []
        self.drawn_mg: list[float] = []

    def on_step(self, cosim) -> None:
        self.t_s.append(cosim.robot.t_s)
        self.drawn_mg.append(self.gas.meter.gas.supply.drawn_kg * 1e6)

    def at(self, t_s: float) -> float:
        i = min(bisect.bisect_left(self.t_s, t_s - 1e-9), len(self.t_s) - 1)
        return self.drawn_mg[i]


@pytest.fixture(scope="module")
def walk():
    gas = GasObserver()
    trace = DrawnTrace(gas)
    result = Cosim(P, load_loop_config(), observers=[gas, trace]).run(max_time_s=WALK_S)
    return result, gas, trace, gas.summary(result)


def test_default_gait_draws_the_reference_gas_per_step(walk) -> None:
    result, _, _, s = walk
    assert not result.gait.fell, result.gait.fall
    assert s["co2_per_step_mg"] == pytest.approx(REF["co2_per_step_mg"], rel=0.10)


def test_exergy_per_step_is_the_reference(walk) -> None:
    _, _, _, s = walk
    assert s["exergy_per_step_j"] == pytest.approx(REF["exergy_per_step_j"], rel=0.15)


def test_cost_of_transport_is_the_reference(walk) -> None:
    _, _, _, s = walk
    assert s["cost_of_transport"] == pytest.approx(REF["specific_cost_of_transport"], rel=0.15)


def test_canister_lasts_the_reference_time(walk) -> None:
    _, _, _, s = walk
    assert s["canister_life_min"] == pytest.approx(REF["walking_time_per_canister_min"],
                                                   rel=0.15)


def test_telemetry_estimate_agrees_with_the_plant_account(walk) -> None:
    result, _, trace, _ = walk
    frames, stats = decode_all(result.uart)
    assert len(frames) > 100 and stats.crc_failures == 0
    est = estimate_co2_for(frames, P)
    plant_mg = trace.at(frames[-1].time_s) - trace.at(frames[0].time_s)
    assert est.co2_mg == pytest.approx(plant_mg, rel=0.02)


def test_walk_to_an_empty_canister_ends_in_a_detected_fall() -> None:
    """Start 2 g above the point where the canister can no longer hold 0.6 MPa (about ten
    steps' worth): the robot walks, the supply sags, the hip action weakens, it falls, and
    the run ends cleanly with the fall detected (the full canister walks on: see above)."""
    g = gas_params_of(P)
    fails_below_kg = g.stage2_pa * g.canister_volume_m3 / g.rt_j_per_kg
    gas = GasObserver(co2_kg=fails_below_kg + 2e-3)
    result = Cosim(P, load_loop_config(), observers=[gas]).run(max_time_s=120.0)
    s = gas.summary(result)
    assert result.gait.fell, "walked on with a failing supply"
    assert len(result.gait.steps) >= 10                      # it walked while it could
    assert not s["energy"]["regulation_held"]
    assert s["energy"]["supply_end_mpa"] < 0.9 * g.stage2_pa / 1e6
    assert 0.0 <= s["energy"]["canister_left_g"] < fails_below_kg * 1e3
