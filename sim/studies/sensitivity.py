"""Sensitivity (the study's Section VII-C): per value of a parameter, the gait and the survival of
disturbances, counted over seeds and phases.

For every point (a value of each `--set` axis, sim/studies/sweep.py's grid and its checks):

1. the **level gait**: one walk of `seconds` from the push launch without the robot's spread,
   the deterministic cycle the disturbed walks start on; its figures (speed, step frequency,
   clearance, end states), its energy account (the impact and damping losses per step,
   sim/plant/dissipation.py) and its fixed point on the end-state section
   (sim/studies/basin.py) and cycle (sim/studies/survival.py);
2. the **disturbed walks** of sim/studies/survival.py from that cycle: each disturbance size at
   `phases` gait phases x `seeds` seeds, with the robot's spread of the document (as `maxloop
   survival`); a walk survives when it takes `steps_after` steps after the disturbance.

A point whose walker does not walk from its push launch, or not on from its fixed point, has
no cycle: its row says why and it counts no survivals (none walked, none survived).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from maxloop.core.errors import UserError
from maxloop.sim.studies.survival import DISTURBANCES, Cycle, SurvivalSpec, curves, key_of

# One size per disturbance unless --sizes: a step down and up and a rough floor the default
# walker survives at every phase and seed, so that a change's effect shows in both directions.
DEFAULT_SIZES: dict[str, tuple[float, ...]] = {"step_down": (0.004,), "step_up": (0.002,),
                                               "random": (0.0015,)}
# each disturbance's one size without --sizes: the default three's, and a push's when asked for
SIZES_OF: dict[str, tuple[float, ...]] = {**DEFAULT_SIZES, "push": (0.5,)}
LEVEL_FIGURES = ("steps", "fell", "fall_kind", "fall_time_s", "step_length_m", "step_frequency_hz",
                 "speed_m_s", "min_clearance_m", "body_pitch_max_rad", "interleg_at_heelstrike_rad",
                 "end_state.interleg_rate_rad_s", "end_state.body_rate_rad_s", "knee_extension_s",
                 "specific_resistance")
LOSSES = ("muscle_work_per_step_j", "heel_strike_loss_per_step_j", "knee_stop_loss_per_step_j",
          "knee_friction_loss_per_step_j", "chain_damping_loss_per_step_j")
MAX_POINTS = 50


def check_axes(doc: Mapping[str, Any], source: str, axes: Sequence[Any]) -> list[dict[str, float]]:
    """The grid's points, each checked as a parameter set (a bad value is refused before any walk).
    Floors, faults and firmware parameters are not parameters of the robot's mechanics here."""
    from maxloop.sim.studies.sweep import FAULT_PREFIX, FIRMWARE_PREFIX, FLOOR_PREFIX, check_points, grid

    for a in axes:
        if a.name.startswith((FLOOR_PREFIX, FAULT_PREFIX, FIRMWARE_PREFIX)):
            raise UserError(f"--set {a.name}: sensitivity varies the parameter file's numbers; the "
                            "floors are its disturbances", "sweep floors, faults and firmware "
                            "parameters with maxloop sweep; give --sizes for the disturbances")
    points = grid(axes)
    if not points or len(points) > MAX_POINTS:
        raise UserError(f"{len(points)} points: sensitivity takes 1..{MAX_POINTS}",
                        "give fewer values (each point is a few dozen walks)")
    check_points(doc, points, source)
    return points


@dataclass(frozen=True)
class LevelSpec:
    doc: Mapping[str, Any]          # the parameter document, the point applied
    source: str
    seconds: float
    firmware_lib: str | None = None


def level_gait(spec: LevelSpec) -> dict[str, Any]:
    """The point's deterministic level walk: its figures, losses, fixed point and cycle (or why not)."""
    from maxloop.sim.loop.report import build_summary, lookup
    from maxloop.sim.loop.spread import without_spread
    from maxloop.sim.plant.dissipation import DissipationObserver
    from maxloop.sim.plant.energy import GasObserver
    from maxloop.sim.plant.gas import gas_params_of
    from maxloop.sim.plant.params import params_from_mapping
    from maxloop.sim.plant.resistance import resistance_section
    from maxloop.sim.studies.basin import fixed_point_of
    from maxloop.sim.studies.survival import cycle_of
    from maxloop.sim.studies.sweep import cosim_at

    doc = without_spread(spec.doc)
    result = cosim_at(doc, spec.source, {}, firmware_lib=spec.firmware_lib, seed=0, launch="push",
                      observers=[GasObserver(), DissipationObserver()]).run(max_time_s=spec.seconds)
    summary = build_summary(result)
    params = params_from_mapping(doc, spec.source)
    summary.update(resistance_section(summary, gas_params_of(params), params.gait.specific_resistance))
    out: dict[str, Any] = {k: lookup(summary, k) for k in LEVEL_FIGURES}
    per_step = (summary.get("dissipation") or {}).get("per_step") or {}
    out.update({k: per_step.get(k) for k in LOSSES})
    out["cycle"] = None
    out["why_no_cycle"] = None
    try:
        fixed = fixed_point_of(result, spec.source, spec.seconds)
        cycle = cycle_of(doc, spec.source, fixed, firmware_lib=spec.firmware_lib)
    except UserError as err:
        out["why_no_cycle"] = err.cause
        return out
    out["cycle"] = {"fixed_point": fixed.as_dict(), "first_strike_x_m": cycle.first_strike_x_m,
                    "step_length_m": cycle.step_length_m, "step_s": cycle.step_s}
    return out


