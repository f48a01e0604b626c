"""How much margin is left: the basin of attraction on the end-state section (Fig. 12).

The study draws the section of the basin of its stride map at the end of a step in the two
most sensitive end states, the interleg angle φ and the body's rate ψ̇, with the stance leg's
rate ξ̇ at the fixed point. This module maps that section for the closed loop (the firmware
in the loop, the plant, sensor noise) of the deterministic walker: the robot's spread
(sim/loop/spread.py) is off in every walk, since a basin is the stride map's and a start's
outcome is whether it comes back within RETURN_TOL of the fixed point; with the spread on the
settled walk itself scatters by about 0.25 of those scaled units (RMS), and near the basin's edge the
outcome would be the seed's as much as the start's. Start by start:

1. the **fixed point**: the mean section state (sim/studies/endstate.py) over the second half
   of a walk from the push launch;
2. every **start** on the section walks (`walk_from`) until its outcome is decided: back on
   the cycle (`walks`: two section crossings in a row within RETURN_TOL of the fixed point,
   deviations scaled by SCALE), a fall (classified by sim/loop/gait.py), stopped, or
   `max_strides` strides without either (`survives`);
3. the section is resolved by **refinement**: a coarse lattice of the grid first; every cell
   whose corners do not all share one outcome is halved along each side, round after round,
   until the cells are one grid spacing wide. A cell whose corners agree is taken to be all of
   that outcome (its inside is `inferred`, not walked): a thin island inside one coarse cell is
   missed, as in any cell method.

Outcomes (OUTCOMES): `walks`, `survives`, `falls_forward_scuff` (the foot scuffs, then the
walker falls forward: the study's upper boundary), `falls_forward` (forward without a
scuff), `falls_backward` (the hip ends behind the stance foot: the study's lower boundary),
`knee_collapse` (forward, the stance knee gave way), `stops` (no new stride in
STRIDE_MAX_S without falling). The direction is the hip against the stance foot at the fall.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from maxloop.core.errors import UserError
from maxloop.sim.loop.spread import without_spread
from maxloop.sim.plant.floor import Floor
from maxloop.sim.studies.endstate import SECTION_HEIGHT_M, EndState, section_crossings, walk_in_progress

OUTCOMES = ("walks", "survives", "falls_forward_scuff", "falls_forward", "falls_backward",
            "knee_collapse", "stops")
# Deviations from the fixed point in units of these (interleg rad, body rate rad/s, stance-leg
# rate rad/s): the study's tolerances on the end state (docs/stability.md).
SCALE = np.array([0.05, 0.25, 0.25])
RETURN_TOL = 0.5           # scaled distance from the fixed point that counts as back on the cycle
RETURN_CROSSINGS = 2       # ... on this many section crossings in a row
STRIDE_MAX_S = 3.0         # simulated time allowed for one stride before the walker counts as stopped


@dataclass(frozen=True)
class StartSpec:
    """One start on the section and everything a worker needs to walk it (picklable)."""

    doc: Mapping[str, Any]
    source: str
    start: EndState
    fixed: EndState
    max_strides: int = 10
    seed: int = 0
    floor: Floor | None = None
    faults: tuple = ()                 # injected into the walk from the start (sim/loop/faults.py)
    target: str = "host"               # the firmware build: "host" or "pic" (binding/pic.py)
    firmware_lib: str | None = None    # another host library (target host; None: the package's own)


def fall_outcome(truth: Mapping[str, np.ndarray], gait) -> str:
    """Which way the walker fell: by the hip against the stance foot when it fell (the
    gait's own class puts a scuff first, and a walker falling on its back scuffs too)."""
    i = min(int(np.searchsorted(truth["t_s"], gait.fall.t_s)), len(truth["t_s"]) - 1)
    stance = gait.heel_strikes[-1].foot if gait.heel_strikes else "inner"
    if truth["hip_x_m"][i] < truth[f"{stance}_foot_x_m"][i]:
        return "falls_backward"
    return {"foot_scuff": "falls_forward_scuff", "knee_collapse": "knee_collapse"}.get(
        gait.fall.kind, "falls_forward")


def scaled_distance(x: EndState, fixed: EndState) -> float:
    return float(np.linalg.norm((x.vector() - fixed.vector()) / SCALE))


def walk_from(spec: StartSpec) -> dict[str, Any]:
    """Walk from a start on the section until its outcome is decided (module text): the walk
    in progress (sim/studies/endstate.py walk_in_progress), the deterministic walker."""
    cpu0 = time.process_time()
    c = walk_in_progress(without_spread(spec.doc), spec.source, spec.start, seed=spec.seed,
                         floor=spec.floor, faults=spec.faults, target=spec.target,
                         firmware_lib=spec.firmware_lib if spec.target == "host" else None)
    outcome, strides, distances = None, 0, []
    result = None
    while outcome is None:
        result = c.run(max_time_s=STRIDE_MAX_S, max_steps=2 * (strides + 1))
        gait = result.gait
        if gait.fall is not None:
            outcome = fall_outcome(result.truth, gait)
            break
        crossings = section_crossings(result.truth, gait.heel_strikes[1:])
        if len(crossings) <= strides:       # no new stride in STRIDE_MAX_S
            outcome = "stops"
            break
        strides = len(crossings)
        distances = [scaled_distance(x, spec.fixed) for x in crossings]
        if len(distances) >= RETURN_CROSSINGS and max(distances[-RETURN_CROSSINGS:]) < RETURN_TOL:
            outcome = "walks"
        elif strides >= spec.max_strides:
            outcome = "survives"
    gait = result.gait
    first = gait.heel_strikes[0] if gait.heel_strikes else None
    tr = result.truth
    at_strike = None
    if first is not None and first.index > 0:
        j = first.index - 1
        at_strike = {"interleg_rad": float(tr["inner_leg_angle_rad"][j] - tr["outer_leg_angle_rad"][j]),
                     "body_rate_rad_s": float(tr["body_rate_rad_s"][j]),
                     "stance_rate_rad_s": float(tr["inner_leg_rate_rad_s"][j])}
    return {
        "outcome": outcome,
        "strides": strides,
        "steps": len(gait.steps),
        "fall_time_s": gait.fall.t_s if gait.fall else None,
        "fall_kind": gait.fall.kind if gait.fall else None,     # sim/loop/gait.py's class
        "simulated_s": float(tr["t_s"][-1]) if len(tr["t_s"]) else 0.0,
        "distances": [round(d, 6) for d in distances],
        "start_at_strike": at_strike,       # the tracker's end state at the first heel strike
        "cpu_s": time.process_time() - cpu0,
    }


# ---- the fixed point ---------------------------------------------------------------------
def fixed_point(doc: Mapping[str, Any], source: str, seconds: float = 30.0, seed: int = 0,
                firmware_lib: str | None = None) -> EndState:
    """The mean section state over the second half of a walk from the push launch."""
    from maxloop.sim.studies.sweep import cosim_at

    result = cosim_at(without_spread(doc), source, {}, firmware_lib=firmware_lib, seed=seed,
                      launch="push").run(max_time_s=seconds)
    return fixed_point_of(result, source, seconds)


def fixed_point_of(result: Any, source: str, seconds: float) -> EndState:
    """fixed_point's mean section state, of a walk already made (a RunResult of `seconds`)."""
    if result.gait.fell:
        raise UserError(f"{source}: the walker falls from its push launch ({result.gait.fall.kind} "
                        f"at {result.gait.fall.t_s:.1f} s): it has no cycle to map",
                        "use a parameter file that walks (maxloop sim --params FILE)")
    xs = section_crossings(result.truth, result.gait.heel_strikes[1:])
    if len(xs) < 4:
        raise UserError(f"only {len(xs)} strides in {seconds:g} s: too few to find the cycle",
                        "walk longer")
    late = xs[len(xs) // 2:]
    v = np.mean([x.vector() for x in late], axis=0)
    return EndState(float(v[0]), float(v[1]), float(v[2]),
                    float(np.mean([x.p_front_mpa for x in late])),
                    float(np.mean([x.p_back_mpa for x in late])))


# ---- the grid and its refinement ---------------------------------------------------------
@dataclass(frozen=True)
class Section:
    """The grid: `n_interleg` x `n_body_rate` points over the ranges (ends included), at each
    stance-leg rate of `stance_rates` (one 2-D section each)."""

    interleg: tuple[float, float]
    body_rate: tuple[float, float]
    n_interleg: int
    n_body_rate: int
    stance_rates: tuple[float, ...]
    coarse: int = 9                 # lattice points per axis of the first round

    def __post_init__(self) -> None:
        for name, (lo, hi) in (("--interleg", self.interleg), ("--body-rate", self.body_rate)):
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                raise UserError(f"{name} {lo:g} {hi:g}: the range is empty", "give LO < HI")
        if not 0.05 < self.interleg[0]:
            raise UserError(f"--interleg {self.interleg[0]:g}: an end state's interleg angle is above 0.05 rad",
                            "e.g. --interleg 0.3 0.8")
        if min(self.n_interleg, self.n_body_rate) < 2 or self.coarse < 2:
            raise UserError("a section needs at least 2 points per axis and --coarse 2 or more",
                            "e.g. --grid 40 --coarse 9")
        if not self.stance_rates:
            raise UserError("no stance-leg rate to map at", "give --stance-rate V[,V...]")

    def phi(self, i: int) -> float:
        lo, hi = self.interleg
        return float(f"{lo + (hi - lo) * i / (self.n_interleg - 1):.12g}")

    def psid(self, j: int) -> float:
        lo, hi = self.body_rate
        return float(f"{lo + (hi - lo) * j / (self.n_body_rate - 1):.12g}")

    def coarse_indices(self, n: int) -> list[int]:
        c = min(self.coarse, n)
        return sorted({int(round(k * (n - 1) / (c - 1))) for k in range(c)})


def key_of(k: int, i: int, j: int) -> str:
    return f"{k}:{i}:{j}"


@dataclass
class BasinResult:
    section: Section
    fixed: EndState
    walks: dict[str, dict[str, Any]]                  # key -> walk_from's result
    labels: list[np.ndarray] = field(default_factory=list)   # per stance rate: (n_interleg, n_body_rate) outcome index
    walked: list[np.ndarray] = field(default_factory=list)   # True where the start was walked
    rounds: int = 0

    def outcome_at(self, k: int, i: int, j: int) -> str:
        return OUTCOMES[int(self.labels[k][i, j])]


def refine(section: Section, run_batch: Callable[[list[tuple[int, int, int]]], dict[str, dict]],
           k: int) -> tuple[np.ndarray, np.ndarray, dict[str, dict], int]:
    """Outcome labels of section k, refining cells whose corners disagree (module text).
    `run_batch(points)` walks a list of (k, i, j) and returns key -> result."""
    n_i, n_j = section.n_interleg, section.n_body_rate
    label = np.full((n_i, n_j), -1, dtype=int)
    walked = np.zeros((n_i, n_j), dtype=bool)
    results: dict[str, dict] = {}

    def walk(points: set[tuple[int, int]]) -> None:
        new = sorted(p for p in points if not walked[p])
        if not new:
            return
        got = run_batch([(k, i, j) for i, j in new])
        for i, j in new:
            r = got[key_of(k, i, j)]
            results[key_of(k, i, j)] = r
            label[i, j] = OUTCOMES.index(r["outcome"])
            walked[i, j] = True

    ci, cj = section.coarse_indices(n_i), section.coarse_indices(n_j)
    walk(set(itertools.product(ci, cj)))
    cells = [(a, b, c, d) for a, b in zip(ci, ci[1:]) for c, d in zip(cj, cj[1:])]
    rounds = 1
    while cells:
        split, points = [], set()
        for i0, i1, j0, j1 in cells:
            corners = {label[i0, j0], label[i1, j0], label[i0, j1], label[i1, j1]}
            if len(corners) == 1 or (i1 - i0 <= 1 and j1 - j0 <= 1):
                continue
            im = (i0 + i1) // 2 if i1 - i0 > 1 else None
            jm = (j0 + j1) // 2 if j1 - j0 > 1 else None
            iis = [i0, i1] if im is None else [i0, im, i1]
            jjs = [j0, j1] if jm is None else [j0, jm, j1]
            points.update(itertools.product(iis, jjs))
            split.extend((a, b, c, d) for a, b in zip(iis, iis[1:]) for c, d in zip(jjs, jjs[1:]))
        if not split:
            break
        walk(points)
        cells = split
        rounds += 1
    # fill what was not walked from the corners of the smallest uniform cell that holds it
    _fill(label, ci, cj)
    return label, walked, results, rounds


def _fill(label: np.ndarray, ci: list[int], cj: list[int]) -> None:
    """Points not walked lie inside cells whose corners agree: give them that outcome
    (nearest walked point in the grid's index metric, which is a corner of that cell)."""
    todo = np.argwhere(label < 0)
    if not len(todo):
        return
    have = np.argwhere(label >= 0)
    for i, j in todo:
        d = np.abs(have[:, 0] - i) + np.abs(have[:, 1] - j)
        best = have[np.argmin(d)]
        label[i, j] = label[best[0], best[1]]
    # (walked points on a refined cell's edges are nearer than its corners, and share the
    # outcome of the uniform cell: a uniform cell's corners all agree by construction)


def boundaries(result: BasinResult, k: int = 0) -> list[dict[str, Any]]:
    """Per interleg angle, the body rates between which the starts walk on: the lowest and
    highest `walks` (or `survives`) body rate, the outcome below and above them."""
    s = result.section
    lab = result.labels[k]
    good = {OUTCOMES.index("walks"), OUTCOMES.index("survives")}
    out = []
    for i in range(s.n_interleg):
        ok = [j for j in range(s.n_body_rate) if lab[i, j] in good]
        if not ok:
            out.append({"interleg_rad": s.phi(i), "body_rate_low": None, "body_rate_high": None,
                        "below": None, "above": None})
            continue
        lo, hi = min(ok), max(ok)
        out.append({"interleg_rad": s.phi(i), "body_rate_low": s.psid(lo), "body_rate_high": s.psid(hi),
                    "below": OUTCOMES[lab[i, lo - 1]] if lo > 0 else None,
                    "above": OUTCOMES[lab[i, hi + 1]] if hi + 1 < s.n_body_rate else None})
    return out


def start_of(section: Section, fixed: EndState, k: int, i: int, j: int) -> EndState:
    return EndState(section.phi(i), section.psid(j), section.stance_rates[k],
                    fixed.p_front_mpa, fixed.p_back_mpa)


def map_section(doc: Mapping[str, Any], source: str, section: Section, fixed: EndState, *,
                stream: Callable[[list[tuple[str, StartSpec]]], dict[str, dict]],
                max_strides: int = 10, seed: int = 0, faults: tuple = (),
                target: str = "host", firmware_lib: str | None = None) -> BasinResult:
    """The basin section: `stream(keyed specs)` walks them (an Executor's stream with its
    store) and returns key -> result."""
    from maxloop.sim.plant.params import params_from_mapping

    params_from_mapping(doc, source)           # a bad file is refused before any walk
    result = BasinResult(section, fixed, {})

    def run_batch(points):
        keyed = [(key_of(k, i, j), StartSpec(doc, source, start_of(section, fixed, k, i, j),
                                             fixed, max_strides, seed, faults=faults,
                                             target=target, firmware_lib=firmware_lib))
                 for k, i, j in points]
        return stream(keyed)

    for k in range(len(section.stance_rates)):
        label, walked, walks, rounds = refine(section, run_batch, k)
        result.labels.append(label)
        result.walked.append(walked)
        result.walks.update(walks)
        result.rounds = max(result.rounds, rounds)
    return result


# ---- the uniform error ---------------------------------------------------------------------
def sign_combinations() -> list[tuple[int, int, int]]:
    """The 26 corners, edge and face centres of the unit box: every sign combination."""
    return [s for s in itertools.product((-1, 0, 1), repeat=3) if any(s)]


def uniform_starts(fixed: EndState, eps: float) -> list[EndState]:
    """The fixed point's end states (interleg, body rate, stance rate) each off by up to
    `eps` of its value, in every sign combination."""
    return [fixed.with_vector(fixed.vector() * (1.0 + eps * np.array(s))) for s in sign_combinations()]


def uniform_error(doc: Mapping[str, Any], source: str, fixed: EndState, *,
                  stream: Callable[[list[tuple[str, StartSpec]]], dict[str, dict]],
                  levels: Sequence[float] = (0.02, 0.05, 0.10, 0.15, 0.20, 0.30),
                  bisections: int = 4, max_strides: int = 10, seed: int = 0,
                  faults: tuple = (), target: str = "host",
                  firmware_lib: str | None = None) -> dict[str, Any]:
    """The largest relative error on all three end states at once from which the closed loop
    returns in every one of the 26 sign combinations: the `levels` in turn, then bisection
    of the first failing interval. Returns {"uniform_error", "levels": [{eps, returned,
    failed: [signs...]}]}."""
    tried: list[dict[str, Any]] = []

    def ok(eps: float) -> bool:
        starts = uniform_starts(fixed, eps)
        keyed = [(f"u:{eps:.6f}:{''.join('+0-'[1 - v] for v in s)}",
                  StartSpec(doc, source, x, fixed, max_strides, seed, faults=faults, target=target,
                            firmware_lib=firmware_lib))
                 for s, x in zip(sign_combinations(), starts)]
        got = stream(keyed)
        failed = [k.split(":")[2] for k, _ in keyed if got[k]["outcome"] not in ("walks",)]
        tried.append({"eps": eps, "returned": 26 - len(failed), "failed": failed})
        return not failed

    good, bad = 0.0, None
    for eps in levels:
        if ok(eps):
            good = eps
        else:
            bad = eps
            break
    if bad is not None:
        for _ in range(bisections):
            mid = round(0.5 * (good + bad), 6)
            if ok(mid):
                good = mid
            else:
                bad = mid
    return {"uniform_error": good, "first_failure": bad, "levels": tried}


# ---- files ---------------------------------------------------------------------------------
CSV_COLUMNS = ("section", "i", "j", "interleg_rad", "body_rate_rad_s", "stance_rate_rad_s",
               "outcome", "strides", "steps", "fall_kind", "fall_time_s", "simulated_s",
               "strike_interleg_rad", "strike_body_rate_rad_s", "strike_stance_rate_rad_s")


def start_rows(result: BasinResult) -> list[dict[str, Any]]:
    """Every start walked on the section, in grid order (section, interleg, body rate)."""
    out = []
    for key in sorted(result.walks, key=lambda k: tuple(int(v) for v in k.split(":"))):
        k, i, j = (int(v) for v in key.split(":"))
        w = result.walks[key]
        strike = w.get("start_at_strike") or {}
        out.append({"section": k, "i": i, "j": j, "interleg_rad": result.section.phi(i),
                    "body_rate_rad_s": result.section.psid(j),
                    "stance_rate_rad_s": result.section.stance_rates[k],
                    "outcome": w["outcome"], "strides": w["strides"], "steps": w["steps"],
                    "fall_kind": w["fall_kind"], "fall_time_s": w["fall_time_s"],
                    "simulated_s": w["simulated_s"],
                    "strike_interleg_rad": strike.get("interleg_rad"),
                    "strike_body_rate_rad_s": strike.get("body_rate_rad_s"),
                    "strike_stance_rate_rad_s": strike.get("stance_rate_rad_s")})
    return out


def basin_document(result: BasinResult, settings: Mapping[str, Any],
                   uniform: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """basin.json (docs/basin.md): settings, the fixed point, per section its outcome grid
    and boundaries, every start walked, the uniform error. Deterministic: no times."""
    s = result.section
    return {
        "settings": dict(settings),
        "fixed_point": result.fixed.as_dict(),
        "section_height_m": SECTION_HEIGHT_M,
        "outcomes": list(OUTCOMES),
        "grid": {"interleg_rad": [s.phi(i) for i in range(s.n_interleg)],
                 "body_rate_rad_s": [s.psid(j) for j in range(s.n_body_rate)],
                 "stance_rates_rad_s": list(s.stance_rates), "coarse": s.coarse},
        "walked": len(result.walks),
        "dense_grid": s.n_interleg * s.n_body_rate * len(s.stance_rates),
        "rounds": result.rounds,
        "sections": [{
            "stance_rate_rad_s": s.stance_rates[k],
            "outcome_grid": result.labels[k].tolist(),      # [interleg i][body rate j] -> OUTCOMES index
            "walked_grid": result.walked[k].astype(int).tolist(),
            "counts": {o: int((result.labels[k] == n).sum()) for n, o in enumerate(OUTCOMES)},
            "boundaries": boundaries(result, k),
        } for k in range(len(s.stance_rates))],
        "starts": start_rows(result),
        "uniform_error": dict(uniform) if uniform is not None else None,
    }


def write_basin(out_dir, result: BasinResult, settings: Mapping[str, Any],
                uniform: Mapping[str, Any] | None = None) -> list:
    """basin.csv (every start walked) and basin.json."""
    import csv
    import json
    from pathlib import Path

    out_dir = Path(out_dir)
    csv_path, json_path = out_dir / "basin.csv", out_dir / "basin.json"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for row in start_rows(result):
            writer.writerow({k: ("" if row[k] is None else row[k]) for k in CSV_COLUMNS})
    json_path.write_text(json.dumps(basin_document(result, settings, uniform), indent=1) + "\n")
    return [csv_path, json_path]
