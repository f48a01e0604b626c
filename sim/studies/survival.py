"""Survival under disturbances: the probability of walking on after a step, a rough floor or a push.

Every walk starts on the cycle (on the end-state section at the closed loop's fixed point,
sim/studies/endstate.py), scattered by its seed, so the disturbance meets a walker in its
steady gait after a few steps rather than a launch transient. A disturbance of a given
`kind` and `size` arrives at a gait `phase` (0..1 of a step):

- `step_down`, `step_up` (m): a step edge in the floor at DISTURB_AFTER_STEPS step lengths
  past the first heel strike, moved across one step length by the phase;
- `random` (m): from that point on, floor heights uniform in +-size every 0.1 m; the phase
  moves where the roughness starts, the seed draws the heights;
- `push` (N s): a horizontal impulse on the upper body's centre of mass (positive forward),
  at `phase` of the step after DISTURB_AFTER_STEPS steps.

The walk **survives** if it takes `steps_after` more steps (default 20) after the disturbance
arrives (its first heel strike beyond the edge, or the push) without falling; it stops as soon
as that is decided. Over phases and seeds each size gives a survival probability with a
Wilson 90 % interval; `largest_survived_at_every_phase` is the largest size up to which every
phase and seed survived.

Why seeds scatter the start: without the robot's spread the sensor-noise seed alone does not
change the walk (the firmware's decisions are switch edges, which the noise does not move;
steps.csv is identical across seeds), so a seed here also draws the start's end state
uniformly within START_SCATTER (in units of the end-state tolerances, sim/studies/basin.py
SCALE), as launches vary on the robot, and for `random` the floor's heights. The disturbed
walks have the robot's spread of the parameter file (sim/loop/spread.py; its launch source
does not apply to a start on the section), unless `--no-spread`/`--spread-off` turn it off;
the cycle they start on (fixed point, step length and time) is the deterministic walker's.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from maxloop.core.errors import UserError
from maxloop.sim.loop.spread import without_spread
from maxloop.sim.plant.floor import Floor
from maxloop.sim.studies.basin import SCALE
from maxloop.sim.studies.endstate import EndState, walk_in_progress

DISTURBANCES: dict[str, dict[str, Any]] = {
    "step_down": {"sizes": (0.0, 0.002, 0.004, 0.006, 0.008, 0.010, 0.015), "unit": "mm", "scale": 1e3,
                  "label": "step down", "limits": (0.0, 0.2)},
    "step_up": {"sizes": (0.0, 0.001, 0.002, 0.003, 0.004, 0.005, 0.006), "unit": "mm", "scale": 1e3,
                "label": "step up", "limits": (0.0, 0.2)},
    "random": {"sizes": (0.0, 0.001, 0.002, 0.003, 0.004, 0.005), "unit": "mm", "scale": 1e3,
               "label": "random floor, amplitude", "limits": (0.0, 0.05)},
    "push": {"sizes": (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0), "unit": "N s", "scale": 1.0,
             "label": "push on the body (+ forward)", "limits": (-20.0, 20.0)},
}
DISTURB_AFTER_STEPS = 3          # steps on the cycle before the disturbance
START_SCATTER = 0.3              # start end state within +-this many tolerances, per seed
STEP_MAX_S = 3.0                 # simulated time for one step before the walker counts as stopped


@dataclass(frozen=True)
class Cycle:
    """What the disturbances are placed by: the fixed point, the first heel strike's x, the
    cycle's step length and step time."""

    fixed: EndState
    first_strike_x_m: float
    step_length_m: float
    step_s: float


@dataclass(frozen=True)
class SurvivalSpec:
    doc: Mapping[str, Any]
    source: str
    cycle: Cycle
    kind: str
    size: float
    phase: float
    seed: int
    steps_after: int = 20
    faults: tuple = ()                 # injected as well (sim/loop/faults.py)
    target: str = "host"               # the firmware build: "host" or "pic" (binding/pic.py)
    firmware_lib: str | None = None    # another host library (target host; None: the package's own)


def scattered_start(fixed: EndState, seed: int, scatter: float = START_SCATTER) -> EndState:
    """The fixed point moved by a seeded uniform amount within +-scatter tolerances (seed 0: none)."""
    if seed == 0 or scatter == 0:
        return fixed
    u = np.random.default_rng(seed).uniform(-scatter, scatter, 3)
    return fixed.with_vector(fixed.vector() + u * SCALE)


def disturbance_x_m(cycle: Cycle, phase: float) -> float:
    return cycle.first_strike_x_m + (DISTURB_AFTER_STEPS + phase) * cycle.step_length_m


