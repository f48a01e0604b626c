"""The ground-truth trace of a run: what the plant really did, one row per physics step.

The loop appends one raw tuple per step (pymunk's own angles and positions, read cheaply);
`TruthRecorder.columns()` turns them into the named columns of docs/sim.md, in the plant's
conventions (x forward, y up; absolute angles clockwise = forward positive; knee flexion >= 0).
`save_truth` / `load_truth` write and read `truth.npz`: one array per column, plus `_units`.
"""
from __future__ import annotations

import bisect
from pathlib import Path
from typing import Mapping

import numpy as np

from host.errors import UserError

# name: unit, meaning. The order is the file's order.
TRUTH_COLUMNS: dict[str, tuple[str, str]] = {
    "t_s": ("s", "simulated time at the end of the physics step"),
    "tick_ms": ("1", "firmware control ticks since reset at that instant (1 kHz)"),
    "hip_x_m": ("m", "hip axle, forward"),
    "hip_y_m": ("m", "hip axle, up"),
    "hip_height_m": ("m", "hip above the floor straight below it"),
    "body_angle_rad": ("rad", "upper-body pitch, 0 upright, forward positive"),
    "body_rate_rad_s": ("rad/s", "upper-body pitch rate, forward positive (what the gyro senses)"),
    "outer_leg_angle_rad": ("rad", "outer thigh, 0 hanging, forward positive (knee ahead of hip)"),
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

# Layout of the raw tuple the loop appends (pymunk angles: counter-clockwise).
RAW_FIELDS = (
    "t_s", "hip_x_m", "hip_y_m", "body_a", "body_w", "outer_a", "outer_w", "inner_a", "inner_w",
    "outer_shank_a", "inner_shank_a", "outer_foot_x_m", "outer_foot_y_m", "inner_foot_x_m",
    "inner_foot_y_m", "outer_force_n", "inner_force_n", "p_front_mpa", "p_back_mpa",
    "outer_latched", "inner_latched", "valves", "fw_valves", "inputs", "gyro_adc",
    "c_hip", "c_inner_knee", "c_outer_knee", "fw_state",
)


class FloorHeight:
    """The floor's height at x, interpolated on its polyline: a cheap scalar for the hot loop."""

    def __init__(self, x_m: tuple[float, ...], y_m: tuple[float, ...]) -> None:
        self._x = list(x_m)
        self._y = list(y_m)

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

    def __init__(self, floor_height: FloorHeight, encoder_origin: tuple[int, int, int],
                 control_tick_s: float) -> None:
        self.rows: list[tuple] = []
        self.append = self.rows.append           # the hot loop calls this directly
        self._floor = floor_height
        self._origin = encoder_origin
        self._tick_s = control_tick_s

    def __len__(self) -> int:
        return len(self.rows)

    def columns(self) -> dict[str, np.ndarray]:
        raw = np.array(self.rows, dtype=np.float64).reshape(-1, len(RAW_FIELDS))
        r = {name: raw[:, k] for k, name in enumerate(RAW_FIELDS)}
        fh = self._floor.many
        c: dict[str, np.ndarray] = {}
        c["t_s"] = r["t_s"]
        c["tick_ms"] = np.rint(r["t_s"] / self._tick_s).astype(np.int64)
        c["hip_x_m"], c["hip_y_m"] = r["hip_x_m"], r["hip_y_m"]
        c["hip_height_m"] = r["hip_y_m"] - fh(r["hip_x_m"])
        c["body_angle_rad"], c["body_rate_rad_s"] = -r["body_a"], -r["body_w"]
        c["outer_leg_angle_rad"], c["inner_leg_angle_rad"] = -r["outer_a"], -r["inner_a"]
        c["outer_leg_rate_rad_s"], c["inner_leg_rate_rad_s"] = -r["outer_w"], -r["inner_w"]
        c["interleg_rad"] = r["outer_a"] - r["inner_a"]
        c["outer_knee_rad"] = r["outer_a"] - r["outer_shank_a"]
        c["inner_knee_rad"] = r["inner_a"] - r["inner_shank_a"]
        for foot in ("outer", "inner"):
            c[f"{foot}_foot_x_m"] = r[f"{foot}_foot_x_m"]
            c[f"{foot}_foot_y_m"] = r[f"{foot}_foot_y_m"]
        for foot in ("outer", "inner"):
            c[f"{foot}_foot_height_m"] = r[f"{foot}_foot_y_m"] - fh(r[f"{foot}_foot_x_m"])
        c["outer_force_n"], c["inner_force_n"] = r["outer_force_n"], r["inner_force_n"]
        c["bisection_error_rad"] = 0.5 * (r["outer_a"] + r["inner_a"]) - r["body_a"]
        c["p_front_mpa"], c["p_back_mpa"] = r["p_front_mpa"], r["p_back_mpa"]
        for name in ("outer_latched", "inner_latched", "valves", "fw_valves", "inputs",
                     "gyro_adc", "fw_state"):
            c[name] = r[name].astype(np.int64)
        for k, name in enumerate(("enc_hip", "enc_inner_knee", "enc_outer_knee")):
            c[name] = r[("c_hip", "c_inner_knee", "c_outer_knee")[k]].astype(np.int64) - self._origin[k]
        return {name: c[name] for name in TRUTH_COLUMNS}


def save_truth(path: Path, columns: Mapping[str, np.ndarray]) -> None:
    units = np.array([f"{k}:{TRUTH_COLUMNS[k][0]}" for k in columns])
    np.savez_compressed(path, _units=units, **columns)


def load_truth(path: Path) -> dict[str, np.ndarray]:
    """Read a `truth.npz` written by `maxloop sim`: column name -> array."""
    try:
        with np.load(path) as data:
            return {k: data[k] for k in data.files if not k.startswith("_")}
    except (OSError, ValueError) as err:
        raise UserError(f"cannot read truth trace {path}: {err}",
                        "give the truth.npz of a maxloop sim run directory") from None
