"""A run as an MCAP file (docs/export.md), for Foxglove and PlotJuggler.

Log times are on the wall clock: the run's start (run.json `started_utc`, the moment its
simulated time was 0; an older run without it: its provenance's `created_utc`) plus the
simulated time, in ns since the Unix epoch, so Foxglove shows the day the run was made.
Channels: `json` messages with a `jsonschema` schema, and Foxglove's own schemas (protobuf)
for the 3D panel:

| topic | rate | message |
|---|---|---|
| `/truth` | every physics step (1 kHz) | one row of the truth trace: every column of docs/sim.md |
| `/telemetry` | 50 Hz | a decoded telemetry frame (host/frame_json.py), counts and physical units |
| `/events/valve` | per switching | `valve` (FRONT, BACK, LATCH_OUTER, LATCH_INNER), `on` (bool), `valves` (the byte after) |
| `/events/heel_strike` | per step | `foot` (outer/inner: the swing foot that lands), `step` (index in steps.csv), `length_m` |
| `/run` | once, at the start | summary.json and run.json (`summary`, `run`) |
| `/scene` | 30 Hz | `foxglove.SceneUpdate`: the robot (host/foxglove_scene.py: links, feet, knees lit while latched, valves, floor) |
| `/tf` | 30 Hz | `foxglove.FrameTransforms`: the `hip` frame in `world` (the 3D panel follows it) |

Needs the `mcap` package (`pip install 'maxloop[mcap]'`) and, for `/scene` and `/tf`,
foxglove-sdk (`maxloop[foxglove]`); make test installs both. Without foxglove-sdk the file
has the other channels and the export says so.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from maxloop.core.errors import UserError, os_error
from maxloop.sim.loop.trace import find_truth, load_truth

VALVES = ("FRONT", "BACK", "LATCH_OUTER", "LATCH_INNER")
PROFILE = ""        # no ROS profile: plain JSON channels


SCENE_HZ = 30.0


def _ns(t_s: float) -> int:
    return max(0, int(round(t_s * 1e9)))


def start_ns(meta: dict) -> int:
    """Wall-clock ns since the epoch at simulated time 0 (module text)."""
    from datetime import datetime
    stamp = meta.get("started_utc") or meta.get("provenance", {}).get("created_utc")
    if not stamp:
        return 0
    try:
        moment = datetime.fromisoformat(str(stamp).replace("Z", "+00:00"))
    except ValueError:
        return 0
    return int(round(moment.timestamp() * 1e9))


def _schema(title: str, properties: dict[str, str]) -> bytes:
    return json.dumps({"title": title, "type": "object",
                       "properties": {k: {"type": v} for k, v in properties.items()}}).encode()


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def export_mcap(run_dir: Path, out_path: Path) -> dict[str, int]:
    """Write `out_path` from the run directory; returns the message count per topic."""
    try:
        from mcap.writer import Writer
    except ImportError:
        raise UserError("the MCAP export needs the mcap package",
                        "install it: .venv/bin/pip install 'maxloop[mcap]' (make venv does)") from None
    from maxloop.host.frame_json import frame_json
    from maxloop.host.sim_truth import load_truth as load_sim_truth
    from maxloop.host.telemetry import decode_all
    from maxloop.host.units import load_units

    run_dir = Path(run_dir)
    truth_path = find_truth(run_dir)
    if truth_path is None or not (run_dir / "run.json").is_file():
        raise UserError(f"{run_dir} is not a run directory of maxloop sim (no truth/ or run.json)",
                        "give a runs/<time>/ directory written by maxloop sim")
    truth = load_truth(truth_path)
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").is_file() else {}
    meta = json.loads((run_dir / "run.json").read_text())
    params_file = run_dir / "params.toml"
    units = load_sim_truth(run_dir).units(load_units(params_file if params_file.is_file() else None))
    frames, _ = decode_all((run_dir / "telemetry.bin").read_bytes()) \
        if (run_dir / "telemetry.bin").is_file() else ([], None)
    scene_params = None
    try:
        from maxloop.host.foxglove_scene import sdk
        from maxloop.sim.plant.params import load_params
        sdk()
        scene_params = load_params(params_file if params_file.is_file() else None)
    except UserError:
        pass              # no foxglove-sdk: no /scene and /tf (the caller says so from the counts)
    steps = []
    if (run_dir / "steps.csv").is_file():
        with (run_dir / "steps.csv").open(newline="") as fh:
            steps = list(csv.DictReader(fh))

    columns = list(truth)
    counts = {"/truth": 0, "/telemetry": 0, "/events/valve": 0, "/events/heel_strike": 0, "/run": 0,
              "/scene": 0, "/tf": 0}
    t0_ns = start_ns(meta)
    try:
        fh = out_path.open("wb")
    except OSError as err:
        raise os_error(err, f"cannot write {out_path}: {err.strerror}", "give a writable --out path") from None
    with fh:
        w = Writer(fh)
        w.start(profile=PROFILE, library="maxloop")

        def channel(topic: str, title: str, props: dict[str, str]) -> int:
            sid = w.register_schema(name=title, encoding="jsonschema", data=_schema(title, props))
            return w.register_channel(topic=topic, message_encoding="json", schema_id=sid)

        def put(cid: int, topic: str, t_s: float, doc: dict | bytes) -> None:
            t_ns = t0_ns + _ns(t_s)
            w.add_message(channel_id=cid, log_time=t_ns, publish_time=t_ns, sequence=counts[topic],
                          data=doc if isinstance(doc, bytes) else json.dumps(doc).encode())
            counts[topic] += 1

        c_run = channel("/run", "maxloop.Run", {"summary": "object", "run": "object"})
        put(c_run, "/run", 0.0, {"summary": summary, "run": meta})

        c_truth = channel("/truth", "maxloop.Truth", {c: "number" for c in columns})
        table = np.column_stack([truth[c].astype(float) for c in columns])
        t = truth["t_s"]
        for i in range(len(t)):
            put(c_truth, "/truth", float(t[i]),
                {c: _jsonable(v) for c, v in zip(columns, table[i].tolist())})

        if frames:
            sample = frame_json(frames[0], units)
            c_tel = channel("/telemetry", "maxloop.Telemetry",
                            {k: "string" if isinstance(v, str) else "number" for k, v in sample.items()})
            for f in frames:
                doc = frame_json(f, units)
                put(c_tel, "/telemetry", doc["t_s"], doc)

        c_valve = channel("/events/valve", "maxloop.ValveEvent",
                          {"valve": "string", "on": "boolean", "valves": "integer"})
        v = truth["valves"].astype(int)
        for i in np.flatnonzero(np.diff(v)) + 1:
            changed = int(v[i] ^ v[i - 1])
            for bit, name in enumerate(VALVES):
                if changed >> bit & 1:
                    put(c_valve, "/events/valve", float(t[i]),
                        {"valve": name, "on": bool(v[i] >> bit & 1), "valves": int(v[i])})

        c_heel = channel("/events/heel_strike", "maxloop.HeelStrike",
                         {"foot": "string", "step": "integer", "length_m": "number"})
        for k, s in enumerate(steps):
            t_hs = float(s["start_s"]) + float(s["duration_s"])
            put(c_heel, "/events/heel_strike", t_hs,
                {"foot": s["swing_foot"], "step": k, "length_m": float(s["length_m"])})
        if scene_params is not None:
            write_scene(w, put, truth, scene_params, t0_ns)
        w.finish()
    return counts


def write_scene(w, put, truth, params, t0_ns: int) -> None:
    """/scene and /tf at SCENE_HZ from the truth trace (host/foxglove_scene.py)."""
    from foxglove import messages as m
    from maxloop.host.foxglove_scene import ROW_KEYS, hip_transform, scene_update, schema_of

    def channel(topic: str, cls) -> int:
        name, encoding, data = schema_of(cls)
        sid = w.register_schema(name=name, encoding=encoding, data=data)
        return w.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)

    c_scene, c_tf = channel("/scene", m.SceneUpdate), channel("/tf", m.FrameTransforms)
    t = np.asarray(truth["t_s"])
    cols = {k: np.asarray(truth[k]) for k in ROW_KEYS}
    floor_xy = floor_profile(truth)
    for i in np.unique(np.searchsorted(t, np.arange(t[0], t[-1], 1.0 / SCENE_HZ))):
        row = {k: float(cols[k][i]) for k in ROW_KEYS}
        t_ns = t0_ns + _ns(float(t[i]))
        put(c_scene, "/scene", float(t[i]), scene_update(row, params, t_ns, floor_xy).encode())
        put(c_tf, "/tf", float(t[i]), hip_transform(row, t_ns).encode())


def floor_profile(truth, spacing_m: float = 0.05) -> list[tuple[float, float]]:
    """The floor's height under the hip and the feet over the run, one point per spacing_m."""
    fx = np.concatenate([truth["hip_x_m"], truth["outer_foot_x_m"], truth["inner_foot_x_m"]])
    fy = np.concatenate([np.asarray(truth["hip_y_m"]) - truth["hip_height_m"],
                         np.asarray(truth["outer_foot_y_m"]) - truth["outer_foot_height_m"],
                         np.asarray(truth["inner_foot_y_m"]) - truth["inner_foot_height_m"]])
    order = np.argsort(fx)
    fx, fy = fx[order], fy[order]
    grid = np.arange(fx[0] - 1.0, fx[-1] + 1.0, spacing_m)
    return list(zip(grid.tolist(), np.interp(grid, fx, fy).tolist()))