def floor_of(spec: SurvivalSpec) -> Floor:
    x = disturbance_x_m(spec.cycle, spec.phase)
    if spec.kind == "step_down":
        return Floor.steps([x], [-spec.size])
    if spec.kind == "step_up":
        return Floor.steps([x], [spec.size])
    if spec.kind == "random":
        return Floor.random(10_000 + spec.seed, spec.size, start_x_m=x) if spec.size > 0 else Floor.level()
    return Floor.level()


def _walk_in_progress(spec: SurvivalSpec, floor: Floor, start: EndState):
    return walk_in_progress(spec.doc, spec.source, start, seed=spec.seed, floor=floor, faults=spec.faults,
                            target=spec.target,
                            firmware_lib=spec.firmware_lib if spec.target == "host" else None)


def walk_disturbed(spec: SurvivalSpec) -> dict[str, Any]:
    """One disturbed walk: did it take `steps_after` steps after the disturbance?"""
    cpu0 = time.process_time()
    c = _walk_in_progress(spec, floor_of(spec), scattered_start(spec.cycle.fixed, spec.seed))
    result = None
    arrived_at = None                 # steps completed when the disturbance arrived
    if spec.kind == "push":
        result = c.run(max_time_s=STEP_MAX_S * (DISTURB_AFTER_STEPS + 1), max_steps=DISTURB_AFTER_STEPS)
        if result.gait.fall is None and c.tracker.steps >= DISTURB_AFTER_STEPS:
            result = c.run(max_time_s=spec.phase * spec.cycle.step_s)
            if result.gait.fall is None:
                body = c.robot.body
                body.apply_impulse_at_local_point((spec.size, 0.0), body.center_of_gravity)
                arrived_at = c.tracker.steps
    else:
        edge = disturbance_x_m(spec.cycle, spec.phase)
        while True:
            result = c.run(max_time_s=STEP_MAX_S, max_steps=c.tracker.steps + 1)
            strikes = result.gait.heel_strikes
            if result.gait.fall is not None or c.tracker.stopped_s is not None:
                break
            if strikes and strikes[-1].x_m > edge:
                arrived_at = c.tracker.steps
                break
            if len(strikes) < 1 or c.tracker.steps > DISTURB_AFTER_STEPS + 6:
                break                 # never reached the disturbance: counted as not walking
    steps_on = 0
    if arrived_at is not None and result.gait.fall is None:
        target = arrived_at + spec.steps_after
        result = c.run(max_time_s=STEP_MAX_S * (spec.steps_after + 1), max_steps=target)
        steps_on = c.tracker.steps - arrived_at
    gait = result.gait
    survived = arrived_at is not None and gait.fall is None and steps_on >= spec.steps_after
    return {"kind": spec.kind, "size": spec.size, "phase": spec.phase, "seed": spec.seed,
            "reached": arrived_at is not None, "survived": bool(survived), "steps_after": steps_on,
            "fall_kind": gait.fall.kind if gait.fall else None,
            "fall_time_s": gait.fall.t_s if gait.fall else None,
            "simulated_s": float(result.truth["t_s"][-1]), "cpu_s": time.process_time() - cpu0}


def cycle_of(doc: Mapping[str, Any], source: str, fixed: EndState, seed: int = 0,
             firmware_lib: str | None = None) -> Cycle:
    """Walk undisturbed from the fixed point: where the first heel strike lands, the steps' length and time."""
    spec = SurvivalSpec(without_spread(doc), source, Cycle(fixed, 0.0, 0.3, 1.0), "push", 0.0, 0.0, seed,
                        firmware_lib=firmware_lib)
    c = _walk_in_progress(spec, Floor.level(), fixed)
    result = c.run(max_time_s=20.0, max_steps=8)
    g = result.gait
    if g.fall is not None or len(g.steps) < 6:
        raise UserError(f"{source}: the walker does not walk on from its fixed point",
                        "use a parameter file that walks (maxloop basin to see its basin)")
    steady = g.steps[2:]
    return Cycle(fixed, g.heel_strikes[0].x_m, float(np.mean([s.length_m for s in steady])),
                 float(np.mean([s.duration_s for s in steady])))


