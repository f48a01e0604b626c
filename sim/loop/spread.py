"""The robot's spread: the run-to-run variability of the real Max, drawn from the run's seed.

Five sources, each with its level in `[spread]` of the parameter file (docs/sim.md, "The
robot's spread") and each off at level 0 or by name (`--spread-off SOURCE,...`, `--no-spread`):

- `launch`: the operator's push (or release) is not the same twice: each leg's launch rate
  is moved by a uniform amount within +-`launch_rate_rad_s` (sim/loop/launch.py's state;
  walks that start from a given state, the basin's and survival's, are not moved);
- `bounce`: a foot switch's contacts bounce for `switch_bounce_s` after every change, each
  physics step reading a random level (sim/plant/sensors/foot_switch.py); the firmware's
  debounce rejects the bounce, and its acceptance time then moves with the last bounce;
- `valve`: each edge of each valve reaches the plant after a delay uniform in
  0..`valve_jitter_s` (the solenoid's response scatter), rounded to the physics step;
- `floor`: the floor carries micro-roughness, heights uniform within +-`floor_roughness_m`
  every `floor_spacing_m`, added to whatever floor the walk has (sim/plant/floor.py);
- `knee`: the knee as built is not the same robot twice: its Coulomb friction, viscous damping
  and latch play (`[knee]`, sim/plant/knee.py) are each scaled by its own factor uniform in
  1 +- `knee_tolerance`, drawn once for the walk (the figures' tolerance in the parameter file).

Where the randomness comes from: one `numpy.random.Generator` per source, each a child of
`SeedSequence(seed)` at a fixed index (`STREAM`), so turning one source off, or a source
drawing more or fewer numbers, leaves every other source's draws as they were. Indices 0..2
are the sensors' own (gyro noise, outer and inner switch), as before the spread existed: the
gyro's noise of a seed is unchanged, and the switches' generators draw only while they bounce.
Same seed, same levels: the same walk, byte for byte.
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from maxloop.core.config import between, positive
from maxloop.core.errors import UserError
from maxloop.firmware.signals import VALVES
from maxloop.sim.plant.blocks import Draws
from maxloop.sim.plant.engine import point

SOURCES = ("launch", "bounce", "valve", "floor", "knee")
DELAY_BLOCK = 256           # valve delays drawn at a time (ValveJitter)
VALVE_BITS = len(VALVES)    # a step delays at most one edge per valve bit
# the child of SeedSequence(seed) each random stream uses; never renumber (a seed's walk would change)
STREAM = {"gyro": 0, "outer_switch": 1, "inner_switch": 2, "launch": 3, "valve": 4, "floor": 5, "knee": 6}
# the [spread] keys that set each source's level (a source is on when its level is above 0)
LEVEL_KEYS = {"launch": "launch_rate_rad_s", "bounce": "switch_bounce_s",
              "valve": "valve_jitter_s", "floor": "floor_roughness_m", "knee": "knee_tolerance"}
SPREAD_FIX = ("give --spread-off a comma-separated list of " + ", ".join(SOURCES)
              + " (or all), e.g. --spread-off launch,floor")


@dataclass(frozen=True)
class SpreadParams:
    """Levels of the five sources (`[spread]`); 0 turns a source off."""

    launch_rate_rad_s: float = between(0.0, 0.5)     # each leg's launch rate: uniform +-this
    switch_bounce_s: float = between(0.0, 0.02)      # contact bounce after every switch change
    valve_jitter_s: float = between(0.0, 0.02)       # each valve edge: extra delay uniform 0..this
    floor_roughness_m: float = between(0.0, 0.002)   # floor heights: uniform +-this ...
    floor_spacing_m: float = positive(1.0)           # ... every this far
    knee_tolerance: float = between(0.0, 0.9)        # knee friction, damping, play: x (1 +- this)

    @property
    def on(self) -> tuple[str, ...]:
        """The sources whose level is above 0."""
        return tuple(s for s in SOURCES if getattr(self, LEVEL_KEYS[s]) > 0)

    def without(self, sources: Iterable[str]) -> "SpreadParams":
        """These sources off (their level 0), the others as they are."""
        return dataclasses.replace(self, **{LEVEL_KEYS[s]: 0.0 for s in sources})

    def describe(self) -> str:
        """One line for a run's status output."""
        if not self.on:
            return "robot's spread: off (a seed changes only the sensor noise)"
        parts = {"launch": f"launch +-{self.launch_rate_rad_s:g} rad/s",
                 "bounce": f"switch bounce {self.switch_bounce_s * 1e3:g} ms",
                 "valve": f"valve jitter 0..{self.valve_jitter_s * 1e3:g} ms",
                 "floor": f"floor +-{self.floor_roughness_m * 1e3:g} mm every {self.floor_spacing_m:g} m",
                 "knee": f"knee friction, damping, play +-{self.knee_tolerance * 100:g} %"}
        return "robot's spread: " + ", ".join(parts[s] for s in self.on) + " (--no-spread: off)"

    def as_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "on": list(self.on)}


