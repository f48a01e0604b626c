"""The CO2 estimate from telemetry frames alone agrees with the plant's own gas account.

A synthetic walk (no robot needed): valves alternating each step as the firmware does, latch
pulses shorter than a frame, the legs swinging through +-0.275 rad about the body, muscle
pressures with the first-order fill, all at 1 ms; frames sampled every 20 ms with wrapping
switch counters and an incremental hip encoder whose zero is unknown to the estimator.
"""
from __future__ import annotations

import math

import pytest

from maxloop.core.errors import UserError
from maxloop.host.telemetry import make_frame
from maxloop.host.telemetry_gas import estimate_co2
from maxloop.sim.plant.gas import (VALVE_BACK, VALVE_FRONT, VALVE_LATCH_INNER, VALVE_LATCH_OUTER, GasSystem,
                     load_gas_params)

P = load_gas_params()
TAU_S = 0.25
CPR = 2000
STEP_S = 1 / 1.2
LATCH_PULSE_S = 0.015


class Muscles:
    """Contractions of the two groups at leg-to-body angle alpha (the plant's geometry)."""

    arm_m, limit_rad = 0.06, 0.35

    def contractions(self, alpha_rad: float) -> tuple[float, float]:
        length = P.muscle_extended_length_m
        return (self.arm_m * (alpha_rad + self.limit_rad) / length,
                self.arm_m * (self.limit_rad - alpha_rad) / length)


def synthetic_walk(steps: int, hip_offset_counts: int, counter_start: int = 250):
    muscles = Muscles()
    gas = GasSystem(P)
    dt = 1e-3
    k = 1.0 - math.exp(-dt / TAU_S)
    p = [P.relief_pa, P.relief_pa]
    counters = [counter_start] * 4
    frames, prev_valves = [], 0
    n = round(steps * STEP_S / dt)
    for tick in range(n + 1):
        t = tick * dt
        step = int(t / STEP_S)
        phase = t - step * STEP_S
        front = step % 2 == 0
        valves = (1 << VALVE_FRONT) if front else (1 << VALVE_BACK)
        if phase < LATCH_PULSE_S:
            valves |= 1 << (VALVE_LATCH_OUTER if front else VALVE_LATCH_INNER)
        sign = 1.0 if front else -1.0            # FRONT pulls the outer legs forward
        alpha = -sign * 0.275 * math.cos(math.pi * phase / STEP_S)
        for i in (0, 1):
            target = gas.delivered_pressure_pa if valves >> i & 1 else P.relief_pa
            p[i] += (target - p[i]) * k
        if tick == 0:
            gas.start(valves, p[0], p[1], *muscles.contractions(alpha))
        else:
            gas.update(valves, p[0], p[1], *muscles.contractions(alpha))
        for b in range(4):
            if (valves & ~prev_valves) >> b & 1:
                counters[b] = (counters[b] + 1) % 256
        prev_valves = valves
        if tick % 20 == 7:
            interleg = 2.0 * alpha          # inner minus outer leg, forward positive
            # a frame the firmware can send (docs/telemetry.md "Plausibility"): tick_ms a
            # frame tick (all shifted by 13 ms alike), the state its muscle valve's
            state = 2 if valves & 1 else 3 if valves & 2 else 0
            frames.append(make_frame(
                seq=len(frames) % 256, tick_ms=tick + 13, valves=valves, step_count=step,
                state=state,
                encoder_counts=(math.floor(interleg * CPR / (2 * math.pi)) + hip_offset_counts,
                                0, 0, 0),
                valve_counts=tuple(counters)))
    return gas, frames, muscles


