"""maxloop: firmware-in-the-loop testbed for Max, a passive dynamic walker with a bisecting hip.

One import name for the project's Python. The folders stay where the design puts them and the
build maps them into this package (meson.build):

    maxloop.core       core/      errors, the parameter-file reader
    maxloop.firmware   binding/   the firmware library's binding (host build and PIC image)
    maxloop.sim        sim/       the plant, the co-simulation loop, the studies
    maxloop.host       host/      the PC side: telemetry, link, reports, the command line

This module is the public API (docs/api.md): one closed-loop walk in one call, and the check
of its outcome; the pytest plugin (`maxloop.pytest_plugin`: fixtures `walk`, `baseline_walk`,
`maxloop_firmware`) is built on it.

    import maxloop
    w = maxloop.walk(seconds=20, floor="step:3:-0.003")
    w.fell, w.steps, w.summary["speed_m_s"]
    maxloop.assert_walk(w, "speed_m_s>=0.38")     # AssertionError naming the fall or the requirement

`walk()` runs what `maxloop sim` runs (the same length rule, host/study_options.py
`walk_length`; the same firmware choice, gas account, summary and gate: host/walk_summary.py,
the sim command's `gate_run`), without the run directory, the plots and the progress bar.
The plant and loop load when first used (inside the functions; `maxloop.Floor` too), so
`import maxloop` stays light.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Iterable

from maxloop.core.errors import UserError



@dataclass(frozen=True)
class Walk:
    """One walk's outcome. `summary` is the dict `maxloop sim` writes as summary.json (its gate
    section: the default gate, no fall, no requirement) and `--require` reads."""

    summary: dict[str, Any]
    result: Any                 # the loop's RunResult (sim/loop/cosim.py): truth, uart, gait, meta
    firmware: Any               # the FirmwareChoice walked (host/fwrev.py): library and origin

    @property
    def fell(self) -> bool:
        return bool(self.summary["fell"])

    @property
    def steps(self) -> int:
        """Complete steps walked."""
        return int(self.summary["steps"])

    @property
    def truth(self) -> dict:
        """The plant's trace, column name -> array (docs/sim.md, truth/)."""
        return self.result.truth

    @property
    def uart(self) -> bytes:
        """The firmware's telemetry bytes (telemetry.bin; host/telemetry.py decodes them)."""
        return self.result.uart

    @property
    def fall(self) -> str | None:
        """How the walk fell: kind, time and step, or None."""
        s = self.summary
        if not s["fell"]:
            return None
        return (f"fell ({s['fall_kind']}) at {s['fall_time_s']:.2f} s simulated, in step "
                f"{s['steps'] + 1} (after {s['steps']} complete steps)")

    def gate(self, *requirements: str, allow_fall: bool = False):
        """The gate of `maxloop sim --require ... [--allow-fall]` on this walk (host/gate.py
        `Gate`); a requirement on a key the summary lacks is a UserError."""
        from maxloop.host.commands.sim import gate_run
        from maxloop.host.gate import parse_requirements
        gate, error = gate_run(dict(self.summary), parse_requirements(requirements), allow_fall)
        if error is not None:
            raise error
        return gate


