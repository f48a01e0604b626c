"""Parameter studies: walk the closed loop once per value of one or more parameters.

A sweep axis is a parameter and its values, written as on the command line:

    body.com_forward_m=-0.002:0.003:6      six values from -2 mm to +3 mm (ends included)
    foot.forward_offset_m=0.005,0.01,0.015 a list
    firmware.debounce_ms=1,5,15            a firmware parameter (binding/firmware.FirmwareParams)
    floor.step_m=-0.01:0.01:5              the floor: a step (or slope_rad, random_m) 3 m ahead
    floor.seed=0:9:10                      with floor.random_m: the random floor's seeds
    floor.start_m=3:3.3:4                  where the swept floor starts (the gait phase it meets)
    fault.push.j=0:4:5                     a number of an injected fault (docs/faults.md): of the
                                           fault --inject gave, or of KIND with its defaults

Any number in the parameter file can be swept by its dotted path (`[section] key`, or
`[section.sub] key` as `section.sub.key`); the changed document goes through the same loader
and checks as the file itself, so a value out of range is refused with the key named.
Several axes make a grid (every combination). Each point is one walk of the real firmware
with the plant (sim/loop/cosim.py), all with the same seed, so points differ only by the
parameter. The walks run in parallel worker processes (docs/sweep.md).
"""
from __future__ import annotations

import copy
import csv
import dataclasses
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from maxloop.core.errors import UserError
from maxloop.sim.plant.floor import Floor
from maxloop.sim.studies.executor import Identity, map_walks

FIRMWARE_PREFIX = "firmware."
FLOOR_PREFIX = "floor."
# Floors a sweep can vary, each by one number; the change starts FLOOR_START_X_M ahead of the
# launch, where the walker is in its steady gait (about 9 steps in).
FLOOR_START_X_M = 3.0
# name -> (the floor of a value, a seed and where it starts; smallest and largest value a
# walker could meet)
FLOOR_AXES: dict[str, tuple[Callable[[float, int, float], Floor], float, float]] = {
    "floor.step_m": (lambda rise_m, seed, x_m: Floor.steps([x_m], [rise_m]), -0.2, 0.2),
    "floor.slope_rad": (lambda angle_rad, seed, x_m: Floor.slope(angle_rad, x_m), -0.5, 0.5),
    "floor.random_m": (lambda amplitude_m, seed, x_m: (Floor.random(seed, amplitude_m, start_x_m=x_m)
                                                       if amplitude_m > 0 else Floor.level()), 0.0, 0.05),
}
# Axes that modify the swept floor rather than make one: its random heights' seed (apart from
# --seed, which seeds the sensor noise) and where it starts, so that a sweep can measure over
# floor seeds and over the gait phase at which the walker meets the change.
# name -> (smallest, largest, integer)
FLOOR_MODIFIERS: dict[str, tuple[float, float, bool]] = {
    "floor.seed": (0, 2**31 - 1, True),
    "floor.start_m": (1.0, 50.0, False),
}
# The gait figures a sweep records per point (summary.json keys, docs/sim.md).
FIGURES = ("steps", "fell", "fall_kind", "fall_time_s", "stopped_time_s", "steady_steps", "step_length_m",
           "step_frequency_hz", "speed_m_s", "interleg_at_heelstrike_rad",
           "end_state.interleg_rate_rad_s", "end_state.body_rate_rad_s", "body_pitch_max_rad",
           "min_clearance_m", "knee_extension_s", "bisection_error_max_rad",
           "co2_per_step_mg", "cost_of_transport", "canister_life_min",
           "fault_detected", "fault_time_to_detect_s")
FAULT_PREFIX = "fault."         # fault.KIND.KEY: a number of an injected fault (sim/loop/faults.py)
SETTING_FIX = ("write --set SECTION.KEY=V1,V2,... or --set SECTION.KEY=START:STOP:COUNT "
               "(e.g. --set body.com_forward_m=-0.002:0.003:6; docs/sweep.md)")


MAX_AXIS_VALUES = 10_000      # values of one axis (a range is counted before it is made)


@dataclass(frozen=True)
class Axis:
    """One swept parameter: its dotted name and the values it takes."""

    name: str
    values: tuple[float, ...]