def test_estimate_from_frames_agrees_with_the_plant_account() -> None:
    gas, frames, muscles = synthetic_walk(steps=24, hip_offset_counts=-137)
    est = estimate_co2(frames, P, TAU_S, CPR, muscles)
    plant_mg = gas.supply.drawn_kg * 1e6
    first_frame_s = frames[0].tick_ms / 1000.0
    assert est.switch_ons[VALVE_LATCH_OUTER] + est.switch_ons[VALVE_LATCH_INNER] == 23
    assert est.unseen_muscle_switch_ons == 0
    assert est.hip_zero_count == pytest.approx(-137, abs=3)    # mean over a symmetric walk
    # the plant also paid the latch pulse before the first frame (7 ms in): one stroke
    one_stroke_mg = gas.drawn_by_valve_kg[VALVE_LATCH_OUTER] * 1e6 / 12
    assert first_frame_s > 0
    assert est.co2_mg == pytest.approx(plant_mg - one_stroke_mg, rel=0.01)
    latch_mg = est.co2_by_valve_mg[VALVE_LATCH_OUTER] + est.co2_by_valve_mg[VALVE_LATCH_INNER]
    plant_latch_mg = (gas.drawn_by_valve_kg[VALVE_LATCH_OUTER]
                      + gas.drawn_by_valve_kg[VALVE_LATCH_INNER]) * 1e6
    assert latch_mg == pytest.approx(plant_latch_mg - one_stroke_mg, rel=1e-9)


def test_counters_wrap_without_losing_switch_ons() -> None:
    _, frames, muscles = synthetic_walk(steps=6, hip_offset_counts=0, counter_start=254)
    assert any(f.valve_counts[VALVE_FRONT] < frames[0].valve_counts[VALVE_FRONT] for f in frames)
    est = estimate_co2(frames, P, TAU_S, CPR, muscles)
    assert est.switch_ons[VALVE_FRONT] == 2 and est.switch_ons[VALVE_BACK] == 3
    assert est.steps == 5


def test_idle_frames_cost_nothing_and_too_few_frames_are_a_user_error() -> None:
    frames = [make_frame(seq=i, tick_ms=20 * i, valve_counts=(9, 9, 9, 9)) for i in range(50)]
    est = estimate_co2(frames, P, TAU_S, CPR, Muscles())
    assert est.co2_mg == 0.0 and est.co2_per_step_mg is None
    with pytest.raises(UserError, match="too few"):
        estimate_co2(frames[:1], P, TAU_S, CPR, Muscles())


def test_maxloop_replay_reports_the_estimate(tmp_path) -> None:
    """`maxloop replay` on a recording of the synthetic walk: its co2_estimate is the
    estimator's figure, which agrees with the plant's account as above."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from maxloop.host.telemetry import encode
    from maxloop.host.telemetry_gas import estimate_co2_for
    from maxloop.sim.plant.params import load_params

    gas, frames, _ = synthetic_walk(steps=8, hip_offset_counts=40)
    (tmp_path / "telemetry.bin").write_bytes(b"".join(encode(f) for f in frames))
    repo = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-m", "maxloop.host.cli", "replay", str(tmp_path)],
                          cwd=repo, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = json.loads((tmp_path / "replay.json").read_text())["co2_estimate"]
    assert got["co2_mg"] == pytest.approx(estimate_co2_for(frames, load_params()).co2_mg,
                                          rel=1e-9)
    assert got["switch_ons"] == [(a - b) % 256 for a, b in zip(frames[-1].valve_counts,
                                                               frames[0].valve_counts)]
    assert "CO2 spent" in proc.stdout


def test_a_firmware_reset_mid_recording_counts_on_from_zero() -> None:
    """Two recordings glued together, the second after a reset (clock, counters and step
    count from 0): the estimate is the sum of the two estimates."""
    from dataclasses import replace

    _, first, muscles = synthetic_walk(steps=6, hip_offset_counts=0)
    _, second, _ = synthetic_walk(steps=6, hip_offset_counts=0, counter_start=0)
    both = first + [replace(f, seq=(f.seq + len(first)) % 256) for f in second]
    zero = 0.0
    est = [estimate_co2(fr, P, TAU_S, CPR, muscles, hip_zero_count=zero)
           for fr in (first, second, both)]
    assert est[2].firmware_resets == 1
    assert est[2].steps == est[0].steps + est[1].steps + second[0].step_count
    assert est[2].switch_ons == tuple(a + b + c for a, b, c in zip(
        est[0].switch_ons, est[1].switch_ons, second[0].valve_counts))
    # the second part's first latch stroke (counted since reset) is in the glued estimate
    one_stroke_mg = est[0].co2_by_valve_mg[VALVE_LATCH_OUTER] / est[0].switch_ons[VALVE_LATCH_OUTER]
    assert est[2].co2_mg == pytest.approx(est[0].co2_mg + est[1].co2_mg + one_stroke_mg,
                                          rel=0.02)
