"""Faults injected into a closed-loop walk: what breaks on the robot, when, and whether the
firmware noticed (docs/faults.md).

A fault is written `KIND[:KEY=VALUE,...]`, e.g. `switch-stuck-open:foot=outer,at=5` or
`push:j=3,at=12`; `at` is the simulated time in s at which it starts (default 5 s, when the
default walker is in its steady gait). The kinds, their keys and defaults are FAULT_KINDS.
Each fault acts where the real one would:

- on the inputs the firmware reads: foot switches (stuck open or closed, chattering at `hz`,
  bouncing for `ms` after every change), an encoder channel (dead: its A/B pins frozen;
  noisy: channel A flipped on a fast tick with probability `p`), the gyro (stuck at its last
  ADC code, biased by `rad_s`, saturated at full scale);
- on the valve byte the plant gets: a valve stuck open or shut;
- on the plant: chain slack growing by `rad_per_step` at every heel strike (wear), the
  second stage's regulated pressure drifting by `mpa_per_s`, the canister empty (no supply
  pressure), a push of impulse `j` N s forward on the body;
- on the link: UART bytes with one bit flipped with probability `p` each, or the link cut;
- on the firmware: a brown-out reset (it restarts in IDLE, as after power-up).

`Faults` sets them up in the engine, which applies them (sim/native/faults.c); its `report()` says, per fault, when it was
injected, whether and when the firmware raised a fault code or entered FAULT afterwards, and
the valve byte it ended with. The walk's outcome is the gait summary's (`fell`, ...).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from maxloop.firmware.firmware import Fault, State
from maxloop.sim.plant.blocks import Draws
from maxloop.sim.plant.engine import CONSTANTS, ffi, point
from maxloop.firmware.signals import IN_INNER, IN_OUTER, VALVE_BACK, VALVE_FRONT, VALVE_LATCH_INNER, VALVE_LATCH_OUTER
from maxloop.core.errors import UserError

DEFAULT_AT_S = 5.0
FOOT_BITS = {"outer": IN_OUTER, "inner": IN_INNER}
VALVE_BITS = {"front": VALVE_FRONT, "back": VALVE_BACK, "latch_outer": VALVE_LATCH_OUTER,
              "latch_inner": VALVE_LATCH_INNER}
# encoder index i drives pin-byte bits 2i (A) and 2i+1 (B) (docs/architecture.md "Encoders")
ENCODER_INDEX = {"hip": 0, "inner_knee": 1, "outer_knee_left": 2, "outer_knee_right": 3}
DETECT_POLL_S = 0.01       # how often the firmware's fault code is read while faults are on
# the kinds that draw random numbers: from the walk's fault stream when only one of them is
# in the walk, else each from a stream of its own
DRAWING_KINDS = ("switch-bounce", "encoder-noise", "uart-corrupt")
DRAW_BLOCK = 4096          # draws per block (switch bounce and encoder noise)
FAULT_STREAM = 0xFA017     # the fault streams' key (beside the seed)
ML_MAX_FAULTS = CONSTANTS["ML_MAX_FAULTS"]

# kind -> {key: default}; a default of None means the key must be given; str-valued keys
# take one of the names of the matching table above
FAULT_KINDS: dict[str, dict[str, Any]] = {
    "switch-stuck-open": {"foot": None},
    "switch-stuck-closed": {"foot": None},
    "switch-chatter": {"foot": None, "hz": 100.0},
    "switch-bounce": {"foot": None, "ms": 30.0},
    "encoder-dead": {"encoder": None},
    "encoder-noise": {"encoder": None, "p": 0.01},
    "gyro-stuck": {},
    "gyro-bias": {"rad_s": 0.5},
    "gyro-saturate": {},
    "valve-stuck-open": {"valve": None},
    "valve-stuck-shut": {"valve": None},
    "chain-wear": {"rad_per_step": 0.002},
    "supply-drift": {"mpa_per_s": -0.005},
    "canister-empty": {},
    "uart-corrupt": {"p": 0.001},
    "uart-cut": {},
    "brownout": {},
    "push": {"j": 3.0},
}
_NAMES = {"foot": FOOT_BITS, "valve": VALVE_BITS, "encoder": ENCODER_INDEX}
# admissible numbers: key -> (lowest, highest)
_RANGES = {"at": (0.0, 1e5), "hz": (0.1, 5000.0), "ms": (0.0, 10000.0), "p": (0.0, 1.0),
           "rad_s": (-20.0, 20.0), "rad_per_step": (0.0, 0.5), "mpa_per_s": (-1.0, 1.0),
           "j": (-100.0, 100.0)}
SPEC_FIX = ("write --inject KIND[:KEY=VALUE,...], e.g. switch-stuck-open:foot=outer,at=5 "
            "(kinds and keys: docs/faults.md)")


def fault_streams(specs, seed: int, draws: type = Draws) -> tuple[Draws, Draws, np.random.Generator | None]:
    """The walk's fault draws: switch bounce levels and encoder noise (blocks of `draws`, which
    the engine reads) and the link corruption's generator (None without that kind). Each
    drawing kind has a stream of its own when several are in the walk."""
    kinds = [k for k in DRAWING_KINDS if any(s.kind == k for s in specs)]
    rngs = {k: np.random.default_rng(np.random.SeedSequence(
        [seed, FAULT_STREAM] + ([DRAWING_KINDS.index(k) + 1] if len(kinds) > 1 else []))) for k in kinds}
    levels, noise = rngs.get("switch-bounce"), rngs.get("encoder-noise")
    return (draws(lambda n: levels.integers(2, size=n).astype(np.float64), DRAW_BLOCK),
            draws(lambda n: noise.random(n), DRAW_BLOCK), rngs.get("uart-corrupt"))


@dataclass(frozen=True)
class FaultSpec:
    """One fault: its kind, start time and arguments (numbers, or names of FOOT_BITS, ...)."""

    kind: str
    at_s: float
    args: Mapping[str, Any]

    @property
    def text(self) -> str:
        return self.kind + ":" + ",".join(f"{k}={v}" for k, v in {**self.args, "at": self.at_s}.items())


def parse_fault(spec: str) -> FaultSpec:
    """`KIND[:KEY=VALUE,...]`, checked against FAULT_KINDS; a bad one is a UserError."""
    kind, _, rest = spec.strip().partition(":")
    if kind not in FAULT_KINDS:
        raise UserError(f"--inject {spec!r}: no fault {kind!r}",
                        "choose one of " + ", ".join(FAULT_KINDS) + "; " + SPEC_FIX)
    allowed = FAULT_KINDS[kind]
    given: dict[str, str] = {}
    for item in filter(None, (x.strip() for x in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key or not value:
            raise UserError(f"--inject {spec!r}: {item!r} is not KEY=VALUE", SPEC_FIX)
        if key != "at" and key not in allowed:
            raise UserError(f"--inject {spec!r}: {kind} has no key {key!r}",
                            f"its keys: {', '.join(list(allowed) + ['at'])}")
        given[key] = value
    args: dict[str, Any] = {}
    for key, default in allowed.items():
        if key not in given and default is None:
            raise UserError(f"--inject {spec!r}: {kind} needs {key}=...",
                            f"e.g. {key}={next(iter(_NAMES[key]))}")
        args[key] = _value(spec, key, given.get(key), default)
    at = _value(spec, "at", given.get("at"), DEFAULT_AT_S)
    return FaultSpec(kind, at, args)


def _value(spec: str, key: str, text: str | None, default: Any) -> Any:
    if key in _NAMES:
        value = text if text is not None else default
        if value not in _NAMES[key]:
            raise UserError(f"--inject {spec!r}: {key}={value!r} is not one of {', '.join(_NAMES[key])}",
                            SPEC_FIX)
        return value
    if text is None:
        return float(default)
    try:
        number = float(text)
    except ValueError:
        raise UserError(f"--inject {spec!r}: {key}={text!r} is not a number", SPEC_FIX) from None
    lo, hi = _RANGES[key]
    if not (math.isfinite(number) and lo <= number <= hi):
        raise UserError(f"--inject {spec!r}: {key}={text} is outside {lo:g}..{hi:g}", SPEC_FIX)
    return number


def with_value(spec: FaultSpec, key: str, value: float) -> FaultSpec:
    """The fault with one number changed (a sweep axis `fault.KIND.KEY`), checked."""
    if key == "at":
        _value(spec.kind, "at", repr(value), DEFAULT_AT_S)
        return dataclasses.replace(spec, at_s=float(value))
    if key not in spec.args or key in _NAMES:
        raise UserError(f"--set fault.{spec.kind}.{key}: {spec.kind} has no number {key!r}",
                        f"its numbers: {', '.join([k for k in spec.args if k not in _NAMES] + ['at'])}")
    return dataclasses.replace(spec, args={**spec.args, key: _value(spec.kind, key, repr(value), None)})


# each fault kind's code in the engine (native.h enum ml_fault_kind: ML_F_ and the kind's name)
_FAULT_CODES = ffi.typeof("enum ml_fault_kind").relements
FAULT_CODE = {kind: _FAULT_CODES["ML_F_" + kind.upper().replace("-", "_")] for kind in FAULT_KINDS}
FEET = ("outer", "inner")


def link(items: list, rng: np.random.Generator | None, data: bytes) -> bytes:
    """UART bytes as the link delivers them, with the link's faults that are on among `items`:
    cut (nothing), or each byte with one bit flipped with probability p (drawn from `rng`)."""
    for f in items:
        if not f.on:
            continue
        if f.spec.kind == "uart-cut":
            return b""
        if f.spec.kind == "uart-corrupt" and data:
            hit = rng.random(len(data)) < f.spec.args["p"]
            if hit.any():
                bits = rng.integers(0, 8, len(data))
                data = bytes(b ^ (1 << int(n)) if h else b for b, h, n in zip(data, hit, bits))
    return data


class _Injected:
    """One fault in a walk: its spec, and its state read from the engine (`c_side`: its `ml_fault`)."""

    def __init__(self, spec: FaultSpec, c_side) -> None:
        self.spec = spec
        self._c = c_side

    on = property(lambda self: bool(self._c.on), doc="whether it has started")

    @property
    def detected_s(self) -> float | None:
        """Time from its start to the firmware's reaction, if it reacted."""
        return self._c.detected_s if self._c.detected else None

    @property
    def fault_code(self) -> str | None:
        return Fault(self._c.fault_code).name if self._c.detected else None

    @property
    def state_after(self) -> str | None:
        return State(self._c.state_after).name if self._c.detected else None