def parse_axis(setting: str) -> Axis:
    """`NAME=V1,V2,...` or `NAME=START:STOP:COUNT` (COUNT values, both ends included)."""
    name, eq, spec = setting.partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not name or not spec or "." not in name:
        raise UserError(f"--set {setting!r} is not a parameter and its values", SETTING_FIX)
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError("a range is START:STOP:COUNT")
            start, stop = float(parts[0]), float(parts[1])
            count = int(parts[2])
            if not 1 <= count <= MAX_AXIS_VALUES:
                raise ValueError(f"COUNT must be from 1 to {MAX_AXIS_VALUES}")
            # rounded to 12 significant digits: 0.001, not 0.0010000000000000005
            values = [start] if count == 1 else [float(f"{start + (stop - start) * k / (count - 1):.12g}")
                                                  for k in range(count)]
        else:
            values = [float(v) for v in spec.split(",")]
            if len(values) > MAX_AXIS_VALUES:
                raise ValueError(f"at most {MAX_AXIS_VALUES} values")
    except ValueError as err:
        raise UserError(f"--set {setting!r}: {err}", SETTING_FIX) from None
    if not all(math.isfinite(v) for v in values):
        raise UserError(f"--set {setting!r}: every value must be a finite number", SETTING_FIX)
    return Axis(name, tuple(values))


def grid(axes: Sequence[Axis]) -> list[dict[str, float]]:
    """Every combination of the axes' values, the last axis varying fastest."""
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise UserError(f"a parameter is swept twice: {names}", "give each --set once")
    return [dict(zip(names, combo)) for combo in itertools.product(*(a.values for a in axes))]


def apply_point(doc: Mapping[str, Any], point: Mapping[str, float]) -> tuple[dict, dict[str, int]]:
    """(parameter document with the point's values, firmware parameter changes).

    A name must already be a number in the document (or a firmware parameter): a sweep
    changes values, it does not add keys."""
    from maxloop.firmware.firmware import FirmwareParams

    out = copy.deepcopy(dict(doc))
    firmware: dict[str, int] = {}
    fw_names = [f.name for f in dataclasses.fields(FirmwareParams)]
    for name, value in point.items():
        if name in FLOOR_MODIFIERS:
            lo, hi, integer = FLOOR_MODIFIERS[name]
            if integer and not float(value).is_integer():
                raise UserError(f"--set {name}={value:g}: a seed is a whole number", "give integer values")
            if not lo <= value <= hi:
                raise UserError(f"--set {name}={value:g}: out of range", f"give {name} within {lo:g}..{hi:g}")
            continue
        if name.startswith(FLOOR_PREFIX):
            if name not in FLOOR_AXES:
                raise UserError(f"--set {name}: no such floor",
                                f"choose one of {', '.join(FLOOR_AXES)} (modified by "
                                f"{' and '.join(FLOOR_MODIFIERS)})")
            _, lo, hi = FLOOR_AXES[name]
            if not lo <= value <= hi:
                raise UserError(f"--set {name}={value:g}: not a floor a walker could meet",
                                f"give {name} within {lo:g}..{hi:g}")
            continue
        if name.startswith(FIRMWARE_PREFIX):
            key = name[len(FIRMWARE_PREFIX):]
            if key not in fw_names:
                raise UserError(f"--set {name}: the firmware has no parameter {key!r}",
                                f"choose one of {', '.join(FIRMWARE_PREFIX + n for n in fw_names)}")
            if not float(value).is_integer():
                raise UserError(f"--set {name}={value:g}: firmware parameters are whole "
                                "milliseconds or counts", "give integer values")
            firmware[key] = int(value)
            continue
        *path, key = name.split(".")
        table: Any = out
        for part in path:
            table = table.get(part) if isinstance(table, dict) else None
        section = ".".join(path)
        if not isinstance(table, dict):
            raise UserError(f"--set {name}: the parameter file has no section [{section}]",
                            "name a section of sim/config/max.toml (docs/plant.md, docs/sim.md)")
        old = table.get(key)
        if isinstance(old, bool) or not isinstance(old, (int, float)):
            known = sorted(k for k, v in table.items()
                           if isinstance(v, (int, float)) and not isinstance(v, bool))
            raise UserError(f"--set {name}: [{section}] has no number {key!r}",
                            f"numbers in [{section}]: {', '.join(known) or 'none'}")
        if isinstance(old, int) and not float(value).is_integer():
            raise UserError(f"--set {name}={value:g}: [{section}] {key} is an integer",
                            "give integer values")
        table[key] = int(value) if isinstance(old, int) else float(value)
    return out, firmware


def floor_of(point: Mapping[str, float], floor: Floor, seed: int) -> Floor:
    """The point's floor: `floor` unless the point sweeps one of FLOOR_AXES."""
    floor_seed = int(point.get("floor.seed", seed))
    start_x_m = float(point.get("floor.start_m", FLOOR_START_X_M))
    for name, value in point.items():
        if name in FLOOR_AXES:
            return FLOOR_AXES[name][0](value, floor_seed, start_x_m)
    return floor


