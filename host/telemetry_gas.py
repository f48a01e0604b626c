"""CO2 spent by a recorded run, estimated from its telemetry alone (real robot or simulation).

What a frame tells (docs/telemetry.md): the valve byte at its sampling instant, the per-valve
switch-on counters (u8, wrapping), the hip encoder count and the step count. From these the
estimate replays the same gas account as the plant (sim/plant/gas.py):

- latch cylinders: one stroke of bore x stroke per cylinder at every switch-on the counters
  show (a latch pulse may be shorter than the 20 ms frame period, the counter still sees it);
- muscles: the pressure of each muscle line follows its valve with the first-order fill
  (fitted time constant), a valve change seen between two frames is placed half-way; the
  muscle contraction comes from the hip encoder. With the bisecting hip the body is at the
  mean of the leg angles, so the outer legs are half the interleg angle (inner minus outer,
  forward positive, docs/plant.md) behind the body; in sim.plant.muscle's counter-clockwise
  leg-to-body angle that is alpha = +interleg / 2. The line draws the rise of its p V / (R T)
  while open.

The encoder is incremental, so the interleg angle at count zero is not in the frames; unless
given, it is taken as the mean count over the run (the interleg angle swings symmetrically
about zero while walking). A muscle valve switch-on the counters show but the valve bits never
do (a pulse shorter than a frame) is reported as `unseen_muscle_switch_ons`, not costed.
At the first frame both muscles are taken at the relief pressure (the recording starts at
reset or launch); switch-ons before the first frame are not in the counters' differences.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from maxloop.core.errors import UserError
from maxloop.host.telemetry import Frame
from maxloop.sim.plant.gas import LATCH_VALVES, GasParams, GasSystem, gas_params_of

SUBSTEPS_PER_FRAME = 20        # pressure integration steps between two frames
_FRONT_BACK = 0b0011


@dataclass(frozen=True)
class TelemetryGasEstimate:
    frames: int
    duration_s: float
    steps: int                                 # from the frames' step counter
    switch_ons: tuple[int, int, int, int]      # per valve, from the wrapping counters
    unseen_muscle_switch_ons: int
    co2_by_valve_mg: tuple[float, float, float, float]
    co2_mg: float
    co2_per_step_mg: float | None
    hip_zero_count: float
    firmware_resets: int = 0                   # the clock went back: counted from 0 again

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def _wrapped_delta(new: int, old: int, modulus: int) -> int:
    return (new - old) % modulus


def estimate_co2(frames: Sequence[Frame], gas: GasParams, fill_time_constant_s: float,
                 counts_per_rev: int, muscles: Any, hip_zero_count: float | None = None,
                 co2_kg: float | None = None, hip_sign: int = 1) -> TelemetryGasEstimate:
    """Replay the gas account of `frames` (in order). `muscles` is a sim.plant.muscle.MuscleModel
    (its `contractions(alpha)` maps leg-to-body angle to the two contractions)."""
    return estimate_co2_arrays(
        [f.tick_ms for f in frames], [f.valves for f in frames],
        [f.encoder_counts[0] for f in frames], [f.valve_counts for f in frames],
        [f.step_count for f in frames], gas, fill_time_constant_s, counts_per_rev, muscles,
        hip_zero_count, co2_kg, hip_sign)


def estimate_co2_arrays(tick_ms: Sequence[int], valves: Sequence[int],
                        hip_counts: Sequence[int], valve_counts: Sequence[Sequence[int]],
                        step_count: Sequence[int], gas: GasParams, fill_time_constant_s: float,
                        counts_per_rev: int, muscles: Any, hip_zero_count: float | None = None,
                        co2_kg: float | None = None, hip_sign: int = 1) -> TelemetryGasEstimate:
    """`estimate_co2` on per-frame columns (as host.replay.Traces holds them). `hip_sign` is
    the hip encoder's mounting sign (+1: the count rises with the interleg angle)."""
    n_frames = len(tick_ms)
    if n_frames < 2:
        raise UserError(f"{n_frames} telemetry frame(s): too few to estimate the gas spent",
                        "record at least two frames (0.04 s) of the run")
    if fill_time_constant_s <= 0.0:
        raise ValueError("fill time constant must be positive")
    ticks = [int(x) for x in tick_ms]
    vbits = [int(x) for x in valves]
    hips = [int(x) for x in hip_counts]
    vcounts = [[int(c) for c in row] for row in valve_counts]
    if hip_zero_count is None:
        hip_zero_count = sum(hips) / n_frames
    rad_per_count = hip_sign * 2.0 * math.pi / counts_per_rev

    def contractions(k: int) -> tuple[float, float]:
        interleg = (hips[k] - hip_zero_count) * rad_per_count
        return muscles.contractions(0.5 * interleg)

    system = GasSystem(gas, co2_kg)
    relief = gas.relief_pa
    # Muscles are taken at the relief pressure at the first frame, also one whose valve is
    # open: a recording starts at reset or launch, before that fill has been paid.
    pressures = [relief, relief]
    c_prev = contractions(0)
    system.start(vbits[0] & _FRONT_BACK, pressures[0], pressures[1], *c_prev)
    counts = [0, 0, 0, 0]
    seen_muscle_ons = 0
    latch_kg = [0.0, 0.0]
    stroke_kg_per_pa = gas.cylinders_per_valve * gas.cylinder_volume_m3 / gas.rt_j_per_kg
    n = SUBSTEPS_PER_FRAME
    resets = 0
    steps = 0
    for k in range(1, n_frames):
        prev_bits = vbits[k - 1]
        if ticks[k] < ticks[k - 1] and ticks[k - 1] - ticks[k] < 1 << 31:
            # the firmware was reset in between: its clock and counters start again from 0
            # with the valves shut; what happened before the reset is not in the frames
            resets += 1
            prev_bits = 0
            dt_s = ticks[k] / 1000.0
            deltas = list(vcounts[k])
            steps += int(step_count[k])
        else:
            dt_s = _wrapped_delta(ticks[k], ticks[k - 1], 1 << 32) / 1000.0
            deltas = [_wrapped_delta(vcounts[k][b], vcounts[k - 1][b], 256) for b in range(4)]
            steps += _wrapped_delta(int(step_count[k]), int(step_count[k - 1]), 1 << 16)
        for b in range(4):
            counts[b] += deltas[b]
        seen_muscle_ons += bin(vbits[k] & ~prev_bits & _FRONT_BACK).count("1")
        for j, bit in enumerate(LATCH_VALVES):
            for _ in range(deltas[bit]):
                latch_kg[j] += system.supply.draw(stroke_kg_per_pa
                                                  * system.delivered_pressure_pa)
        c_cur = contractions(k)
        gain = 1.0 - math.exp(-dt_s / n / fill_time_constant_s) if dt_s > 0 else 0.0
        for s in range(1, n + 1):
            v = (prev_bits if 2 * s <= n else vbits[k]) & _FRONT_BACK
            for i in (0, 1):
                target = system.delivered_pressure_pa if v >> i & 1 else relief
                pressures[i] += (target - pressures[i]) * gain
            w = s / n
            system.update(v, pressures[0], pressures[1],
                          c_prev[0] + w * (c_cur[0] - c_prev[0]),
                          c_prev[1] + w * (c_cur[1] - c_prev[1]))
        c_prev = c_cur
    by_valve = list(system.drawn_by_valve_kg)
    for j, bit in enumerate(LATCH_VALVES):
        by_valve[bit] += latch_kg[j]
    total = system.supply.drawn_kg
    return TelemetryGasEstimate(
        frames=n_frames,
        duration_s=_wrapped_delta(ticks[-1], ticks[0], 1 << 32) / 1000.0,
        steps=steps,
        switch_ons=tuple(counts),  # type: ignore[arg-type]
        unseen_muscle_switch_ons=max(0, counts[0] + counts[1] - seen_muscle_ons),
        co2_by_valve_mg=tuple(m * 1e6 for m in by_valve),  # type: ignore[arg-type]
        co2_mg=total * 1e6,
        co2_per_step_mg=total * 1e6 / steps if steps > 0 else None,
        hip_zero_count=hip_zero_count,
        firmware_resets=resets,
    )


