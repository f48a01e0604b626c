"""The ground-truth trace of a run: what the plant really did, one row per physics step.

The loop appends one raw tuple per step: the plant's own row (`Robot.truth_row()`, named by
`sim.plant.robot.TRUTH_ROW`: pymunk's angles, positions and rates, forces, pressures, latches)
and the loop's (valves, inputs, ADC code, ideal encoder counts, firmware state). Every
`CHUNK_ROWS` rows the recorder turns them into the named columns of docs/sim.md, in the
plant's conventions (x forward, y up; absolute angles clockwise = forward positive; knee
flexion >= 0), with the observers' columns beside them, and lets the raw rows go: memory does
not grow with the walk. The chunks stay in memory (`TruthRecorder(parts_dir=None)`, for
studies and tests) or are appended to one raw file per column under `parts_dir`
(`truth.parts/`, for `maxloop sim`): readable up to the last whole chunk after a crash or
Ctrl-C (`load_truth`), and turned into `truth.npz` one column at a time at the end.
`save_truth` / `load_truth` write and read `truth.npz`: one array per column, plus `_units`.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from maxloop.core.errors import UserError
from maxloop.sim.plant.blocks import Rows
from maxloop.sim.plant.floor import FloorHeight
from maxloop.sim.plant.geometry import FootGeometry, bisection_error_rad
from maxloop.sim.plant.robot import TRUTH_ROW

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

# The loop's part of a row, after the plant's TRUTH_ROW.
LOOP_ROW = ("valves", "fw_valves", "inputs", "gyro_adc", "c_hip", "c_inner_knee", "c_outer_knee",
            "fw_state")
RAW_FIELDS = TRUTH_ROW + LOOP_ROW
CHUNK_ROWS = 10_000         # 10 s of walking at 1 ms: ~3 MB of raw rows at a time
PARTS_DIR_NAME = "truth.parts"
_INT_COLUMNS = ("tick_ms", "outer_latched", "inner_latched", "valves", "fw_valves", "inputs",
                "gyro_adc", "fw_state", "enc_hip", "enc_inner_knee", "enc_outer_knee")


class TruthRecorder:
    """Collects one raw tuple per physics step (`append`, the hot loop's call) and turns them
    into named columns chunk by chunk (`flush`, every CHUNK_ROWS rows or when asked).

    `drains`: callables that return the columns an observer has gathered since their last
    call (one value per physics step, named in OBSERVER_COLUMNS), taken at every flush."""

    def __init__(self, floor_height: FloorHeight, feet: FootGeometry,
                 encoder_origin: tuple[int, int, int], control_tick_s: float, *,
                 parts_dir: Path | None = None,
                 drains: tuple[Callable[[], dict[str, np.ndarray]], ...] = ()) -> None:
        self._raw = Rows(len(RAW_FIELDS))       # raw rows since the last chunk
        self.append = self._raw.append           # the Python loop's call, one row a step
        self.append_block = self._raw.append_block   # the native loop's, whole blocks
        self._floor = floor_height
        self._feet = feet
        self._origin = encoder_origin
        self._tick_s = control_tick_s
        self._drains = drains
        self._flushed = 0
        self._memory: dict[str, list[np.ndarray]] = {}
        self._parts = _PartsWriter(parts_dir) if parts_dir is not None else None

    def __len__(self) -> int:
        return self._flushed + len(self._raw)

    @property
    def pending_rows(self) -> int:
        """Raw rows held since the last chunk."""
        return len(self._raw)

    def flush(self) -> None:
        """Turn the rows gathered so far into columns and store them."""
        if not len(self._raw):
            return
        raw = self._raw.take()
        n = len(raw)
        chunk = self._convert(raw)
        for drain in self._drains:
            for name, column in drain().items():
                if len(column) != n:
                    raise RuntimeError(f"observer column {name} has {len(column)} rows for {n}")
                chunk[name] = column
        self._flushed += n
        if self._parts is not None:
            self._parts.append(chunk)
        else:
            for name, column in chunk.items():
                self._memory.setdefault(name, []).append(column)

    def columns(self) -> Mapping[str, Any]:
        """Every column so far: numpy arrays (in memory), or columns read from the parts on
        access (on disk, `DiskColumns`)."""
        self.flush()
        if self._parts is not None:
            return DiskColumns(self._parts.directory)
        return {name: np.concatenate(chunks) for name, chunks in self._memory.items()}

    def _convert(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        r = {name: raw[:, k] for k, name in enumerate(RAW_FIELDS)}
        fh = self._floor.many
        body_a, outer_a, inner_a_read = r["body_a"], r["outer_thigh_a"], r["inner_thigh_a"]
        # the joint angles as the encoders saw them (sim/plant/robot.py joint_angles_rad), and
        # every link's angle back from them: the trace's figures are the sensors' geometry
        hip_a = outer_a - inner_a_read
        inner_knee_a = inner_a_read - r["inner_shank_a"]
        outer_knee_a = outer_a - r["outer_shank_a"]
        inner_a = outer_a - hip_a                            # hip angle = outer - inner
        outer_shank_a = outer_a - outer_knee_a                # knee flexion = thigh - shank
        inner_shank_a = inner_a - inner_knee_a
        c: dict[str, np.ndarray] = {}
        c["t_s"] = r["t_s"]
        c["tick_ms"] = np.rint(r["t_s"] / self._tick_s)
        c["hip_x_m"], c["hip_y_m"] = r["body_x"], r["body_y"]
        c["hip_height_m"] = r["body_y"] - fh(r["body_x"])
        c["body_angle_rad"], c["body_rate_rad_s"] = -body_a, -r["body_w"]
        c["outer_leg_angle_rad"], c["inner_leg_angle_rad"] = -outer_a, -inner_a
        c["outer_leg_rate_rad_s"], c["inner_leg_rate_rad_s"] = -r["outer_thigh_w"], -r["inner_thigh_w"]
        c["interleg_rad"] = hip_a
        c["outer_knee_rad"], c["inner_knee_rad"] = outer_knee_a, inner_knee_a
        for foot, shank_a in (("outer", outer_shank_a), ("inner", inner_shank_a)):
            c[f"{foot}_foot_x_m"], c[f"{foot}_foot_y_m"] = self._feet.lowest_points(
                r[f"{foot}_shank_x"], r[f"{foot}_shank_y"], shank_a)
        for foot in ("outer", "inner"):
            c[f"{foot}_foot_height_m"] = c[f"{foot}_foot_y_m"] - fh(c[f"{foot}_foot_x_m"])
        c["outer_force_n"], c["inner_force_n"] = r["outer_force_n"], r["inner_force_n"]
        c["bisection_error_rad"] = bisection_error_rad(body_a, outer_a, inner_a)
        c["p_front_mpa"], c["p_back_mpa"] = r["p_front_mpa"], r["p_back_mpa"]
        for name in ("outer_latched", "inner_latched", "valves", "fw_valves", "inputs",
                     "gyro_adc", "fw_state"):
            c[name] = r[name]
        for name, raw_name, origin in zip(("enc_hip", "enc_inner_knee", "enc_outer_knee"),
                                          ("c_hip", "c_inner_knee", "c_outer_knee"), self._origin):
            c[name] = r[raw_name].astype(np.int64) - origin
        for name in _INT_COLUMNS:
            c[name] = c[name].astype(np.int64)
        return {name: c[name] for name in TRUTH_COLUMNS}


class _PartsWriter:
    """One raw little-endian file per column under `directory`, appended chunk by chunk;
    `columns.json` names them with their dtype. Each chunk is written column after column and
    its files closed, so a crash leaves every column at least as long as the last whole chunk.
    A directory left by an earlier run is replaced."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        if directory.is_dir():
            for old in directory.iterdir():
                old.unlink()
        directory.mkdir(parents=True, exist_ok=True)
        self._started = False

    def append(self, chunk: Mapping[str, np.ndarray]) -> None:
        if not self._started:
            spec = {name: column.dtype.str for name, column in chunk.items()}
            (self.directory / "columns.json").write_text(json.dumps(spec, indent=1) + "\n")
            self._started = True
        for name, column in chunk.items():
            with open(self.directory / f"{name}.bin", "ab") as fh:
                fh.write(np.ascontiguousarray(column).tobytes())


class DiskColumn:
    """One column of a `truth.parts/` directory, read from its file by index or slice when
    asked (no mapping, no cache: a 34-minute walk's 2 million rows are never all in memory
    unless a caller asks for the whole column with `np.asarray`)."""

    def __init__(self, path: Path, dtype: np.dtype, rows: int) -> None:
        self.path, self.dtype, self.rows = path, dtype, rows

    def __len__(self) -> int:
        return self.rows

    def __getitem__(self, index: int | slice) -> Any:
        if isinstance(index, slice):
            start, stop, step = index.indices(self.rows)
            if step != 1:
                return self[start:stop][::step]
            return self._read(start, max(0, stop - start))
        i = int(index)
        if i < 0:
            i += self.rows
        if not 0 <= i < self.rows:
            raise IndexError(f"row {index} of {self.rows}")
        return self._read(i, 1)[0]

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        whole = self._read(0, self.rows)
        return whole if dtype is None else whole.astype(dtype)

    def _read(self, start: int, count: int) -> np.ndarray:
        return np.fromfile(self.path, dtype=self.dtype, count=count, offset=start * self.dtype.itemsize)


class DiskColumns(Mapping[str, Any]):
    """The columns of a `truth.parts/` directory (`DiskColumn` each). The length is that of
    the shortest column, i.e. the last whole chunk."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        try:
            spec = json.loads((directory / "columns.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise UserError(f"cannot read truth parts {directory}: {err}",
                            "give the truth.parts of a maxloop sim run directory") from None
        self._dtypes = {name: np.dtype(d) for name, d in spec.items()}
        sizes = [(directory / f"{n}.bin").stat().st_size // dt.itemsize
                 if (directory / f"{n}.bin").exists() else 0 for n, dt in self._dtypes.items()]
        self.rows = min(sizes) if sizes else 0

    def __getitem__(self, name: str) -> DiskColumn:
        return DiskColumn(self.directory / f"{name}.bin", self._dtypes[name], self.rows)

    def __iter__(self) -> Iterator[str]:
        return iter(self._dtypes)

    def __len__(self) -> int:
        return len(self._dtypes)


class NpzColumns(Mapping[str, np.ndarray]):
    """The columns of a written truth.npz, each decompressed when asked for (no cache)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        with np.load(self.path) as data:
            self._names = [k for k in data.files if not k.startswith("_")]

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._names:
            raise KeyError(name)
        with np.load(self.path) as data:
            return data[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def save_truth(path: Path, columns: Mapping[str, Any]) -> None:
    """Write truth.npz: the bytes `np.savez_compressed(path, _units=..., **columns)` writes,
    holding one column in memory at a time (a column of `DiskColumns` is read when written)."""
    known = {**TRUTH_COLUMNS, **OBSERVER_COLUMNS}
    units = np.array([f"{k}:{known[k][0]}" for k in columns])
    # numpy's own npz writer, member by member (numpy/lib/_npyio_impl.py _savez)
    with zipfile.ZipFile(path, mode="w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
        for name, get in [("_units", lambda: units)] + [(k, lambda k=k: columns[k]) for k in columns]:
            with zf.open(name + ".npy", "w", force_zip64=True) as fid:
                np.lib.format.write_array(fid, np.asanyarray(get()), allow_pickle=True)


def load_truth(path: Path) -> Mapping[str, np.ndarray]:
    """Read a `truth.npz` written by `maxloop sim` (column name -> array), or, where the run
    was cut short before it was written, the `truth.parts/` beside it up to its last chunk."""
    path = Path(path)
    parts = path.parent / PARTS_DIR_NAME if path.suffix == ".npz" else path
    if not path.exists() and parts.is_dir():
        cols = DiskColumns(parts)
        return {name: np.asarray(cols[name]) for name in cols}
    try:
        with np.load(path) as data:
            return {k: data[k] for k in data.files if not k.startswith("_")}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise UserError(f"cannot read truth trace {path}: {err}",
                        "give the truth.npz of a maxloop sim run directory") from None