def check_points(doc: Mapping[str, Any], points: Sequence[Mapping[str, float]],
                 source: str, firmware_lib: str | None = None) -> None:
    """Refuse the sweep before any walk if one of its points is not a valid parameter set."""
    from maxloop.firmware.firmware import Firmware, ParameterRefused
    from maxloop.sim.loop.config import loop_config_from_dict
    from maxloop.sim.plant.params import params_from_mapping

    floors = [name for name in (points[0] if points else ()) if name in FLOOR_AXES]
    if len(floors) > 1:
        raise UserError("a sweep can vary one floor at a time",
                        f"give one of {', '.join(FLOOR_AXES)} (and {' or '.join(FLOOR_MODIFIERS)})")
    modifiers = [name for name in (points[0] if points else ()) if name in FLOOR_MODIFIERS]
    if modifiers and not floors:
        raise UserError(f"--set {modifiers[0]} modifies a swept floor, and none is swept",
                        "add --set floor.random_m=... (or floor.step_m, floor.slope_rad)")
    fw = None
    try:
        for point in points:
            changed, firmware = apply_point(doc, point)
            where = f"{source} with " + ", ".join(f"{k}={v:g}" for k, v in point.items())
            params_from_mapping(changed, where)
            loop_config_from_dict(changed, where)
            if firmware:
                fw = fw or Firmware(library=firmware_lib)
                try:
                    fw.set_params(**firmware)
                except ParameterRefused as err:     # names the field and its range
                    raise UserError(f"{where}: the firmware refuses it: {err.cause}",
                                    err.fix) from None
    finally:
        if fw is not None:      # before the workers start: each loads its own library
            fw.close()


@dataclass(frozen=True)
class WalkSpec:
    """Everything one worker needs for one point (picklable)."""

    doc: Mapping[str, Any]
    source: str
    point: Mapping[str, float]
    seconds: float
    seed: int
    launch: str
    floor: Floor
    firmware_lib: str | None = None       # another host library (None: the package's own)
    faults: tuple = ()                    # FaultSpec of sim/loop/faults.py, the point's values applied
    target: str = "host"                  # the firmware build: "host" or "pic" (binding/pic.py)
    max_steps: int | None = None          # stop after this many complete steps (None: `seconds` only)


def cosim_at(doc: Mapping[str, Any], source: str, point: Mapping[str, float],
             firmware_lib: str | None = None, **cosim_kw: Any):
    """The closed loop (sim.loop.cosim.Cosim) of the document with the point's values applied,
    running `firmware_lib` if given."""
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.loop.config import loop_config_from_dict
    from maxloop.sim.plant.params import params_from_mapping

    changed, firmware = apply_point(doc, point)
    if firmware_lib is not None:
        from maxloop.firmware.firmware import Firmware
        cosim_kw["firmware"] = Firmware(library=firmware_lib)
    return Cosim(params_from_mapping(changed, source), loop_config_from_dict(changed, source),
                 firmware_params=firmware or None, **cosim_kw)


def walk_point(spec: WalkSpec) -> dict[str, Any]:
    """One walk: the point's values, then the figures of FIGURES (None where undefined)."""
    from maxloop.sim.plant.energy import GasObserver
    from maxloop.sim.loop.report import build_summary, lookup

    from maxloop.firmware.pic import firmware_for

    cosim = cosim_at(spec.doc, spec.source, without_faults(spec.point), seed=spec.seed,
                     launch=spec.launch, floor=spec.floor, observers=[GasObserver()],
                     faults=spec.faults, firmware=firmware_for(spec.target, spec.firmware_lib))
    summary = build_summary(cosim.run(max_time_s=spec.seconds, max_steps=spec.max_steps))  # gait + gas
    row: dict[str, Any] = dict(spec.point)
    for key in FIGURES:
        row[key] = lookup(summary, key)
    first = (summary.get("faults") or [None])[0]          # the first fault's detection
    row["fault_detected"] = first["detected"] if first else None
    row["fault_time_to_detect_s"] = first["time_to_detect_s"] if first else None
    return row


def without_faults(point: Mapping[str, float]) -> dict[str, float]:
    return {k: v for k, v in point.items() if not k.startswith(FAULT_PREFIX)}


