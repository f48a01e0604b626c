"""One decoded telemetry frame as a flat JSON object, in counts and in physical units.

The same object goes to PlotJuggler over UDP (`maxloop log --udp`, `maxloop sim --serve-pty
--udp`; host/udp.py) and into the `/telemetry` channel of an MCAP export (host/export_mcap.py),
so the real robot and the simulation look the same in either tool. Keys (docs/export.md):
`t_s`, `tick_ms`, `seq`, `version`, `<encoder>_count` and `<encoder>_rad` for hip,
inner_knee, left_outer_knee, right_outer_knee, `gyro_adc`, `body_rate_rad_s`, `outer`,
`inner`, `start` (switches 0/1), `valves` and one 0/1 key per valve (front, back,
latch_outer, latch_inner), `state`, `state_name`, `fault`, `fault_name`, `step_count`,
`<encoder>_errors`, `flags`.
"""
from __future__ import annotations

from typing import Any

from maxloop.host.telemetry import ENCODER_NAMES, FAULT_NAMES, STATE_NAMES, VALVE_NAMES, Frame
from maxloop.host.units import Units


def frame_json(frame: Frame, units: Units) -> dict[str, Any]:
    out: dict[str, Any] = {"t_s": frame.time_s, "tick_ms": frame.tick_ms, "seq": frame.seq,
                           "version": frame.version_str}
    for name, count, angle in zip(ENCODER_NAMES, frame.encoder_counts, units.angles_rad(frame.encoder_counts)):
        out[f"{name}_count"] = count
        out[f"{name}_rad"] = float(angle)
    out["gyro_adc"] = frame.gyro_adc
    out["body_rate_rad_s"] = float(units.gyro.rate_rad_s(frame.gyro_x16))
    out.update(outer=int(frame.outer), inner=int(frame.inner), start=int(frame.start),
               valves=frame.valves)
    for bit, name in enumerate(VALVE_NAMES):
        out[name] = frame.valves >> bit & 1
    out.update(state=frame.state, state_name=STATE_NAMES.get(frame.state, str(frame.state)),
               fault=frame.fault, fault_name=FAULT_NAMES.get(frame.fault, str(frame.fault)),
               step_count=frame.step_count, flags=frame.flags)
    for name, errors in zip(ENCODER_NAMES, frame.encoder_errors):
        out[f"{name}_errors"] = errors
    return out