def streams(seed: int) -> dict[str, np.random.Generator]:
    """One generator per random stream of a run (STREAM), all from `seed`."""
    children = np.random.SeedSequence(seed).spawn(max(STREAM.values()) + 1)
    return {name: np.random.default_rng(children[i]) for name, i in STREAM.items()}


def parse_sources(text: str) -> tuple[str, ...]:
    """`launch,floor` (or `all`) as a tuple of source names; anything else is refused."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    if names == ["all"]:
        return SOURCES
    bad = [n for n in names if n not in SOURCES]
    if not names or bad:
        raise UserError(f"--spread-off {text!r}: " + (f"no source {', '.join(map(repr, bad))}"
                                                      if bad else "no source named"), SPREAD_FIX)
    return tuple(dict.fromkeys(names))


def doc_without(doc: Mapping[str, Any], sources: Iterable[str]) -> dict[str, Any]:
    """A copy of a parameter document with these sources' `[spread]` levels set to 0 (the
    studies hand the document to every walk: this is how their flags reach the walks)."""
    sources = tuple(sources)
    out = copy.deepcopy(dict(doc))
    if sources and isinstance(out.get("spread"), dict):
        out["spread"].update({LEVEL_KEYS[s]: 0.0 for s in sources})
    return out


def without_spread(doc: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of a parameter document with every source off: the deterministic walker (the
    basin's and the stability study's stride map)."""
    return doc_without(doc, SOURCES)


def launch_rates(rng: np.random.Generator, level_rad_s: float) -> tuple[float, float]:
    """(stance, swing) leg-rate changes of one launch; always two draws, so the stream's
    use does not depend on the level."""
    du = rng.uniform(-1.0, 1.0, 2) * level_rad_s
    return float(du[0]), float(du[1])


def knee_as_built(rng: np.random.Generator, level: float, knee: Any) -> Any:
    """The walk's knee (`[knee]`'s KneeParams): friction, damping and play each times its own
    factor uniform in 1 +- level; always three draws."""
    f = 1.0 + rng.uniform(-1.0, 1.0, 3) * level
    return dataclasses.replace(knee, coulomb_friction_nm=knee.coulomb_friction_nm * float(f[0]),
                               viscous_damping_nms_rad=knee.viscous_damping_nms_rad * float(f[1]),
                               latch_play_rad=knee.latch_play_rad * float(f[2]))


def plant_as_built(params: Any, spread: "SpreadParams", rng: np.random.Generator) -> Any:
    """The walk's plant parameters: `params` with the knee as built drawn (knee_as_built), or
    `params` itself when the knee source is off."""
    if spread.knee_tolerance == 0:
        return params
    return params.replace(knee=knee_as_built(rng, spread.knee_tolerance, params.knee))


class ValveJitter:
    """The valve byte as the solenoids deliver it: every edge of every bit of the commanded
    byte arrives `delay` physics steps later, delay uniform in 0..`jitter_s`, rounded to a step.
    Edges of one bit keep their order (a later edge never overtakes an earlier one). The
    engine delays the edges (sim/native/valves.c; its oracle: tests/oracle/spread.py); this
    class holds the delays' stream and the initial byte."""

    def __init__(self, jitter_s: float, dt_s: float, rng: np.random.Generator, initial: int) -> None:
        max_steps = jitter_s / dt_s
        # each edge's delay in steps, DELAY_BLOCK draws at a time (the engine reads the blocks)
        self.delays = Draws(lambda n: rng.uniform(0.0, max_steps, n), DELAY_BLOCK)
        self.initial = initial

    def place(self, c_side) -> None:
        """Into the engine's `ml_valves`: the byte delivered so far and the delays' block."""
        c_side.commanded = c_side.delivered = self.initial
        c_side.pending = 0
        point(c_side.delays, self.delays, VALVE_BITS)