def faults_at(faults: Sequence[Any], point: Mapping[str, float]) -> tuple:
    """The injected faults with the point's `fault.KIND.KEY` values applied; a kind swept but
    not injected joins with its defaults (a UserError if it needs a name, e.g. foot=)."""
    from maxloop.sim.loop.faults import parse_fault, with_value

    out = list(faults)
    for name, value in point.items():
        if not name.startswith(FAULT_PREFIX):
            continue
        kind, _, key = name[len(FAULT_PREFIX):].partition(".")
        if not key:
            raise UserError(f"--set {name}: a fault axis is fault.KIND.KEY", "e.g. --set fault.push.j=0:4:5")
        where = [i for i, f in enumerate(out) if f.kind == kind]
        if not where:
            out.append(parse_fault(kind))
            where = [len(out) - 1]
        for i in where:
            out[i] = with_value(out[i], key, value)
    return tuple(out)


@dataclass(frozen=True)
class SweepResult:
    axes: tuple[Axis, ...]
    rows: tuple[dict[str, Any], ...]      # one per point walked, in grid order
    settings: Mapping[str, Any]           # params source, seconds, seed, launch, floor
    points: int                           # points in the grid
    complete: bool                        # False: interrupted, `rows` is the walked prefix


class Sweep:
    """A grid of walks, every point checked when it is made (a bad value is refused before
    anything walks or is written); `run()` walks them."""

    def __init__(self, doc: Mapping[str, Any], source: str, axes: Sequence[Axis], *,
                 seconds: float, seed: int = 0, launch: str = "push",
                 floor: Floor | None = None, firmware_lib: str | None = None,
                 faults: Sequence[Any] = (), target: str = "host", max_steps: int | None = None) -> None:
        points = grid(axes)
        check_points(doc, [without_faults(p) for p in points], source, firmware_lib)
        point_faults = [faults_at(faults, p) for p in points]     # a bad fault value fails here
        floor = floor if floor is not None else Floor.level()
        swept = [a.name for a in axes if a.name in FLOOR_AXES]
        if swept and floor.name != "level":
            raise UserError(f"a floor is both given ({floor.name}) and swept",
                            "leave --floor at level when you --set floor.*")
        self.axes = tuple(axes)
        self.specs = [WalkSpec(doc, source, p, seconds, seed, launch, floor_of(p, floor, seed),
                               firmware_lib, f, target, max_steps) for p, f in zip(points, point_faults)]
        self.settings = {"params": source, "seconds": seconds, "steps": max_steps, "seed": seed, "launch": launch,
                         "faults": [f.text for f in faults], "target": target,
                         "floor": _swept_floor_name(swept[0], axes) if swept else floor.name}

    def run(self, jobs: int | None = None,
            progress: Callable[[int, int], None] | None = None, *,
            scheduler: str | None = None, identity: Identity | None = None) -> SweepResult:
        """Walk every point (sim/studies/executor.py). Ctrl-C stops the sweep: the result then holds
        the points walked so far."""
        rows: list[dict[str, Any]] = []
        try:
            for row in map_walks(walk_point, self.specs, jobs, progress, scheduler=scheduler,
                                 identity=identity):
                rows.append(row)
        except KeyboardInterrupt:
            pass
        return SweepResult(self.axes, tuple(rows), self.settings, len(self.specs),
                           complete=len(rows) == len(self.specs))


def _swept_floor_name(name: str, axes: Sequence[Axis]) -> str:
    starts = [a.values for a in axes if a.name == "floor.start_m"]
    where = ("x = " + ", ".join(f"{v:g}" for v in starts[0]) if starts else f"x = {FLOOR_START_X_M:g}")
    seeds = [a.values for a in axes if a.name == "floor.seed"]
    return f"swept: {name} from {where} m" + (" (floor.seed swept)" if seeds else "")


def run_sweep(doc: Mapping[str, Any], source: str, axes: Sequence[Axis], *, jobs: int | None = None,
              progress: Callable[[int, int], None] | None = None, **settings: Any) -> SweepResult:
    """Sweep(doc, source, axes, **settings).run(jobs, progress)."""
    return Sweep(doc, source, axes, **settings).run(jobs, progress)


def write_sweep(out_dir: Path, result: SweepResult) -> list[Path]:
    """sweep.csv (one row per point) and sweep.json (settings, axes, rows); docs/sweep.md."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "sweep.csv"
    columns = [a.name for a in result.axes] + list(FIGURES)
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in result.rows:
            writer.writerow({k: ("" if row[k] is None else row[k]) for k in columns})
    json_path = out_dir / "sweep.json"
    json_path.write_text(json.dumps({
        "settings": dict(result.settings),
        "points": result.points,
        "complete": result.complete,
        "axes": [{"name": a.name, "values": list(a.values)} for a in result.axes],
        "rows": list(result.rows),
    }, indent=2) + "\n")
    return [csv_path, json_path]