def wilson(k: int, n: int, z: float = 1.645) -> tuple[float, float]:
    """Wilson score interval of k successes in n (z 1.645: 90 %)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, centre - half), min(1.0, centre + half))


def parse_sizes(setting: str) -> tuple[str, tuple[float, ...]]:
    """KIND=V1,V2,... (SI units: m, or N s for a push)."""
    kind, eq, spec = setting.partition("=")
    kind = kind.strip()
    fix = "write --sizes KIND=V1,V2,... with KIND one of " + ", ".join(DISTURBANCES) + \
          " (m; N s for push), e.g. --sizes step_down=0,0.005,0.01"
    if kind not in DISTURBANCES or not eq:
        raise UserError(f"--sizes {setting!r} is not a disturbance and its sizes", fix)
    try:
        values = tuple(float(v) for v in spec.split(","))
    except ValueError:
        raise UserError(f"--sizes {setting!r}: not a list of numbers", fix) from None
    lo, hi = DISTURBANCES[kind]["limits"]
    bad = [v for v in values if not (math.isfinite(v) and lo <= v <= hi)]
    if bad:
        raise UserError(f"--sizes {setting!r}: {bad[0]:g} is outside {lo:g}..{hi:g}", fix)
    return kind, values


def disturbance_sizes(disturbance: str, settings: list[str],
                      defaults: dict[str, tuple[float, ...]] | None = None) -> dict[str, tuple[float, ...]]:
    """The sizes of each disturbance of `--disturbance K1,K2` (its default sizes, from
    `defaults` or DISTURBANCES), each `--sizes KIND=V1,...` setting replacing its kind's."""
    kinds = [k.strip() for k in disturbance.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in DISTURBANCES]
    if unknown or not kinds:
        raise UserError(f"--disturbance {disturbance!r}: no such disturbance {unknown[0] if unknown else ''!r}",
                        f"choose from {', '.join(DISTURBANCES)}")
    sizes = {k: tuple((defaults or {}).get(k, DISTURBANCES[k]["sizes"])) for k in kinds}
    for setting in settings:
        kind, values = parse_sizes(setting)
        if kind not in sizes:
            raise UserError(f"--sizes {setting!r}: {kind} is not among --disturbance {disturbance}",
                            f"add {kind} to --disturbance")
        sizes[kind] = values
    return sizes


def key_of(kind: str, size: float, phase_index: int, seed: int) -> str:
    return f"{kind}:{size:.9g}:{phase_index}:{seed}"


def survival_specs(doc: Mapping[str, Any], source: str, cycle: Cycle, sizes: Mapping[str, Sequence[float]],
                   phases: int, seeds: Sequence[int], steps_after: int,
                   faults: tuple = (), target: str = "host",
                   firmware_lib: str | None = None) -> list[tuple[str, SurvivalSpec]]:
    if phases < 1 or not seeds or steps_after < 1:
        raise UserError("survival needs at least one phase, one seed and one step after",
                        "give --phases 1 or more, --seeds 1 or more, --steps 1 or more")
    return [(key_of(kind, size, n, seed), SurvivalSpec(doc, source, cycle, kind, size, n / phases, seed, steps_after,
                                                                faults, target, firmware_lib))
            for kind, values in sizes.items() for size in values
            for n in range(phases) for seed in seeds]


def curves(results: Mapping[str, Mapping[str, Any]], sizes: Mapping[str, Sequence[float]],
           phases: int, seeds: Sequence[int], steps_after: int) -> list[dict[str, Any]]:
    """Per disturbance: per size the survival probability over phases and seeds, its Wilson 90 %
    interval, the survivors per phase; the largest size survived at every phase and seed."""
    out = []
    for kind, values in sizes.items():
        info = DISTURBANCES[kind]
        points = []
        for size in values:
            walks = [results[key_of(kind, size, n, s)] for n in range(phases) for s in seeds]
            k = sum(w["survived"] for w in walks)
            per_phase = [sum(results[key_of(kind, size, n, s)]["survived"] for s in seeds) for n in range(phases)]
            points.append({"size": size, "walks": len(walks), "survived": k,
                           "probability": k / len(walks), "interval_90": list(wilson(k, len(walks))),
                           "survived_per_phase": per_phase})
        worst = _largest_safe(points, +1)
        backward = _largest_safe(points, -1) if kind == "push" else None
        out.append({"kind": kind, "label": info["label"], "display_unit": info["unit"],
                    "display_scale": info["scale"], "steps_after": steps_after, "points": points,
                    "largest_survived_at_every_phase": worst,
                    "largest_backward_push_survived_at_every_phase": backward})
    return out


def _largest_safe(points: Sequence[Mapping[str, Any]], sign: int) -> float | None:
    """The largest size (on the side of zero given by `sign`) up to which every walk of every
    smaller size survived; None if not even the smallest did."""
    best = None
    for p in sorted((q for q in points if q["size"] * sign >= 0), key=lambda q: abs(q["size"])):
        if p["survived"] < p["walks"]:
            break
        best = p["size"]
    return best