def cycle_from(level: Mapping[str, Any]) -> Cycle | None:
    from maxloop.sim.studies.endstate import EndState

    c = level.get("cycle")
    if not c:
        return None
    f = c["fixed_point"]
    fixed = EndState(f["interleg_rad"], f["body_rate_rad_s"], f["stance_rate_rad_s"], f["p_front_mpa"],
                     f["p_back_mpa"])
    return Cycle(fixed, c["first_strike_x_m"], c["step_length_m"], c["step_s"])


def point_key(index: int, key: str) -> str:
    return f"{index}|{key}"


def disturbed_specs(doc: Mapping[str, Any], source: str, points: Sequence[Mapping[str, float]],
                    levels: Sequence[Mapping[str, Any]], sizes: Mapping[str, Sequence[float]],
                    phases: int, seeds: Sequence[int], steps_after: int,
                    firmware_lib: str | None = None) -> list[tuple[str, SurvivalSpec]]:
    """Every disturbed walk of every point that has a cycle, keyed by point and walk."""
    from maxloop.sim.studies.sweep import apply_point

    out = []
    for i, (point, level) in enumerate(zip(points, levels)):
        cycle = cycle_from(level)
        if cycle is None:
            continue
        changed, _ = apply_point(doc, point)
        for kind, values in sizes.items():
            for size in values:
                for n in range(phases):
                    for seed in seeds:
                        out.append((point_key(i, key_of(kind, size, n, seed)),
                                    SurvivalSpec(changed, source, cycle, kind, size, n / phases, seed,
                                                 steps_after, firmware_lib=firmware_lib)))
    return out


def table(points: Sequence[Mapping[str, float]], levels: Sequence[Mapping[str, Any]],
          results: Mapping[str, Mapping[str, Any]], sizes: Mapping[str, Sequence[float]],
          phases: int, seeds: Sequence[int], steps_after: int) -> list[dict[str, Any]]:
    """One entry per point: its values, its level gait, and per disturbance the survival curve
    (sim/studies/survival.py `curves`; a point without a cycle survives nothing), and how its
    disturbed walks fell (fall kind -> count)."""
    rows = []
    for i, (point, level) in enumerate(zip(points, levels)):
        mine = {k.split("|", 1)[1]: r for k, r in results.items() if k.startswith(f"{i}|")}
        if cycle_from(level) is None:
            none = {"survived": False}
            mine = {key_of(kind, size, n, s): none for kind, values in sizes.items() for size in values
                    for n in range(phases) for s in seeds}
        falls: dict[str, int] = {}
        for r in mine.values():
            if r.get("fall_kind"):
                falls[r["fall_kind"]] = falls.get(r["fall_kind"], 0) + 1
        rows.append({"point": dict(point), "level": {k: v for k, v in level.items() if k != "cycle"},
                     "cycle": level.get("cycle"), "falls": dict(sorted(falls.items())),
                     "curves": curves(mine, sizes, phases, seeds, steps_after)})
    return rows


def csv_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """sensitivity.csv: the point's values, the level figures and losses, then per disturbance
    and size `KIND@SIZE_survived` of `KIND@SIZE_walks`, and `KIND_largest_survived` (SI units), and
    `falls` (how the disturbed walks fell, "N KIND; ...")."""
    out = []
    for r in rows:
        row: dict[str, Any] = dict(r["point"])
        row.update({k: v for k, v in r["level"].items()})
        for c in r["curves"]:
            for p in c["points"]:
                row[f"{c['kind']}@{p['size']:g}_survived"] = p["survived"]
                row[f"{c['kind']}@{p['size']:g}_walks"] = p["walks"]
            row[f"{c['kind']}_largest_survived"] = c["largest_survived_at_every_phase"]
        row["falls"] = "; ".join(f"{n} {kind}" for kind, n in r["falls"].items())
        out.append(row)
    return out


def size_label(kind: str, size: float) -> str:
    info = DISTURBANCES[kind]
    return f"{info['label']} {size * info['scale']:g} {info['unit']}"


def finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