def walk(seconds: float | None = None, steps: int | None = None, seed: int = 0,
         params: str | os.PathLike[str] | None = None, floor: Any = None, spread: bool = True,
         launch: str | None = None, inject: Iterable[Any] | str = (), target: str = "host",
         firmware: str | os.PathLike[str] | None = None) -> Walk:
    """Walk the robot in closed loop with the firmware and return the outcome.

    seconds / steps: the length (with steps only, room for them: host/walk_summary.py; neither:
    60 s). seed: sensor noise and the robot's spread. params: a parameter file (default the
    package's sim/config/max.toml). floor: a floor spec as --floor takes it ("step:3:-0.003") or
    a `maxloop.Floor`. spread: False walks the robot without its spread (sim/loop/spread.py).
    launch: "push" (default) or "standing". inject: fault specs as --inject takes them.
    target: "host" (the firmware's host library) or "pic" (the PIC image in gpsim: needs make
    firmware pil in a checkout). firmware: a host library file, a source tree (built once), or
    a git revision (built once, as --firmware-rev); default the package's own library.
    """
    from maxloop.firmware.pic import firmware_for
    from maxloop.host.commands.sim import gate_run
    from maxloop.host.fwrev import firmware_from
    from maxloop.host.study_options import walk_length
    from maxloop.host.walk_summary import walk_summary
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.loop.faults import parse_fault
    from maxloop.sim.loop.spread import SOURCES
    from maxloop.sim.plant.energy import GasObserver
    from maxloop.sim.plant.floor import Floor
    from maxloop.sim.plant.params import load_params

    _check_types(seconds, steps, seed)
    if target not in ("host", "pic"):
        raise UserError(f"walk(target={target!r}) is no firmware target", 'give target="host" or "pic"')
    if launch not in (None, "push", "standing"):
        raise UserError(f"walk(launch={launch!r}) is no launch", 'give launch="push" or "standing"')
    if target == "pic" and firmware is not None:
        raise UserError("walk(firmware=...) names a host library; target='pic' runs the PIC image",
                        "give one of them")
    the_params = load_params(params)
    max_s, _ = walk_length(SimpleNamespace(seconds=seconds, steps=steps),
                           the_params.gait.step_frequency_hz)     # the length rule of every command
    loop = load_loop_config(params).without_spread(() if spread else SOURCES)
    the_floor = floor if isinstance(floor, Floor) else Floor.parse(
        "level" if floor is None else floor, "walk(floor=...)")
    faults = tuple(parse_fault(f) if isinstance(f, str) else f
                   for f in ((inject,) if isinstance(inject, str) else inject))
    choice = firmware_from(firmware) if target == "host" else None
    fw = firmware_for(target, str(choice.library) if choice is not None else None)
    cosim = Cosim(the_params, loop, seed=seed, launch=launch or "push", floor=the_floor,
                  firmware=fw, observers=[GasObserver()], faults=faults)
    if target == "pic":
        fw.start_timing()          # summary.json's pic_timing, as maxloop sim --target pic
    result = cosim.run(max_time_s=max_s, max_steps=steps)
    summary = walk_summary(result, the_params, target, fw)
    gate_run(summary, [], False)          # summary.json's gate section, as maxloop sim writes it
    return Walk(summary, result, choice)


def _check_types(seconds: float | None, steps: int | None, seed: int) -> None:
    """The arguments' types; their ranges are walk_length's (the commands' own messages)."""
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int)):
        raise UserError(f"walk(steps={steps!r}) is not a number of steps", "give an integer")
    if seconds is not None and (isinstance(seconds, bool) or not isinstance(seconds, (int, float))
                                or math.isinf(seconds)):
        raise UserError(f"walk(seconds={seconds!r}) is not a duration", "give a number of seconds")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise UserError(f"walk(seed={seed!r}) is not a seed", "give an integer of 0 or more")


def assert_walk(w: Walk, *requirements: str, allow_fall: bool = False) -> None:
    """Assert that walk `w` did not fall (unless `allow_fall`) and meets each requirement
    (NAME OP NUMBER on a summary key, as --require: "speed_m_s>=0.38"). The AssertionError
    names the fall (kind, time, step) or each requirement that failed, with its value."""
    __tracebackhide__ = True       # pytest shows the caller's line, not this helper's
    gate = w.gate(*requirements, allow_fall=allow_fall)
    if gate.passed:
        return
    lines = []
    for check in gate.failures:
        if check.what.startswith("no fall"):
            lines.append(f"the walk {w.fall}")
        else:
            lines.append(f"requirement {check.what} failed: {check.why}")
    s = w.summary
    lines.append(f"(floor {s['floor']}, seed {s['seed']}, {s['steps']} steps, "
                 f"{s['simulated_s']:g} s simulated, firmware {_label(w)})")
    raise AssertionError("\n".join(lines))


def _label(w: Walk) -> str:
    return w.firmware.label if w.firmware is not None else "the PIC image"


__all__ = ["Walk", "walk", "assert_walk"]


__all__ = ["walk", "Walk", "assert_walk", "Floor"]


def __getattr__(name: str) -> Any:
    if name == "Floor":         # the floor of sim/plant/floor.py, loaded when first asked for
        from maxloop.sim.plant.floor import Floor
        return Floor
    raise AttributeError(f"module 'maxloop' has no attribute {name!r}")