class Faults:
    """The faults of one walk, written into the engine's struct (`cosim.robot.m`), which applies
    them (sim/native/faults.c; its oracle: tests/oracle/faults.py): the plant's and the
    firmware's at their time, the inputs' as a filter between the sensors and the firmware.
    The link's (`uart`) act here, on the bytes the engine read, and the chain's wear at the
    heel strikes the tracker finds. Seeded: the same seed, the same faults."""

    def __init__(self, specs: tuple[FaultSpec, ...], cosim: Any, seed: int) -> None:
        if len(specs) > ML_MAX_FAULTS:
            raise UserError(f"{len(specs)} faults in one walk: the engine holds {ML_MAX_FAULTS}",
                            f"inject at most {ML_MAX_FAULTS} faults into a walk")
        self.cosim = cosim
        m = self._m = cosim.robot.m
        fs = m.faults
        self.items = [_Injected(spec, fs.item[i]) for i, spec in enumerate(specs)]
        fs.n = len(specs)
        fs.poll_steps = max(1, int(round(DETECT_POLL_S / cosim.dt_s)))
        fs.fault_none, fs.state_fault = int(Fault.NONE), int(State.FAULT)
        fs.adc_max_code = cosim.sensors.gyro.params.adc_max_code
        fs.supply_mpa = cosim.params.pneumatics.stage2_mpa
        fs.bounce_until_s[0] = fs.bounce_until_s[1] = -1.0
        for f in self.items:
            kind, a, cf = f.spec.kind, f.spec.args, f._c
            cf.kind, cf.at_s = FAULT_CODE[kind], f.spec.at_s
            cf.which = (FEET.index(a["foot"]) if "foot" in a else ENCODER_INDEX[a["encoder"]] if "encoder" in a
                        else VALVE_BITS[a["valve"]] if "valve" in a else 0)
            cf.value = (self.gyro_bias_codes(a["rad_s"]) if kind == "gyro-bias"
                        else next((float(a[k]) for k in ("hz", "ms", "p", "mpa_per_s", "j") if k in a), 0.0))
        # Switch bounce and encoder noise take their draws from blocks, which the engine reads;
        # the link's corruption draws per read, here. Each kind has a stream of its own when
        # several are in the walk, so no kind's draws depend on when another's come.
        self.bounce_levels, self.noise, self._uart_rng = fault_streams(specs, seed)
        for c_side, draws, need in self.draws(cosim.ticks_per_step):
            point(c_side, draws, need)

    def draws(self, ticks_per_step: int) -> list:
        """(C side, its stream's draws, a step's need) of each fault stream the engine reads."""
        fs, kinds = self._m.faults, [f.spec.kind for f in self.items]
        out = []
        if "switch-bounce" in kinds:
            out.append((fs.levels, self.bounce_levels, kinds.count("switch-bounce")))
        if "encoder-noise" in kinds:
            out.append((fs.noise, self.noise, kinds.count("encoder-noise") * ticks_per_step))
        return out

    def gyro_bias_codes(self, rad_s: float) -> float:
        """A gyro bias of rad_s in ADC codes."""
        g = self.cosim.sensors.gyro.params
        return rad_s * g.sensitivity_v_per_rad_s * (1 << g.adc_bits) / g.adc_vref_v

    def uart(self, data: bytes, t: float) -> bytes:
        """The UART bytes as the link delivers them."""
        return link(self.items, self._uart_rng, data)

    def on_heel_strike(self) -> None:
        """The chains' wear: their free play grows at every heel strike."""
        for f in self.items:
            if f.on and f.spec.kind == "chain-wear":
                chain = self._m.chain
                chain.half_slack_rad = chain.half_slack_rad + 0.5 * f.spec.args["rad_per_step"]

    def report(self) -> list[dict[str, Any]]:
        """Per fault: what, when, whether the firmware noticed and how it ended."""
        self.cosim.fw.refresh_status()
        out = self.cosim.fw.outputs()
        return [{"fault": f.spec.text, "kind": f.spec.kind, "at_s": f.spec.at_s,
                 "args": dict(f.spec.args), "injected": f.on,
                 "detected": f.detected_s is not None,
                 "time_to_detect_s": None if f.detected_s is None else round(f.detected_s, 4),
                 "fault_code": f.fault_code, "state_when_detected": f.state_after,
                 "firmware_state_end": out.state.name, "firmware_fault_end": out.fault.name,
                 "valves_end": self.cosim.fw.valves,
                 "safe_state_end": self.cosim.fw.valves == 0}
                for f in self.items]
