"""The end-state section of the walker's stride map, and walks that start on it.

The study analyses robustness on the end states of a step, just before heel strike: the
interleg angle φ, the body's rate ψ̇ and the stance leg's rate ξ̇ (with the bisecting hip the
swing leg's rate follows: 2ψ̇ − ξ̇). The testbed's section is the moment the **swing foot,
coming down for its heel strike, passes `SECTION_HEIGHT_M` above the floor** (3 mm, about
10 ms before the strike). Why not the strike itself: a walk started there has to give the
firmware time to launch (START debounced, 5 ms) before the heel strike it must answer, and
a section a few milliseconds early is one on which a start state and the walk's later
crossings are read the same way. The study's "just before heel strike" figures are the
tracker's end states (sim/loop/gait.py); both are recorded.

The section is at the OUTER foot's heel strikes (the inner leg in stance, FRONT high since
the last inner strike): the firmware's launch (docs/firmware.md, "Launch") then does what a
walking controller does in that step (FRONT on, BACK off), so a start on the section is the
walk in progress. The launch also pulses LATCH_OUTER for `latch_pulse_ms`, releasing the
coming stance knee's latch for its first ~50 ms; the walk from the fixed point returns to it
(tests/test_basin.py), so the pulse does not take the start off the cycle.

`start_state` builds the plant's `InitialState` from (φ, ψ̇, ξ̇) with `sim.loop.launch`'s
geometry: both legs straight and latched, the stance foot rolling at x = 0, the body on the
bisector, the legs split so that the swing foot's lowest point is at the section height.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from maxloop.core.errors import UserError

SECTION_HEIGHT_M = 0.003
SECTION_FOOT = "outer"          # the swing foot whose heel strikes are the section
STANCE_FOOT = "inner"
VALVES_FRONT = 1                # FRONT high (the inner heel strike's action), no latch pulse
END_STATE_KEYS = ("interleg_rad", "body_rate_rad_s", "stance_rate_rad_s")


@dataclass(frozen=True)
class EndState:
    """A point of the section: interleg angle (stance minus swing thigh, rad), body rate and
    stance-leg rate (rad/s, forward positive); the muscle pressures at that instant (MPa)."""

    interleg_rad: float
    body_rate_rad_s: float
    stance_rate_rad_s: float
    p_front_mpa: float = 0.599
    p_back_mpa: float = 0.241

    @property
    def swing_rate_rad_s(self) -> float:
        return 2.0 * self.body_rate_rad_s - self.stance_rate_rad_s

    @property
    def interleg_rate_rad_s(self) -> float:
        return self.stance_rate_rad_s - self.swing_rate_rad_s

    def vector(self) -> np.ndarray:
        return np.array([self.interleg_rad, self.body_rate_rad_s, self.stance_rate_rad_s])

    def with_vector(self, v) -> "EndState":
        return replace(self, interleg_rad=float(v[0]), body_rate_rad_s=float(v[1]),
                       stance_rate_rad_s=float(v[2]))

    def as_dict(self) -> dict[str, float]:
        return {"interleg_rad": self.interleg_rad, "body_rate_rad_s": self.body_rate_rad_s,
                "stance_rate_rad_s": self.stance_rate_rad_s,
                "interleg_rate_rad_s": self.interleg_rate_rad_s,
                "p_front_mpa": self.p_front_mpa, "p_back_mpa": self.p_back_mpa}


def _foot_centre_y(params, forward_angle_rad: float) -> float:
    """Height of a straight leg's foot-arc centre below the hip (m, negative)."""
    length = params.thigh.length_m + params.shank.length_m - params.foot.radius_m
    th = -forward_angle_rad                      # pymunk's counter-clockwise angle
    return math.sin(th) * params.foot.forward_offset_m - math.cos(th) * length


def leg_angles(params, interleg_rad: float, height_m: float = SECTION_HEIGHT_M) -> tuple[float, float]:
    """(stance, swing) thigh angles, forward positive, that put the swing foot `height_m`
    above a level floor on which the stance foot stands, `interleg_rad` apart."""
    if not 0.05 < interleg_rad < 1.5:
        raise UserError(f"interleg angle {interleg_rad:.3f} rad is not an end state of a step",
                        "give an interleg angle between 0.05 and 1.5 rad")

    def gap(shift: float) -> float:
        st, sw = interleg_rad / 2 + shift, -interleg_rad / 2 + shift
        return _foot_centre_y(params, sw) - _foot_centre_y(params, st) - height_m

    lo, hi = -0.3, 0.3          # gap falls as the shift tilts the swing leg up and the stance leg back
    if gap(lo) < 0 or gap(hi) > 0:
        raise UserError(f"no leg split puts the swing foot {height_m * 1e3:.1f} mm up at "
                        f"interleg {interleg_rad:.3f} rad", "give a larger interleg angle")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
    shift = 0.5 * (lo + hi)
    return interleg_rad / 2 + shift, -interleg_rad / 2 + shift


