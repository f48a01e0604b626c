"""The run's report: summary.json from mergeable sections, the gait table, the run directory.

summary.json is one flat-ish dict built from sections, each a dict of documented keys
(docs/sim.md): the gait section (`GaitResult.summary()`), the run section (seed, launch,
speed...), and one section per observer that has `summary(result)` (gas accounting, the
telemetry pty...). A later section may add keys, never silently replace one.
"""
from __future__ import annotations

import csv
import json
import math
import io
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from rich.table import Table

from maxloop.sim.loop.cosim import RunResult
from maxloop.sim.plant.params import MaxParams, calibrated_figures
from maxloop.sim.loop.trace import TRUTH_DIR_NAME, DiskColumns, save_truth, write_atomic


def merge_sections(sections: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Merge summary sections; a key given twice with different values is a bug, not a merge."""
    out: dict[str, Any] = {}
    for section in sections:
        for key, value in section.items():
            if key in out and out[key] != value:
                raise ValueError(f"summary key {key!r} given twice ({out[key]!r}, {value!r})")
            out[key] = value
    return out


def run_section(result: RunResult) -> dict[str, Any]:
    fw = result.meta["firmware_end"]
    return {
        "seed": result.meta["seed"],
        "launch": result.meta["launch"],
        "floor": result.meta["floor"],
        "simulated_s": round(result.sim_s, 6),
        "wall_s": round(result.wall_s, 3),
        "x_real_time": round(result.speed_x_real_time, 2),
        "x_real_time_cpu": round(result.speed_x_real_time_cpu, 2),
        "firmware": {"state": fw["state"], "fault": fw["fault"], "step_count": fw["step_count"],
                     "encoder_errors": fw["encoder_errors"]},
    }


def build_summary(result: RunResult, extra: Iterable[Mapping[str, Any]] = ()) -> dict[str, Any]:
    sections: list[Mapping[str, Any]] = [result.gait.summary(), run_section(result)]
    if "faults" in result.meta:                 # what was injected and what the firmware did
        sections.append({"faults": result.meta["faults"]})
    for obs in result.observers:
        if hasattr(obs, "summary"):
            sections.append(obs.summary(result))
    sections.extend(extra)
    return merge_sections(sections)


# (label, summary key path, reference (section, field) in MaxParams, unit, digits)
GAIT_ROWS: tuple[tuple[str, str, tuple[str, str] | None, str, int], ...] = (
    ("steps walked", "steps", None, "", 0),
    ("step length", "step_length_m", ("gait", "step_length_m"), "m", 3),
    ("step frequency", "step_frequency_hz", ("gait", "step_frequency_hz"), "Hz", 2),
    ("speed", "speed_m_s", ("gait", "speed_m_s"), "m/s", 3),
    ("min swing-foot clearance", "min_clearance_m", ("gait", "nominal_clearance_m"), "m", 4),
    ("body pitch, largest |angle|", "body_pitch_max_rad", ("gait", "body_pitch_max_rad"), "rad", 3),
    ("interleg at heel strike", "interleg_at_heelstrike_rad", ("gait", "interleg_at_heelstrike_rad"), "rad", 3),
    ("end state: interleg", "end_state.interleg_rad", ("end_state_sim", "interleg_rad"), "rad", 3),
    ("end state: interleg rate", "end_state.interleg_rate_rad_s", ("end_state_sim", "interleg_rate_rad_s"), "rad/s", 3),
    ("end state: body rate", "end_state.body_rate_rad_s", ("end_state_sim", "body_rate_rad_s"), "rad/s", 3),
    ("swing start -> knee extended", "knee_extension_s", ("gait", "knee_extended_after_swing_start_s"), "s", 3),
    ("largest bisection error", "bisection_error_max_rad", None, "rad", 4),
)

# The tolerance on each reference figure of the steady gait (issue 4; the closed-loop
# tests state the same numbers): summary key -> (reference (section, field), +- tolerance).
GAIT_TOLERANCES: dict[str, tuple[tuple[str, str], float]] = {
    "step_length_m": (("gait", "step_length_m"), 0.035),
    "step_frequency_hz": (("gait", "step_frequency_hz"), 0.12),
    "speed_m_s": (("gait", "speed_m_s"), 0.05),
    "interleg_at_heelstrike_rad": (("gait", "interleg_at_heelstrike_rad"), 0.05),
    "end_state.body_rate_rad_s": (("end_state_sim", "body_rate_rad_s"), 0.25),
    "knee_extension_s": (("gait", "knee_extended_after_swing_start_s"), 0.15),
}


def reference_of(params: MaxParams, key: str) -> tuple[float, float] | None:
    """(reference value, the issue's tolerance) of a summary key of GAIT_TOLERANCES, else None."""
    if key not in GAIT_TOLERANCES:
        return None
    (section, name), tolerance = GAIT_TOLERANCES[key]
    return getattr(getattr(params, section), name), tolerance


def lookup(summary: Mapping[str, Any], dotted: str) -> Any:
    value: Any = summary
    for part in dotted.split("."):
        value = value.get(part) if isinstance(value, Mapping) else None
    return value


def _fmt(value: Any, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}f}"


def gait_table(summary: Mapping[str, Any], params: MaxParams,
               extra_rows: Iterable[tuple[str, Any, Any, str, int]] = ()) -> Table:
    """The gait figures beside the study's; `extra_rows` (label, value, reference, unit,
    digits) let other sections (gas) add their lines."""
    steady = summary.get("steady_steps", 0)
    table = Table(title=f"gait (steady: {steady} steps after the first "
                        f"{summary.get('steps', 0) - steady})")
    table.add_column("figure")
    table.add_column("simulated", justify="right")
    table.add_column("reference", justify="right")
    table.add_column("unit")
    table.add_column("tolerance", justify="right")
    for label, key, ref, unit, digits in GAIT_ROWS:
        ref_value = getattr(getattr(params, ref[0]), ref[1]) if ref else None
        value = lookup(summary, key)
        table.add_row(label, _fmt(value, digits), _fmt(ref_value, digits), unit,
                      _within(params, key, value, digits))
    for label, value, ref_value, unit, digits in extra_rows:
        table.add_row(label, _fmt(value, digits), _fmt(ref_value, digits), unit, "")
    fell = summary.get("fell")
    table.add_row("fell", "[red]yes: " + str(summary.get("fall_kind")) + f" at {summary.get('fall_time_s'):.2f} s[/red]"
                  if fell else "no", "no", "", "")
    return table


def _within(params: MaxParams, key: str, value: Any, digits: int) -> str:
    """'+-tol ok' or '+-tol MISS' for a figure with a tolerance (GAIT_TOLERANCES), else ''."""
    reference = reference_of(params, key)
    if reference is None or not isinstance(value, (int, float)) or math.isnan(value):
        return ""
    ref_value, tolerance = reference
    inside = abs(value - ref_value) <= tolerance
    return f"+-{tolerance:.{digits}f} " + ("[green]ok[/green]" if inside else "[red]MISS[/red]")


def calibrated_lines(params: MaxParams) -> list[str]:
    """One line per calibrated figure of the parameter file (its [calibrated] section)."""
    return [f"  {name} = {value:g}: {why}" for name, (value, why) in calibrated_figures(params).items()]


def write_run(out_dir: Path, result: RunResult, summary: Mapping[str, Any],
              params: MaxParams, plots: bool = True) -> list[Path]:
    """Write the run directory; returns the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    p = out_dir / "summary.json"
    write_atomic(p, json.dumps(summary, indent=2, default=_json_default) + "\n")
    written.append(p)
    p = out_dir / "run.json"
    write_atomic(p, json.dumps({**result.meta, "complete": True}, indent=2, default=_json_default) + "\n")
    written.append(p)
    p = out_dir / "telemetry.bin"
    write_atomic(p, result.uart)
    written.append(p)
    p = out_dir / TRUTH_DIR_NAME
    # streamed into the run directory as the walk went: nothing left to write
    if not (isinstance(result.truth, DiskColumns) and result.truth.directory == p):
        save_truth(p, result.truth)
    written.append(p)
    p = out_dir / "steps.csv"
    rows = result.gait.steps_as_dicts()
    buf = io.StringIO(newline="")
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    write_atomic(p, buf.getvalue())
    written.append(p)
    if plots:
        from maxloop.sim.loop.plots import plot_stick_strip, plot_traces
        written.append(_renamed(plot_traces, out_dir / "traces.png", result, params))
        written.append(_renamed(plot_stick_strip, out_dir / "stick.png", result, params))
    return written


def _renamed(plot: Any, path: Path, *args: Any) -> Path:
    """A plot drawn under a temporary name and renamed into place (never half a PNG)."""
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        plot(tmp, *args)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _json_default(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, (set, tuple)):
        return list(value)
    raise TypeError(f"not JSON serialisable: {value!r}")
