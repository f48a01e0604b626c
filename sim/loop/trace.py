"""The ground-truth trace of a run: what the plant really did, one row per physics step.

The loop appends one raw tuple per step (pymunk's own angles and positions, read cheaply);
`TruthRecorder.columns()` turns them into the named columns of docs/sim.md, in the plant's
conventions (x forward, y up; absolute angles clockwise = forward positive; knee flexion >= 0).
`save_truth` / `load_truth` write and read `truth.npz`: one array per column, plus `_units`.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np

from core.errors import UserError

if TYPE_CHECKING:
    from sim.plant.params import MaxParams

# name: unit, meaning. The order is the file's order.
TRUTH_COLUMNS: dict[str, tuple[str, str]] = {
    "t_s": ("s", "simulated time at the end of the physics step"),
    "tick_ms": ("1", "firmware control ticks since reset at that instant (1 kHz)"),
    "hip_x_m": ("m", "hip axle, forward"),
    "hip_y_m": ("m", "hip axle, up"),
    "hip_height_m": ("m", "hip above the floor straight below it"),
    "body_angle_rad": ("rad", "upper-body pitch, 0 upright, forward positive"),
    "body_rate_rad_s": ("rad/s", "upper-body pitch rate, forward positive (what the gyro senses)"),
    "outer_leg_angle_rad": ("rad", "outer thigh, 0 hanging, forward (clockwise) positive: + puts knee and foot behind the hip"),
    "inner_leg_angle_rad": ("rad", "inner thigh, same convention"),
    "outer_leg_rate_rad_s": ("rad/s", "outer thigh rate, forward positive"),
    "inner_leg_rate_rad_s": ("rad/s", "inner thigh rate, forward positive"),
    "interleg_rad": ("rad", "inner minus outer thigh angle (the hip encoder's angle)"),
    "outer_knee_rad": ("rad", "outer knee flexion, 0 straight (the outer knee encoders' angle)"),
    "inner_knee_rad": ("rad", "inner knee flexion, 0 straight (the inner knee encoder's angle)"),
    "outer_foot_x_m": ("m", "lowest point of the outer foot arc, forward"),
    "outer_foot_y_m": ("m", "its height in the world"),
    "inner_foot_x_m": ("m", "lowest point of the inner foot arc, forward"),
    "inner_foot_y_m": ("m", "its height in the world"),
    "outer_foot_height_m": ("m", "outer foot's lowest point above the floor below it"),
    "inner_foot_height_m": ("m", "inner foot's lowest point above the floor below it"),
    "outer_force_n": ("N", "outer foot's contact normal force on the floor"),
    "inner_force_n": ("N", "inner foot's contact normal force on the floor"),
    "bisection_error_rad": ("rad", "body pitch minus the bisector of the thighs, forward positive"),
    "p_front_mpa": ("MPa", "FRONT muscle pressure"),
    "p_back_mpa": ("MPa", "BACK muscle pressure"),
    "outer_latched": ("1", "1 while the outer knee latch holds"),
    "inner_latched": ("1", "1 while the inner knee latch holds"),
    "valves": ("1", "valve byte applied to the plant (bit0 FRONT, bit1 BACK, bit2 LATCH_OUTER, bit3 LATCH_INNER)"),
    "fw_valves": ("1", "valve byte the firmware put out (differs from `valves` only under a test mask or before launch)"),
    "inputs": ("1", "switch byte given to the firmware (bit0 OUTER, bit1 INNER, bit2 START)"),
    "gyro_adc": ("1", "gyro ADC code given to the firmware, 0..1023"),
    "enc_hip": ("count", "ideal hip encoder count since reset (what the firmware should count)"),
    "enc_inner_knee": ("count", "ideal inner knee encoder count since reset"),
    "enc_outer_knee": ("count", "ideal outer knee count since reset (left and right outer knee encoders)"),
    "fw_state": ("1", "firmware controller state code (docs/telemetry.md)"),
}

# Columns observers add (Cosim observers' `truth_columns()`), when they are in the run.
OBSERVER_COLUMNS: dict[str, tuple[str, str]] = {
    # the gas observer (sim/plant/energy.py GasObserver, docs/gas.md)
    "co2_drawn_mg": ("mg", "CO2 drawn from the canister since the start, cumulative"),
    "exergy_j": ("J", "exergy of that gas (isothermal, delivered -> relief pressure), cumulative"),
    "muscle_work_j": ("J", "net mechanical work of the muscles, cumulative"),
    "supply_mpa": ("MPa", "pressure the second stage delivers (0.6 until the canister fails)"),
}

# Layout of the raw tuple the loop appends: the joint angles the encoders saw, pymunk's own
# (counter-clockwise) body and outer-thigh angles, the rates, the knee axles' positions.
RAW_FIELDS = (
    "t_s", "hip_x_m", "hip_y_m", "hip_a", "inner_knee_a", "outer_knee_a", "body_a", "outer_a",
    "body_rate", "outer_w", "inner_w", "outer_knee_x", "outer_knee_y", "inner_knee_x",
    "inner_knee_y", "outer_force_n", "inner_force_n", "p_front_mpa", "p_back_mpa",
    "outer_latched", "inner_latched", "valves", "fw_valves", "inputs", "gyro_adc",
    "c_hip", "c_inner_knee", "c_outer_knee", "fw_state",
)


@dataclass(frozen=True)
class FootGeometry:
    """Where a foot's arc sits on its shank (docs/plant.md): a circle of `radius_m` centred at
    shank-local (forward_offset, -(shank length - radius)) from the knee, of which the foot is
    the arc within `half_angle_rad` of straight down the shank."""

    centre_x_m: float
    centre_y_m: float
    radius_m: float
    half_angle_rad: float

    @classmethod
    def of(cls, params: "MaxParams") -> "FootGeometry":
        return cls(params.foot.forward_offset_m, -(params.shank.length_m - params.foot.radius_m),
                   params.foot.radius_m, params.foot_arc.half_angle_rad)

    def lowest_points(self, knee_x: np.ndarray, knee_y: np.ndarray,
                      shank_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of the lowest point of the arc, from the knee and pymunk shank angle:
        the point straight below the centre, or the arc's end when that is off the arc."""
        c, s = np.cos(shank_a), np.sin(shank_a)
        cx = knee_x + c * self.centre_x_m - s * self.centre_y_m
        cy = knee_y + s * self.centre_x_m + c * self.centre_y_m
        down = -0.5 * np.pi
        w = shank_a + np.clip(down - shank_a, down - self.half_angle_rad, down + self.half_angle_rad)
        return cx + self.radius_m * np.cos(w), cy + self.radius_m * np.sin(w)


