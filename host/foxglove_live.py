"""`maxloop sim --foxglove [PORT]`: the walk served live over Foxglove's WebSocket protocol
(`foxglove.websocket.v1`, through foxglove-sdk; docs/live.md).

A Cosim observer. It starts the SDK's WebSocket server before the walk and, at each drain of
the firmware's UART (every 10 ms of simulated time), logs:

| topic | rate | message |
|---|---|---|
| `/telemetry` | 50 Hz | each decoded frame, the flat JSON of host/frame_json.py |
| `/truth` | 50 Hz or more (each UART drain that carries bytes) | the plant's truth subset (host/live_truth.py), the truth trace's column names |
| `/events/valve` | per switching | `valve`, `on`, `valves` (as in the MCAP export) |
| `/events/heel_strike` | per heel strike | `foot` (the swing foot that lands), `t_s` |
| `/scene` | 30 Hz | `foxglove.SceneUpdate`: the robot (host/foxglove_scene.py) |
| `/tf` | 30 Hz | `foxglove.FrameTransforms`: the `hip` frame in `world` |

Log times are on the wall clock (the walk's start plus the simulated time), as in the MCAP
export, so a live view and a recorded file line up. With `--realtime` it is watched as it
walks; without, the walk runs as fast as it can and a viewer sees it pass in a moment.
"""
from __future__ import annotations

import time
from typing import Any

from maxloop.core.errors import UserError
from maxloop.host.foxglove_scene import hip_transform, scene_update, sdk

DEFAULT_PORT = 8765
SCENE_PERIOD_S = 1.0 / 30.0
VALVES = ("FRONT", "BACK", "LATCH_OUTER", "LATCH_INNER")
TOPICS = ("/telemetry", "/truth", "/events/valve", "/events/heel_strike", "/scene", "/tf")


def parse_port(value: int | None) -> int:
    if value is None or not 0 <= value < 65536:
        raise UserError(f"--foxglove {value} is not a TCP port",
                        f"give --foxglove PORT from 1 to 65535 (default {DEFAULT_PORT}; 0: any free port)")
    return value


class FoxgloveLive:
    """The WebSocket server and its channels; an observer of the co-simulation."""

    def __init__(self, port: int, params, host: str = "127.0.0.1") -> None:
        foxglove = sdk()
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

        self.params = params
        try:
            self.server = foxglove.start_server(name="maxloop", host=host, port=parse_port(port))
        except Exception as err:        # the SDK raises its own error for a port in use
            raise UserError(f"--foxglove {port}: cannot serve on {host}:{port} ({err})",
                            "give another port, e.g. --foxglove 0 for any free one") from None
        self.port = self.server.port
        obj = {"type": "object"}
        self.telemetry = foxglove.Channel("/telemetry", schema=obj, message_encoding="json")
        self.truth = foxglove.Channel("/truth", schema=obj, message_encoding="json")
        self.valve = foxglove.Channel("/events/valve", schema=obj, message_encoding="json")
        self.heel = foxglove.Channel("/events/heel_strike", schema=obj, message_encoding="json")
        self.scene = SceneUpdateChannel("/scene")
        self.tf = FrameTransformsChannel("/tf")
        self.cosim = None
        self.t0_ns = time.time_ns()
        self.decoder = None
        self.units = None
        self.valves = None
        self.next_scene_s = 0.0
        self.counts = dict.fromkeys(TOPICS, 0)

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def _ns(self, t_s: float) -> int:
        return self.t0_ns + int(round(t_s * 1e9))

    def _log(self, channel, topic: str, msg: Any, t_s: float) -> None:
        channel.log(msg, log_time=self._ns(t_s))
        self.counts[topic] += 1

    # ---- the observer's hooks (sim/loop/cosim.py Observer) ------------------------------------
    def on_start(self, cosim) -> None:
        from maxloop.host.sim_truth import SimTruth
        from maxloop.host.telemetry import Decoder
        from maxloop.host.units import load_units
        self.cosim = cosim
        self.t0_ns = time.time_ns() - int(round(cosim.robot.t_s * 1e9))
        self.decoder = Decoder()
        # the firmware counts from 0 at reset: the units zeroed at the start pose (as host/udp.py)
        self.units = SimTruth(columns={}, meta=cosim.meta()).units(load_units(cosim.loop.source))

    def on_uart(self, data: bytes, t_s: float) -> None:
        from maxloop.host.frame_json import frame_json
        from maxloop.host.foxglove_scene import ROW_KEYS
        from maxloop.host.live_truth import truth_now
        for frame in self.decoder.feed(data):
            doc = frame_json(frame, self.units)
            self._log(self.telemetry, "/telemetry", doc, doc["t_s"])
        truth = truth_now(self.cosim)
        self._log(self.truth, "/truth", truth, t_s)
        valves = truth["valves"]
        if self.valves is not None and valves != self.valves:
            changed = valves ^ self.valves
            for bit, name in enumerate(VALVES):
                if changed >> bit & 1:
                    self._log(self.valve, "/events/valve",
                              {"valve": name, "on": bool(valves >> bit & 1), "valves": valves}, t_s)
        self.valves = valves
        if t_s >= self.next_scene_s:
            # on a 30 Hz grid: the drains with bytes come every 10 or 20 ms
            self.next_scene_s = max(self.next_scene_s + SCENE_PERIOD_S, t_s - SCENE_PERIOD_S)
            row = {k: truth[k] for k in ROW_KEYS}
            self._log(self.scene, "/scene", scene_update(row, self.params, self._ns(t_s), self._floor(row)), t_s)
            self._log(self.tf, "/tf", hip_transform(row, self._ns(t_s)), t_s)

    def on_heel_strike(self, cosim, strike) -> None:
        self._log(self.heel, "/events/heel_strike", {"foot": strike.foot, "t_s": float(strike.t_s)},
                  float(strike.t_s))

    def _floor(self, row: dict) -> list[tuple[float, float]]:
        """The floor 2 m either side of the hip, every 5 cm, from the run's floor profile."""
        fh = self.cosim.floor_height.height
        x0 = row["hip_x_m"]
        return [(x0 + 0.05 * k, float(fh(x0 + 0.05 * k))) for k in range(-40, 41)]

    def summary(self, result) -> dict:
        return {"foxglove": {"url": self.url, "messages": dict(self.counts)}}

    def close(self) -> None:
        self.server.stop()