def estimate_co2_for(frames: Sequence[Frame], max_params: Any,
                     hip_zero_count: float | None = None,
                     hip_sign: int = 1) -> TelemetryGasEstimate:
    """`estimate_co2` with every figure taken from a loaded sim.plant.params.MaxParams."""
    return estimate_co2_from_traces(_FramesAsTraces(frames), max_params, hip_zero_count,
                                    hip_sign)


class _FramesAsTraces:
    def __init__(self, frames: Sequence[Frame]) -> None:
        self.tick_ms = [f.tick_ms for f in frames]
        self.valves = [f.valves for f in frames]
        self.counts = [f.encoder_counts for f in frames]
        self.valve_counts = [f.valve_counts for f in frames]
        self.step_count = [f.step_count for f in frames]


def estimate_co2_from_traces(traces: Any, max_params: Any,
                             hip_zero_count: float | None = None,
                             hip_sign: int = 1) -> TelemetryGasEstimate:
    """The estimate for a host.replay.Traces (columns tick_ms, valves, counts, valve_counts,
    step_count), every figure from a loaded sim.plant.params.MaxParams."""
    from maxloop.sim.plant.muscle import MuscleModel
    try:
        counts_per_rev = int(max_params.raw["sensors_model"]["encoder"]["counts_per_rev"])
    except (KeyError, TypeError, ValueError):
        raise UserError("parameter file lacks [sensors_model.encoder] counts_per_rev",
                        "copy that section from sim/config/max.toml") from None
    return estimate_co2_arrays(
        traces.tick_ms, traces.valves, [row[0] for row in traces.counts], traces.valve_counts,
        traces.step_count, gas_params_of(max_params), max_params.muscle_fit.fill_time_constant_s,
        counts_per_rev, MuscleModel.from_params(max_params), hip_zero_count, None, hip_sign)


def replay_section(traces: Any, params_path: Any = None, truth: Any = None) -> dict[str, Any]:
    """The `co2_estimate` section of `maxloop replay`'s summary: the estimate, and for a
    simulation run the plant's own account beside it. The hip encoder's sign comes from the
    parameter file's telemetry units; its zero, for a simulation run, from the run's reset
    pose, else from the mean count (a walk swings symmetrically about interleg zero)."""
    from maxloop.host.units import load_units
    from maxloop.sim.plant.params import load_params
    params = load_params(params_path)
    units = load_units(params_path)
    zero = None
    if truth is not None:
        units = truth.units(units)
        zero = units.encoders[0].zero_count
    est = estimate_co2_from_traces(traces, params, zero, units.encoders[0].sign)
    out = est.as_dict()
    plant_mg = getattr(truth, "co2_drawn_mg", None) if truth is not None else None
    if plant_mg is not None:
        out["plant_co2_mg"] = float(plant_mg)
        out["estimate_error"] = (est.co2_mg - float(plant_mg)) / float(plant_mg) \
            if plant_mg else None
    return out