def start_state(params, end: EndState):
    """The plant's InitialState on the section at `end` (sim/plant/state.py)."""
    from maxloop.sim.loop.launch import state_from_launch
    from maxloop.sim.plant.params import LaunchParams

    stance, swing = leg_angles(params, end.interleg_rad)
    lp = LaunchParams(stance=STANCE_FOOT, stance_leg_angle_rad=stance, swing_leg_angle_rad=swing,
                      stance_leg_rate_rad_s=end.stance_rate_rad_s,
                      swing_leg_rate_rad_s=end.swing_rate_rad_s,
                      swing_knee_flexion_rad=0.0, swing_knee_rate_rad_s=0.0,
                      valves=VALVES_FRONT, p_front_mpa=end.p_front_mpa, p_back_mpa=end.p_back_mpa)
    return state_from_launch(params, lp, "end_state")


END_STATE_LAUNCH = "end-state:"     # `maxloop sim --launch end-state:PHI,PHIDOT,PSIDOT`
END_STATE_FORM = ("end-state:PHI,PHIDOT,PSIDOT: the interleg angle (rad, 0.05..1.5), its rate and "
                  "the body rate (rad/s), e.g. end-state:0.55,-1.15,1.03")
END_STATE_FIX = "give --launch " + END_STATE_FORM


def parse_end_state_launch(text: str) -> EndState | None:
    """`end-state:PHI,PHIDOT,PSIDOT` (the study's end state: interleg angle, interleg rate, body
    rate) as an EndState, its stance-leg rate ψ̇ + φ̇/2; None for any other launch name."""
    if not text.startswith(END_STATE_LAUNCH):
        return None
    parts = text[len(END_STATE_LAUNCH):].split(",")
    try:
        phi, phi_rate, body_rate = (float(v) for v in parts)
    except ValueError:
        raise UserError(f"--launch {text}: not three numbers PHI,PHIDOT,PSIDOT", END_STATE_FIX) from None
    if not all(math.isfinite(v) for v in (phi, phi_rate, body_rate)):
        raise UserError(f"--launch {text}: every figure must be finite", END_STATE_FIX)
    if not 0.05 < phi < 1.5:
        raise UserError(f"--launch {text}: interleg angle {phi:g} rad is not an end state of a step",
                        END_STATE_FIX)
    if abs(phi_rate) > 10.0 or abs(body_rate) > 10.0:
        raise UserError(f"--launch {text}: rates beyond 10 rad/s are no walking robot's", END_STATE_FIX)
    return EndState(phi, body_rate, body_rate + 0.5 * phi_rate)


def end_state_cosim_kw(params, end: EndState) -> dict[str, Any]:
    """The Cosim arguments of a walk started on the section at `end`: its initial state and
    the launch's LATCH_OUTER pulse masked (module text); `launch_in_progress` lifts the mask."""
    from maxloop.sim.plant.pneumatics import ALL_VALVES, LATCH_OUTER
    return {"initial": start_state(params, end), "valve_mask": ALL_VALVES & ~LATCH_OUTER}


def launch_in_progress(c) -> None:
    """Walk a cosim made with `end_state_cosim_kw` through the firmware's launch (START
    debounced, its delay, the latch pulse), then give it every valve: the walk in progress."""
    from maxloop.sim.plant.pneumatics import ALL_VALVES
    fwp = c.fw.params
    c.run(max_time_s=(fwp.debounce_ms + fwp.launch_delay_ms + fwp.latch_pulse_ms + 5) * 1e-3)
    c.valves.mask = ALL_VALVES


def walk_in_progress(doc: Mapping[str, Any], source: str, end: EndState, target: str = "host",
                     **cosim_kw: Any):
    """The closed loop started on the section at `end`, its firmware launched: the walk in
    progress. `cosim_kw` go to the Cosim (seed, floor, faults); `target` "pic" walks the PIC
    image (this process's one processor, binding/pic.py). Returns the Cosim, ready for its
    next `run`."""
    from maxloop.sim.plant.params import params_from_mapping
    from maxloop.sim.studies.sweep import cosim_at

    if target != "host":
        from maxloop.firmware.pic import firmware_for
        cosim_kw["firmware"] = firmware_for(target)
    c = cosim_at(doc, source, {}, **end_state_cosim_kw(params_from_mapping(doc, source), end), **cosim_kw)
    launch_in_progress(c)
    return c


def section_crossings(truth: Mapping[str, np.ndarray], heel_strikes, since_index: int = 0,
                      height_m: float = SECTION_HEIGHT_M) -> list[EndState]:
    """The walk's states on the section: for every heel strike of SECTION_FOOT after trace row
    `since_index`, the last row before it with the swing foot at least `height_m` up."""
    out = []
    h = truth[f"{SECTION_FOOT}_foot_height_m"]
    for strike in heel_strikes:
        if strike.foot != SECTION_FOOT or strike.index <= since_index:
            continue
        j = strike.index - 1
        while j > since_index and h[j] < height_m:
            j -= 1
        if j <= since_index:
            continue
        out.append(EndState(
            float(truth[f"{STANCE_FOOT}_leg_angle_rad"][j] - truth[f"{SECTION_FOOT}_leg_angle_rad"][j]),
            float(truth["body_rate_rad_s"][j]), float(truth[f"{STANCE_FOOT}_leg_rate_rad_s"][j]),
            float(truth["p_front_mpa"][j]), float(truth["p_back_mpa"][j])))
    return out


def end_state_of(doc: Mapping[str, Any]) -> Mapping[str, float]:
    """The study's simulated end state (reference [end_state_sim]) from the parameter file."""
    return doc.get("end_state_sim", {})
