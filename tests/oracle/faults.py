"""The oracle of the engine's faults (sim/native/faults.c): sim/loop/faults.py's Faults as the
Python loop applied them, step by step (`tick` before the sensors are read, `inputs` between
the sensors and the firmware), kept as the reference tests/test_native_parts.py and the oracle
walk (tests/oracle/walk.py) compare the engine with. What each fault does: sim/loop/faults.py.
"""
from __future__ import annotations

import dataclasses
from typing import Any

from maxloop.firmware.firmware import Fault, State
from maxloop.sim.loop.faults import (DETECT_POLL_S, ENCODER_INDEX, FOOT_BITS, VALVE_BITS, FaultSpec,
                                     fault_streams, link)
from maxloop.sim.loop.faults import Faults as _ProductFaults
from oracle.blocks import Draws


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
        self.bounce_levels, self.noise, self._uart_rng = fault_streams(specs, seed, Draws)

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
        """A gyro bias of rad_s in ADC codes (the product's conversion)."""
        return _ProductFaults.gyro_bias_codes(self, rad_s)

    def uart(self, data: bytes, t: float) -> bytes:
        """The UART bytes as the link delivers them (the product's link: it runs per read)."""
        return link(self.items, self._uart_rng, data)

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
