"""The robot's spread against the prototype's: end states just before heel strike over seeds.

For each set of spread sources (none, each alone, all: sim/loop/spread.py) the default walker
walks `seeds` seeds from the push launch for `seconds` each (the studies' executor), and every
step after the launch's `[gait_metrics] steady_skip_steps` gives its end state (sim/loop/gait.py:
interleg angle, interleg rate, body rate, just before heel strike). Per set: the mean and the
standard deviation over all those steps of all seeds, beside Table V's prototype column
(`[end_state_prototype]`, mean and s.d. of the prototype's measured steps). Walks that fall
are counted and their steps before the fall kept.

The walk function is a parameter: host/spread_measured.py's reads each walk's telemetry too
(tools/spread_table.py --measured), which this layer cannot (the decoder is the host's).

    tools/spread_table.py [--seeds 20] [--seconds 30] [--jobs 2]   # the table of docs/sim.md
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from maxloop.sim.loop.spread import SOURCES, doc_without

FIGURES = (("interleg_rad", "end_interleg_rad"),
           ("interleg_rate_rad_s", "end_interleg_rate_rad_s"),
           ("body_rate_rad_s", "end_body_rate_rad_s"))
# the rows of the table: which sources are on
SETS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("none", ()), *((s, (s,)) for s in SOURCES), ("all", SOURCES))


@dataclass(frozen=True)
class SpreadWalk:
    """One walk of the table (picklable): the document with only `sources` on, one seed."""

    doc: Mapping[str, Any]
    source: str
    sources: tuple[str, ...]
    seed: int
    seconds: float


def run_spread_walk(spec: SpreadWalk):
    """The walk of `spec`: (its Cosim, its RunResult)."""
    from maxloop.sim.studies.sweep import cosim_at

    doc = doc_without(spec.doc, [s for s in SOURCES if s not in spec.sources])
    cosim = cosim_at(doc, spec.source, {}, seed=spec.seed)
    return cosim, cosim.run(max_time_s=spec.seconds)


def truth_end_states(cosim, result) -> dict[str, Any]:
    """The truth's end states of a walk's steps after the launch's skipped steps, its fall."""
    steps = result.gait.steps[cosim.loop.gait.steady_skip_steps:]
    return {"fell": result.gait.fell,
            **{name: [getattr(s, attr) for s in steps] for name, attr in FIGURES}}


def walk_end_states(spec: SpreadWalk) -> dict[str, Any]:
    """The end states of the walk's steps after the launch's skipped steps, and its fall."""
    cosim, result = run_spread_walk(spec)
    return {"sources": spec.sources, "seed": spec.seed, **truth_end_states(cosim, result)}


def spread_table(doc: Mapping[str, Any], source: str, seeds: Sequence[int], seconds: float,
                 jobs: int | None = None, progress: Callable[[int, int], None] | None = None,
                 sets: Sequence[tuple[str, tuple[str, ...]]] = SETS,
                 walk: Callable[[SpreadWalk], dict[str, Any]] = walk_end_states,
                 figures: Sequence[str] = tuple(f for f, _ in FIGURES)) -> list[dict[str, Any]]:
    """One row per set: name, walks, falls, steps and per figure (mean, s.d.) over the steps.
    `walk` gives a walk's dict (`sources`, `seed`, `fell` and a list per name of `figures`;
    host/spread_measured.py's adds the telemetry's)."""
    from maxloop.sim.studies.executor import map_walks

    specs = [SpreadWalk(doc, source, sources, seed, seconds) for _, sources in sets for seed in seeds]
    walks = list(map_walks(walk, specs, jobs, progress))
    rows = []
    for name, sources in sets:
        mine = [w for w in walks if w["sources"] == sources]
        row: dict[str, Any] = {"set": name, "walks": len(mine), "falls": sum(w["fell"] for w in mine),
                               "steps": sum(len(w["interleg_rad"]) for w in mine)}
        for fig in figures:
            v = np.concatenate([np.asarray(w[fig], dtype=float) for w in mine]) if mine else np.array([])
            row[fig] = (float(v.mean()), float(v.std(ddof=1))) if v.size > 1 else (float("nan"), float("nan"))
            row[f"{fig}.n"] = int(v.size)
        rows.append(row)
    return rows


def prototype_cells(proto: Mapping[str, Any]) -> str:
    """Table V's prototype column (`[end_state_prototype]`) as three table cells, mean ± s.d."""
    return " | ".join(f"{proto[f][0]:.2f} ± {proto[f][1]:.2f}" for f, _ in FIGURES)


def markdown(rows: Sequence[Mapping[str, Any]], doc: Mapping[str, Any], seeds: int, seconds: float,
             skip: int, readings: Sequence[tuple[str, str]] = ()) -> str:
    """The table: one line per set, the prototype and the study's simulation below. With
    `readings` ((label, prefix of the row's figure keys), ...): one line per set and reading,
    a "read from" column naming it (host/spread_measured.py: truth, telemetry, their difference)."""
    proto, sim = doc.get("end_state_prototype", {}), doc.get("end_state_sim", {})
    extra, blank = (" read from |", " |") if readings else ("", "")
    head = (f"| spread on | walks (falls) | steps |{extra} interleg angle (rad) | interleg rate (rad/s) "
            f"| body rate (rad/s) |\n|---|---|---|{'---|' if readings else ''}---|---|---|")
    lines = [f"End states just before heel strike, mean ± s.d. over every step after the first "
             f"{skip} of {seeds} seeds x {seconds:g} s walks from the push launch:", "", head]
    for r in rows:
        for k, (label, prefix) in enumerate(readings or (("", ""),)):
            cells = " | ".join(f"{r[prefix + f][0]:.3f} ± {r[prefix + f][1]:.3f}" for f, _ in FIGURES)
            first = f"{r['set']} | {r['walks']} ({r['falls']})" if k == 0 else " | "
            steps = r[f"{prefix}interleg_rad.n"] if prefix else r["steps"]
            lines.append(f"| {first} | {steps} |{f' {label} |' if readings else ''} {cells} |")
    if proto:
        lines.append(f"| **prototype (Table V)** | | |{blank} {prototype_cells(proto)} |")
    if sim:
        lines.append(f"| study's simulation (Table V) | | |{blank} "
                     + " | ".join(f"{sim[f]:.2f}" for f, _ in FIGURES) + " |")
    return "\n".join(lines)
