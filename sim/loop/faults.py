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

`Faults` is the loop's part that applies them; its `report()` says, per fault, when it was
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


class _Injected:
    """One fault's state in a walk."""

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.on = False
        self.detected_s: float | None = None
        self.fault_code: str | None = None
        self.state_after: str | None = None


class Faults:
    """The faults of one walk, applied where they act; `cosim` gives the plant, the
    firmware and the sensors. Seeded: the same seed, the same faults."""

    def __init__(self, specs: tuple[FaultSpec, ...], cosim: Any, seed: int) -> None:
        self.items = [_Injected(s) for s in specs]
        self.cosim = cosim
        self.force_on = self.force_off = 0           # valve bits forced open / shut
        self._poll_steps = max(1, int(round(DETECT_POLL_S / cosim.dt_s)))
        self._frozen_adc: int | None = None
        self._enc_level: dict[int, int] = {}         # encoder -> its frozen A/B pin levels
        self._enc_frozen: dict[int, bytes] = {}      # encoder -> pin-byte translation
        self._bounce_until: dict[str, float] = {}
        self._last_level: dict[str, int] = {}
        self._strikes = 0
        p = cosim.params.pneumatics
        self._supply_mpa = p.stage2_mpa
        # Switch bounce and encoder noise take their draws from blocks, which the engine reads
        # (sim/native/faults.c); the link's corruption draws per read, in Python. Each kind
        # has a stream of its own when several are in the walk, so no kind's draws depend on
        # when another's come.
        kinds = [k for k in DRAWING_KINDS if any(s.kind == k for s in specs)]
        rngs = {k: np.random.default_rng(np.random.SeedSequence(
            [seed, FAULT_STREAM] + ([DRAWING_KINDS.index(k) + 1] if len(kinds) > 1 else []))) for k in kinds}
        levels, noise = rngs.get("switch-bounce"), rngs.get("encoder-noise")
        self._uart_rng = rngs.get("uart-corrupt")
        self.bounce_levels = Draws(lambda n: levels.integers(2, size=n).astype(np.float64), DRAW_BLOCK)
        self.noise = Draws(lambda n: noise.random(n), DRAW_BLOCK)

    # ---- the loop's calls -----------------------------------------------------------------
    def tick(self, k: int, t: float) -> None:
        """Once a physics step, before the sensors are read: start faults that are due, act on
        the plant and the firmware, and watch for the firmware's reaction."""
        c = self.cosim
        for f in self.items:
            if not f.on and t >= f.spec.at_s:
                f.on = True
                self._start(f, t)
            if f.on:
                self._during(f, t)
        if k % self._poll_steps == 0:
            out = c.fw.outputs()
            for f in self.items:
                if f.on and f.detected_s is None and (out.fault != Fault.NONE or out.state == State.FAULT):
                    f.detected_s = t - f.spec.at_s
                    f.fault_code = out.fault.name
                    f.state_after = out.state.name

    def inputs(self, t: float, inputs: int, pins: bytes, adc: int) -> tuple[int, bytes, int]:
        """The firmware's inputs as the faults leave them."""
        for f in self.items:
            if not f.on:
                continue
            kind, a = f.spec.kind, f.spec.args
            if kind.startswith("switch-"):
                bit = FOOT_BITS[a["foot"]]
                if kind == "switch-stuck-open":
                    inputs &= ~bit
                elif kind == "switch-stuck-closed":
                    inputs |= bit
                elif kind == "switch-chatter":
                    half = ((t - f.spec.at_s) * 2.0 * a["hz"]) % 2.0 < 1.0
                    inputs = (inputs | bit) if half else (inputs & ~bit)
                else:                                        # bounce after every change
                    level = inputs & bit
                    if level != self._last_level.get(a["foot"], level):
                        self._bounce_until[a["foot"]] = t + a["ms"] * 1e-3
                    self._last_level[a["foot"]] = level
                    if t < self._bounce_until.get(a["foot"], -1.0):
                        inputs = (inputs | bit) if self.bounce_levels.take() else (inputs & ~bit)
            elif kind == "encoder-dead":
                i = ENCODER_INDEX[a["encoder"]]
                if i not in self._enc_level:             # the wire breaks: A/B keep their level
                    self._enc_level[i] = pins[0] & (3 << (2 * i))
                pins = pins.translate(self._frozen_pins(i))
            elif kind == "encoder-noise":
                i = ENCODER_INDEX[a["encoder"]]
                take, p = self.noise.take, a["p"]
                flips = [take() < p for _ in pins]
                if any(flips):
                    pins = bytes(b ^ (1 << (2 * i)) if fl else b for b, fl in zip(pins, flips))
            elif kind == "gyro-stuck":
                if self._frozen_adc is None:
                    self._frozen_adc = adc
                adc = self._frozen_adc
            elif kind == "gyro-bias":
                offset = self.gyro_bias_codes(a["rad_s"])
                adc = min(self.cosim.sensors.gyro.params.adc_max_code, max(0, int(round(adc + offset))))
            elif kind == "gyro-saturate":
                adc = self.cosim.sensors.gyro.params.adc_max_code
        return inputs, pins, adc

    def _frozen_pins(self, i: int) -> bytes:
        """The pin-byte translation that holds encoder i's A/B pins at their frozen levels."""
        if i not in self._enc_frozen:
            mask, level = 3 << (2 * i), self._enc_level[i]
            self._enc_frozen[i] = bytes((b & ~mask) | level for b in range(256))
        return self._enc_frozen[i]

    def gyro_bias_codes(self, rad_s: float) -> float:
        """A gyro bias of rad_s in ADC codes."""
        g = self.cosim.sensors.gyro.params
        return rad_s * g.sensitivity_v_per_rad_s * (1 << g.adc_bits) / g.adc_vref_v

    def uart(self, data: bytes, t: float) -> bytes:
        """The UART bytes as the link delivers them."""
        for f in self.items:
            if not f.on:
                continue
            if f.spec.kind == "uart-cut":
                return b""
            if f.spec.kind == "uart-corrupt" and data:
                hit = self._uart_rng.random(len(data)) < f.spec.args["p"]
                if hit.any():
                    bits = self._uart_rng.integers(0, 8, len(data))
                    data = bytes(b ^ (1 << int(n)) if h else b for b, h, n in zip(data, hit, bits))
        return data

    def on_heel_strike(self) -> None:
        for f in self.items:
            if f.on and f.spec.kind == "chain-wear":
                robot = self.cosim.robot
                robot.chain = dataclasses.replace(
                    robot.chain, half_slack_rad=robot.chain.half_slack_rad + 0.5 * f.spec.args["rad_per_step"])

    # ---- what each fault does when it starts and while it lasts -----------------------------
    def _start(self, f: _Injected, t: float) -> None:
        c, kind, a = self.cosim, f.spec.kind, f.spec.args
        if kind == "valve-stuck-open":
            self.force_on |= VALVE_BITS[a["valve"]]
        elif kind == "valve-stuck-shut":
            self.force_off |= VALVE_BITS[a["valve"]]
        elif kind == "push":
            body = c.robot.body
            body.apply_impulse_at_world_point((a["j"], 0.0), body.local_to_world(body.center_of_gravity))
            c.robot.sync()
        elif kind == "brownout":
            c.fw.reset()
        if kind.startswith("valve-"):
            c.valves.force(self.force_on, self.force_off)

    def _during(self, f: _Injected, t: float) -> None:
        kind, pn = f.spec.kind, self.cosim.robot.pneumatics
        if kind == "canister-empty":
            pn.set_supply_mpa(0.0)
        elif kind == "supply-drift":
            pn.set_supply_mpa(max(0.0, self._supply_mpa + f.spec.args["mpa_per_s"] * (t - f.spec.at_s)))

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
