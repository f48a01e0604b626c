"""The gas account wired to the plant (sim.plant.robot + sim.plant.pneumatics) through PlantEnergyMeter,
with the valves set by hand: no walking needed."""
from __future__ import annotations

import pytest

from maxloop.sim.plant.energy import PlantEnergyMeter
from maxloop.sim.plant.floor import Floor
from maxloop.sim.plant.gas import gas_params_of
from maxloop.sim.loop.launch import initial_state
from maxloop.sim.plant.params import load_params
from maxloop.sim.plant.pneumatics import BACK, FRONT, LATCH_OUTER
from maxloop.sim.plant.robot import Robot

P = load_params()
G = gas_params_of(P)


def run(robot: Robot, meter: PlantEnergyMeter, valves: int, duration_s: float) -> None:
    robot.set_valves(valves)
    dt = P.physics.step_s
    for _ in range(round(duration_s / dt)):
        robot.step(dt)
        meter.after_step(dt)


def line_gas_kg(robot: Robot) -> tuple[float, float]:
    cf, cb = robot.muscle_contractions()
    pn = robot.pneumatics
    return (G.co2_kg(pn.p_front_mpa * 1e6, G.line_volume_m3(cf)),
            G.co2_kg(pn.p_back_mpa * 1e6, G.line_volume_m3(cb)))


def make(co2_kg: float | None = None, valves: int = 0) -> tuple[Robot, PlantEnergyMeter]:
    st = initial_state(P, "standing")
    robot = Robot(P, Floor.level(), st)
    robot.set_valves(valves)
    return robot, PlantEnergyMeter(robot, G, co2_kg)


def test_no_gas_while_the_valves_are_shut_and_every_gram_is_accounted() -> None:
    robot, meter = make()
    run(robot, meter, 0, 0.3)
    assert meter.gas.supply.drawn_kg == 0.0
    run(robot, meter, FRONT | LATCH_OUTER, 0.4)
    run(robot, meter, BACK, 0.4)
    s = meter.gas.supply
    assert s.drawn_kg > 0.0
    assert s.drawn_kg == pytest.approx(G.canister_co2_kg - s.co2_left_kg, rel=1e-12)
    assert sum(meter.gas.drawn_by_valve_kg) == pytest.approx(s.drawn_kg, rel=1e-9)
    assert meter.gas.switch_on_counts == [1, 1, 1, 0]


def test_a_fill_draws_at_least_the_rise_of_the_line_content() -> None:
    robot, meter = make()
    run(robot, meter, 0, 0.05)
    before = line_gas_kg(robot)[0]
    run(robot, meter, FRONT, 0.6)
    after = line_gas_kg(robot)[0]
    drawn = meter.gas.drawn_by_valve_kg[0]
    # equal if the muscle only ever grew while filling; more if it was squeezed and refilled
    assert drawn >= (after - before) * (1 - 1e-9)
    assert drawn == pytest.approx(after - before, rel=0.10)
    assert robot.pneumatics.p_front_mpa > 0.9 * G.stage2_pa / 1e6


def test_a_failing_canister_lowers_the_pressure_the_muscles_reach() -> None:
    fails_below_kg = G.stage2_pa * G.canister_volume_m3 / G.rt_j_per_kg
    robot, meter = make(co2_kg=0.7 * fails_below_kg)
    assert robot.pneumatics.supply_mpa == pytest.approx(0.7 * G.stage2_pa / 1e6, rel=1e-6)
    run(robot, meter, 0, 1.5)                  # vent whatever the launch state held
    run(robot, meter, FRONT, 1.5)
    reached = robot.pneumatics.p_front_mpa
    assert reached < 0.7 * G.stage2_pa / 1e6
    assert reached == pytest.approx(meter.gas.delivered_pressure_pa / 1e6, rel=0.05)


def test_gas_observer_reports_the_steady_steps_it_was_shown() -> None:
    """The cosim observer hooks on a hand-driven robot: fills alternate as in walking, a
    'heel strike' every 0.8 s; the per-step figures are the differences between them."""
    from types import SimpleNamespace

    from maxloop.sim.plant.energy import SUMMARY_KEYS, GasObserver

    robot = Robot(P, Floor.level(), initial_state(P, "standing"))
    cosim = SimpleNamespace(params=P, robot=robot, dt_s=P.physics.step_s)
    obs = GasObserver()
    obs.on_start(cosim)
    strikes = []
    for k in range(6):
        robot.set_valves(FRONT | LATCH_OUTER if k % 2 == 0 else BACK)
        for _ in range(800):
            robot.step(cosim.dt_s)
            obs.meter.after_step(cosim.dt_s)            # the engine's gas step
        strikes.append(SimpleNamespace(t_s=robot.t_s))
        obs.on_heel_strike(cosim, strikes[-1])
    gait = SimpleNamespace(heel_strikes=tuple(strikes), steady_skip_steps=1)
    out = obs.summary(SimpleNamespace(gait=gait))
    assert set(SUMMARY_KEYS) <= set(out)
    marks = obs.meter.ledger.marks
    per_step_mg = (marks[-1].co2_kg - marks[1].co2_kg) * 1e6 / 4
    assert out["co2_per_step_mg"] == pytest.approx(per_step_mg)
    assert out["exergy_per_step_j"] == pytest.approx(
        (marks[-1].exergy_j - marks[1].exergy_j) / 4)
    assert out["energy"]["co2_total_mg"] == pytest.approx(obs.meter.gas.supply.drawn_kg * 1e6)
    assert out["energy"]["reference"]["co2_per_step_mg"] == 208.0


def test_a_negative_canister_content_is_a_user_error(capsys) -> None:
    from maxloop.host.cli import main
    assert main(["sim", "--steps", "2", "--canister-g", "-5", "--no-plots"]) == 2
    assert "--canister-g -5.0 is not a mass of CO2" in capsys.readouterr().err
