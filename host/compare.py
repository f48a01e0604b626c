"""Compare two runs of `maxloop sim`: figures against the gait tolerances, steps, valve events.

`compare_runs(a, b)` reads two run directories (summary.json, run.json, steps.csv,
truth/) and returns a `Comparison` (docs/compare.md):

- figures: every gait figure of summary.json side by side, B - A, and for the figures with a
  reference tolerance (sim.loop.report.GAIT_TOLERANCES: step length +-0.035 m, frequency
  +-0.12 Hz, speed +-0.05 m/s, interleg angle +-0.05 rad, body rate +-0.25 rad/s, knee
  extension +-0.15 s) whether |B - A| is within it; a fall in one run and not the other, or a
  figure defined in one and not the other, is outside;
- steps: steps.csv row k of A against row k of B, per column the largest and mean difference,
  and the first step whose difference exceeds the tolerance of that column;
- valve events: each valve's on and off switchings (the truth's `valves`), the k-th of A paired
  with the k-th of B, with the count of each and the largest time shift;
- what differs in how the runs were made: firmware parameters and library, seed, floor, launch.

The comparison passes when every toleranced figure is within its tolerance and both runs fell
or neither did; `maxloop compare` then exits 0, else 1.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from maxloop.core.errors import UserError
from maxloop.sim.loop.report import GAIT_ROWS, GAIT_TOLERANCES, lookup
from maxloop.sim.loop.trace import find_truth, load_truth

VALVES = ("FRONT", "BACK", "LATCH_OUTER", "LATCH_INNER")   # valve byte bits 0..3
# summary figures compared besides GAIT_ROWS (the gas bill, docs/gas.md)
EXTRA_FIGURES = ("co2_per_step_mg", "exergy_per_step_j", "muscle_work_per_step_j",
                 "cost_of_transport", "canister_life_min", "scuffs", "duration_s")
# steps.csv column -> the summary key whose tolerance it shares
STEP_TOLERANCE_OF = {"length_m": "step_length_m", "speed_m_s": "speed_m_s",
                     "end_interleg_rad": "interleg_at_heelstrike_rad",
                     "end_body_rate_rad_s": "end_state.body_rate_rad_s",
                     "knee_extension_s": "knee_extension_s"}
RUN_SETTINGS = ("seed", "launch", "floor", "spread", "physics_step_s", "firmware_version", "valve_mask",
                "params_source")


@dataclass
class Run:
    path: Path
    summary: dict
    meta: dict
    steps: list[dict]
    truth: dict | None


def load_run(path: Path) -> Run:
    path = Path(path)
    fix = "give two run directories of maxloop sim (runs/<time>/)"
    if not path.is_dir():
        raise UserError(f"{path} is not a directory", fix)
    try:
        summary = json.loads((path / "summary.json").read_text())
        meta = json.loads((path / "run.json").read_text())
    except FileNotFoundError as err:
        raise UserError(f"{path} is not a run directory: no {Path(err.filename).name}", fix) from None
    except (OSError, ValueError) as err:
        raise UserError(f"cannot read the run {path}: {err}", fix) from None
    steps: list[dict] = []
    if (path / "steps.csv").is_file():
        try:
            with (path / "steps.csv").open(newline="", encoding="utf-8") as fh:
                steps = [row for row in csv.DictReader(fh) if isinstance(row, dict)]
        except (UnicodeDecodeError, csv.Error) as err:
            raise UserError(f"cannot read {path / 'steps.csv'}: {err}", fix) from None
    truth = load_truth(path) if find_truth(path) is not None else None
    return Run(path, summary, meta, steps, truth)


def _num(value: Any) -> float | None:
    if value is None or isinstance(value, bool):
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(v) else v


@dataclass(frozen=True)
class FigureDiff:
    key: str
    label: str
    a: Any
    b: Any
    diff: float | None
    tolerance: float | None
    within: bool | None           # None: no tolerance for this figure


def figure_diffs(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[FigureDiff]:
    rows = [(key, label) for label, key, _, _, _ in GAIT_ROWS] + [(k, k) for k in EXTRA_FIGURES]
    out = [FigureDiff("fell", "fell", a.get("fell"), b.get("fell"), None, None,
                      bool(a.get("fell")) == bool(b.get("fell")))]
    for key, label in rows:
        va, vb = lookup(a, key), lookup(b, key)
        na, nb = _num(va), _num(vb)
        diff = nb - na if na is not None and nb is not None else None
        tol = GAIT_TOLERANCES[key][1] if key in GAIT_TOLERANCES else None
        within = None
        if tol is not None:
            if na is None and nb is None:
                within = True              # undefined in both (e.g. neither has steady steps)
            else:
                within = diff is not None and abs(diff) <= tol
        out.append(FigureDiff(key, label, va, vb, diff, tol, within))
    return out


def step_diffs(a: list[dict], b: list[dict]) -> dict[str, Any]:
    """Row k of A against row k of B, per numeric column of steps.csv."""
    n = min(len(a), len(b))
    out: dict[str, Any] = {"steps_a": len(a), "steps_b": len(b), "paired": n, "columns": {}}
    if n == 0:
        return out
    swing_differs = [k for k in range(n) if a[k].get("swing_foot") != b[k].get("swing_foot")]
    out["swing_foot_differs_at"] = swing_differs[:10]
    for col in a[0]:
        if col == "swing_foot":
            continue
        va = np.array([_num(r.get(col)) if _num(r.get(col)) is not None else np.nan for r in a[:n]])
        vb = np.array([_num(r.get(col)) if _num(r.get(col)) is not None else np.nan for r in b[:n]])
        d = vb - va
        finite = np.isfinite(d)
        entry: dict[str, Any] = {
            "max_abs_diff": float(np.max(np.abs(d[finite]))) if finite.any() else None,
            "mean_diff": float(np.mean(d[finite])) if finite.any() else None,
        }
        tol_key = STEP_TOLERANCE_OF.get(col)
        if tol_key is not None:
            tol = GAIT_TOLERANCES[tol_key][1]
            beyond = np.flatnonzero(finite & (np.abs(d) > tol))
            entry["tolerance"] = tol
            entry["first_step_beyond"] = int(beyond[0]) if len(beyond) else None
        out["columns"][col] = entry
    return out


def valve_events(truth: Mapping[str, np.ndarray] | None) -> dict[str, dict[str, np.ndarray]]:
    """valve name -> {"on": times, "off": times} of its switchings (the truth's `valves`)."""
    if truth is None or "valves" not in truth:
        return {}
    t, v = truth["t_s"], truth["valves"].astype(int)
    out = {}
    for bit, name in enumerate(VALVES):
        level = (v >> bit) & 1
        edges = np.diff(level)
        out[name] = {"on": t[1:][edges == 1], "off": t[1:][edges == -1]}
    return out


def valve_diffs(a: Mapping[str, np.ndarray] | None, b: Mapping[str, np.ndarray] | None) -> list[dict]:
    ea, eb = valve_events(a), valve_events(b)
    rows = []
    for name in VALVES:
        for edge in ("on", "off"):
            ta = ea.get(name, {}).get(edge, np.array([]))
            tb = eb.get(name, {}).get(edge, np.array([]))
            n = min(len(ta), len(tb))
            shift = tb[:n] - ta[:n]
            rows.append({"valve": name, "edge": edge, "events_a": int(len(ta)), "events_b": int(len(tb)),
                         "paired": int(n),
                         "max_abs_shift_s": float(np.max(np.abs(shift))) if n else None,
                         "mean_shift_s": float(np.mean(shift)) if n else None,
                         "first_a_s": float(ta[0]) if len(ta) else None,
                         "first_b_s": float(tb[0]) if len(tb) else None})
    return rows


def setting_diffs(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, tuple[Any, Any]]:
    """How the runs were made, where they differ: run settings, firmware parameters, library."""
    out: dict[str, tuple[Any, Any]] = {}
    for key in RUN_SETTINGS:
        if a.get(key) != b.get(key):
            out[key] = (a.get(key), b.get(key))
    pa, pb = a.get("firmware_params") or {}, b.get("firmware_params") or {}
    for key in sorted(set(pa) | set(pb)):
        if pa.get(key) != pb.get(key):
            out[f"firmware_params.{key}"] = (pa.get(key), pb.get(key))
    fa = (a.get("provenance") or {}).get("firmware") or {}
    fb = (b.get("provenance") or {}).get("firmware") or {}
    for key in ("library_sha256", "commit", "rev"):
        if fa.get(key) != fb.get(key):
            out[f"firmware.{key}"] = (fa.get(key), fb.get(key))
    return out


@dataclass
class Comparison:
    a: Path
    b: Path
    figures: list[FigureDiff]
    steps: dict[str, Any]
    valves: list[dict]
    settings: dict[str, tuple[Any, Any]] = field(default_factory=dict)

    @property
    def outside(self) -> list[FigureDiff]:
        return [f for f in self.figures if f.within is False]

    @property
    def passed(self) -> bool:
        return not self.outside

    def as_dict(self) -> dict[str, Any]:
        return {
            "a": str(self.a), "b": str(self.b), "passed": self.passed,
            "outside_tolerance": [f.key for f in self.outside],
            "figures": [{"key": f.key, "a": f.a, "b": f.b, "diff": f.diff, "tolerance": f.tolerance,
                         "within": f.within} for f in self.figures],
            "steps": self.steps, "valve_events": self.valves,
            "settings_differ": {k: {"a": va, "b": vb} for k, (va, vb) in self.settings.items()},
        }


def compare_runs(a_dir: Path, b_dir: Path) -> Comparison:
    a, b = load_run(a_dir), load_run(b_dir)
    return Comparison(a.path, b.path, figure_diffs(a.summary, b.summary), step_diffs(a.steps, b.steps),
                      valve_diffs(a.truth, b.truth), setting_diffs(a.meta, b.meta))
