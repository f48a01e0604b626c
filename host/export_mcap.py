"""A run as an MCAP file (docs/export.md), for Foxglove and PlotJuggler.

Channels, all `json` messages with a `jsonschema` schema, log time = simulated time in ns
since the firmware's reset:

| topic | rate | message |
|---|---|---|
| `/truth` | every physics step (1 kHz) | one row of the truth trace: every column of docs/sim.md |
| `/telemetry` | 50 Hz | a decoded telemetry frame (host/frame_json.py), counts and physical units |
| `/events/valve` | per switching | `valve` (FRONT, BACK, LATCH_OUTER, LATCH_INNER), `on` (bool), `valves` (the byte after) |
| `/events/heel_strike` | per step | `foot` (outer/inner: the swing foot that lands), `step` (index in steps.csv), `length_m` |
| `/run` | once, at t = 0 | summary.json and run.json (`summary`, `run`) |

Needs the `mcap` package: `pip install 'maxloop[mcap]'` (make test installs it).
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


def _ns(t_s: float) -> int:
    return max(0, int(round(t_s * 1e9)))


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
    steps = []
    if (run_dir / "steps.csv").is_file():
        with (run_dir / "steps.csv").open(newline="") as fh:
            steps = list(csv.DictReader(fh))

    columns = list(truth)
    counts = {"/truth": 0, "/telemetry": 0, "/events/valve": 0, "/events/heel_strike": 0, "/run": 0}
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

        def put(cid: int, topic: str, t_s: float, doc: dict) -> None:
            w.add_message(channel_id=cid, log_time=_ns(t_s), publish_time=_ns(t_s),
                          sequence=counts[topic], data=json.dumps(doc).encode())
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
        w.finish()
    return counts