class FloorHeight:
    """The floor's height at x, interpolated on its polyline: a cheap scalar for the hot loop."""

    def __init__(self, x_m: tuple[float, ...], y_m: tuple[float, ...]) -> None:
        self._x = list(x_m)
        self._y = list(y_m)
        flat = all(y == self._y[0] for y in self._y)
        # `height(x)`: the hot loop's call; a level floor needs no search
        self.height = (lambda x, h=self._y[0]: h) if flat else self.__call__

    def __call__(self, x: float) -> float:
        xs, ys = self._x, self._y
        j = bisect.bisect_right(xs, x)
        if j <= 0:
            return ys[0]
        if j >= len(xs):
            return ys[-1]
        x0, x1 = xs[j - 1], xs[j]
        return ys[j - 1] + (ys[j] - ys[j - 1]) * (x - x0) / (x1 - x0)

    def many(self, x: np.ndarray) -> np.ndarray:
        return np.interp(x, self._x, self._y)


class TruthRecorder:
    """Collects one raw tuple per physics step; converts to named columns at the end."""

    def __init__(self, floor_height: FloorHeight, feet: FootGeometry,
                 encoder_origin: tuple[int, int, int], control_tick_s: float) -> None:
        self.rows: list[tuple] = []
        self.append = self.rows.append           # the hot loop calls this directly
        self._floor = floor_height
        self._feet = feet
        self._origin = encoder_origin
        self._tick_s = control_tick_s

    def __len__(self) -> int:
        return len(self.rows)

    def columns(self) -> dict[str, np.ndarray]:
        raw = np.array(self.rows, dtype=np.float64).reshape(-1, len(RAW_FIELDS))
        r = {name: raw[:, k] for k, name in enumerate(RAW_FIELDS)}
        fh = self._floor.many
        # pymunk angles (counter-clockwise) of every link from what was recorded
        body_a, outer_a = r["body_a"], r["outer_a"]
        inner_a = outer_a - r["hip_a"]                       # hip angle = outer - inner
        outer_shank_a = outer_a - r["outer_knee_a"]           # knee flexion = thigh - shank
        inner_shank_a = inner_a - r["inner_knee_a"]
        c: dict[str, np.ndarray] = {}
        c["t_s"] = r["t_s"]
        c["tick_ms"] = np.rint(r["t_s"] / self._tick_s).astype(np.int64)
        c["hip_x_m"], c["hip_y_m"] = r["hip_x_m"], r["hip_y_m"]
        c["hip_height_m"] = r["hip_y_m"] - fh(r["hip_x_m"])
        c["body_angle_rad"], c["body_rate_rad_s"] = -body_a, r["body_rate"]
        c["outer_leg_angle_rad"], c["inner_leg_angle_rad"] = -outer_a, -inner_a
        c["outer_leg_rate_rad_s"], c["inner_leg_rate_rad_s"] = -r["outer_w"], -r["inner_w"]
        c["interleg_rad"] = r["hip_a"]
        c["outer_knee_rad"], c["inner_knee_rad"] = r["outer_knee_a"], r["inner_knee_a"]
        for foot, shank_a in (("outer", outer_shank_a), ("inner", inner_shank_a)):
            c[f"{foot}_foot_x_m"], c[f"{foot}_foot_y_m"] = self._feet.lowest_points(
                r[f"{foot}_knee_x"], r[f"{foot}_knee_y"], shank_a)
        for foot in ("outer", "inner"):
            c[f"{foot}_foot_height_m"] = c[f"{foot}_foot_y_m"] - fh(c[f"{foot}_foot_x_m"])
        c["outer_force_n"], c["inner_force_n"] = r["outer_force_n"], r["inner_force_n"]
        c["bisection_error_rad"] = 0.5 * (outer_a + inner_a) - body_a
        c["p_front_mpa"], c["p_back_mpa"] = r["p_front_mpa"], r["p_back_mpa"]
        for name in ("outer_latched", "inner_latched", "valves", "fw_valves", "inputs",
                     "gyro_adc", "fw_state"):
            c[name] = r[name].astype(np.int64)
        for k, name in enumerate(("enc_hip", "enc_inner_knee", "enc_outer_knee")):
            c[name] = r[("c_hip", "c_inner_knee", "c_outer_knee")[k]].astype(np.int64) - self._origin[k]
        return {name: c[name] for name in TRUTH_COLUMNS}


def save_truth(path: Path, columns: Mapping[str, np.ndarray]) -> None:
    known = {**TRUTH_COLUMNS, **OBSERVER_COLUMNS}
    units = np.array([f"{k}:{known[k][0]}" for k in columns])
    np.savez_compressed(path, _units=units, **columns)


def load_truth(path: Path) -> dict[str, np.ndarray]:
    """Read a `truth.npz` written by `maxloop sim`: column name -> array."""
    try:
        with np.load(path) as data:
            return {k: data[k] for k in data.files if not k.startswith("_")}
    except (OSError, ValueError) as err:
        raise UserError(f"cannot read truth trace {path}: {err}",
                        "give the truth.npz of a maxloop sim run directory") from None
