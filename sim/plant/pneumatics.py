"""Valves -> muscle pressures (first-order fill and vent) and knee-latch cylinders (delay).

Valve bits as in docs/architecture.md (FRONT, BACK, LATCH_OUTER, LATCH_INNER; the masks are
binding/signals.py's, re-exported here under their plant names).
An energised muscle valve fills its muscles towards the second-stage pressure (0.6 MPa); a
de-energised one vents them to the relief pressure (0.24 MPa). Both follow a first-order lag
with the fitted time constant. A latch cylinder follows every edge of its valve a fixed delay
later (sim/native/pneumatics.c; its oracle tests/oracle/latch_cylinder.py); pressurised = latch released.

For the gas account (sim/plant/gas.py) this module keeps, without per-step cost:
- `events`: a list of (t_s, kind, which) appended at every valve edge and cylinder stroke, with
  kind in "fill", "vent" (which = "front" / "back") and "latch_release", "latch_return"
  (which = "outer" / "inner");
- counters `fills_front`, `fills_back`, `latch_strokes_outer`, `latch_strokes_inner`;
- the state `p_front_mpa`, `p_back_mpa` at every step. The muscles' volumes depend on their
  contraction: `Robot.muscle_contractions()` gives it (sim/plant/muscle.py).
Pressures here are absolute MPa, as in the published figures.

The engine steps them (sim/native/pneumatics.c; its oracle: tests/oracle/pneumatics.py):
`Pneumatics` writes the parameters and the initial state into the engine's struct once and
reads the state back; `events` drains the engine's event buffer.
"""
from __future__ import annotations

import math

import numpy as np

from maxloop.firmware.signals import ALL_VALVES  # noqa: F401  (re-exported)
from maxloop.firmware.signals import VALVE_BACK as BACK
from maxloop.firmware.signals import VALVE_FRONT as FRONT
from maxloop.firmware.signals import VALVE_LATCH_INNER as LATCH_INNER
from maxloop.firmware.signals import VALVE_LATCH_OUTER as LATCH_OUTER
from maxloop.sim.plant.engine import EVENT_CAP, EVENT_KINDS, EVENT_WHICH, ffi, library, ref
from maxloop.sim.plant.params import MaxParams


class Pneumatics:
    """A view of the engine's pneumatics (the `ml_pneumatics` of the walk's struct `m`)."""

    def __init__(self, p: MaxParams, m, valves: int = 0, p_front_mpa: float | None = None,
                 p_back_mpa: float | None = None) -> None:
        self._m, self._c, self._lib = m, m.pn, library()   # the struct's owner kept with the view
        c_side = m.pn
        self.tau_s = p.muscle_fit.fill_time_constant_s
        c = c_side
        c.supply_mpa, c.relief_mpa = p.pneumatics.stage2_mpa, p.pneumatics.relief_mpa
        c.delay_s = p.latch.cylinder_delay_s
        c.valves = valves & ALL_VALVES
        # pressures as given (a launch state), else settled on the valves; cylinders settled
        c.target_front = c.supply_mpa if valves & FRONT else c.relief_mpa
        c.target_back = c.supply_mpa if valves & BACK else c.relief_mpa
        c.p_front_mpa = c.target_front if p_front_mpa is None else p_front_mpa
        c.p_back_mpa = c.target_back if p_back_mpa is None else p_back_mpa
        c.outer_cylinder_on, c.inner_cylinder_on = bool(valves & LATCH_OUTER), bool(valves & LATCH_INNER)
        c.outer_edges.pending = c.inner_edges.pending = 0   # no valve edge in flight to a cylinder
        self._dt_s = -1.0
        # the engine's event buffer, drained into `events` (I/O, not state)
        self._event_t, self._event_code = np.zeros(EVENT_CAP), np.zeros(EVENT_CAP, dtype=np.int64)
        c.event_t = ffi.cast("double *", self._event_t.ctypes.data)
        c.event_code = ffi.cast("int64_t *", self._event_code.ctypes.data)
        c.event_cap, c.events = EVENT_CAP, 0
        self._events: list[tuple[float, str, str]] = []

    def gain(self, dt_s: float) -> float:
        """The fraction of the way to its target a pressure goes in dt_s."""
        return 1.0 - math.exp(-dt_s / self.tau_s)

    def use_step(self, dt_s: float) -> None:
        """The engine's gain for a physics step of dt_s."""
        if dt_s != self._dt_s:
            self._dt_s = dt_s
            self._c.gain = self.gain(dt_s)

    def set_valves(self, valves: int, t_s: float) -> None:
        self._lib.ml_pneumatics_set_valves(ref(self._c), valves, t_s)

    def set_supply_mpa(self, supply_mpa: float) -> None:
        """The pressure the second stage can deliver now; open muscle valves fill towards it."""
        self._lib.ml_pneumatics_set_supply(ref(self._c), supply_mpa)

    def drain(self) -> None:
        """The engine's events since the last drain, onto `events`."""
        c = self._c
        if c.events:
            for t, code in zip(self._event_t[:c.events].tolist(), self._event_code[:c.events].tolist()):
                self._events.append((t, EVENT_KINDS[code >> 2], EVENT_WHICH[code & 3]))
            c.events = 0

    @property
    def room(self) -> int:
        """Events the engine's buffer can still take."""
        return self._c.event_cap - self._c.events

    @property
    def events(self) -> list[tuple[float, str, str]]:
        """(t_s, kind, which) of every valve edge and cylinder stroke so far."""
        self.drain()
        return self._events

    supply_mpa = property(lambda self: self._c.supply_mpa)
    relief_mpa = property(lambda self: self._c.relief_mpa)
    delay_s = property(lambda self: self._c.delay_s)
    valves = property(lambda self: int(self._c.valves))
    p_front_mpa = property(lambda self: self._c.p_front_mpa)
    p_back_mpa = property(lambda self: self._c.p_back_mpa)
    outer_cylinder_on = property(lambda self: bool(self._c.outer_cylinder_on))
    inner_cylinder_on = property(lambda self: bool(self._c.inner_cylinder_on))
    fills_front = property(lambda self: int(self._c.fills_front))
    fills_back = property(lambda self: int(self._c.fills_back))
    latch_strokes_outer = property(lambda self: int(self._c.latch_strokes_outer))
    latch_strokes_inner = property(lambda self: int(self._c.latch_strokes_inner))
