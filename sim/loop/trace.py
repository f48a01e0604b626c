"""The ground-truth trace of a run: what the plant really did, one row per physics step.

The loop appends one raw tuple per step: the plant's own row (`Robot.truth_row()`, named by
`sim.plant.robot.TRUTH_ROW`: pymunk's angles, positions and rates, forces, pressures, latches)
and the loop's (valves, inputs, ADC code, ideal encoder counts, firmware state). Every
`CHUNK_ROWS` rows the recorder turns them into the named columns of docs/sim.md, in the
plant's conventions (x forward, y up; absolute angles clockwise = forward positive; knee
flexion >= 0), with the observers' columns beside them, and lets the raw rows go: memory does
not grow with the walk. The chunks stay in memory (`TruthRecorder(parts_dir=None)`, for
studies and tests) or stream to the run's final file as the walk goes (`truth/`, for `maxloop
sim`): one .npy per column whose header follows each chunk, readable up to the last whole chunk
after a crash, a kill or a full disk, with nothing left to write at the end (docs/sim.md).
`load_truth` reads it (and the truth.npz of older runs); `save_truth` writes one from columns.
"""
from __future__ import annotations

import json
import os
import time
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
FLUSH_WALL_S = 0.5          # and a streamed chunk at least this often by the wall clock
_INT_COLUMNS = ("tick_ms", "outer_latched", "inner_latched", "valves", "fw_valves", "inputs",
                "gyro_adc", "fw_state", "enc_hip", "enc_inner_knee", "enc_outer_knee")


class TruthRecorder:
    """Collects one raw tuple per physics step (`append`, the hot loop's call) and turns them
    into named columns chunk by chunk (`flush`, every CHUNK_ROWS rows or when asked).

    `drains`: callables that return the columns an observer has gathered since their last
    call (one value per physics step, named in OBSERVER_COLUMNS), taken at every flush;
    `on_chunk`: called after every flush (the loop streams its UART bytes there)."""

    def __init__(self, floor_height: FloorHeight, feet: FootGeometry,
                 encoder_origin: tuple[int, int, int], control_tick_s: float, *,
                 parts_dir: Path | None = None,
                 drains: tuple[Callable[[], dict[str, np.ndarray]], ...] = (),
                 on_chunk: Callable[[], None] | None = None) -> None:
        self._raw = Rows(len(RAW_FIELDS))       # raw rows since the last chunk
        self.append = self._raw.append           # one row at a time (the oracle walk's, tests/oracle/walk.py)
        self.append_block = self._raw.append_block   # the native loop's, whole blocks
        self._floor = floor_height
        self._feet = feet
        self._origin = encoder_origin
        self._tick_s = control_tick_s
        self._drains = drains
        self._on_chunk = on_chunk
        self._flushed = 0
        self._flushed_at = time.monotonic()
        self._memory: dict[str, list[np.ndarray]] = {}
        self._parts = _NpyColumnsWriter(parts_dir) if parts_dir is not None else None

    def __len__(self) -> int:
        return self._flushed + len(self._raw)

    def due(self) -> bool:
        """A chunk is due by the clock: a streamed trace is at most FLUSH_WALL_S behind the
        walk however slow the loop (the PIC in gpsim walks at ~10x real time, so a chunk of
        CHUNK_ROWS would be a second of wall time)."""
        return self._parts is not None and time.monotonic() - self._flushed_at > FLUSH_WALL_S

    @property
    def pending_rows(self) -> int:
        """Raw rows held since the last chunk."""
        return len(self._raw)

    def flush(self) -> None:
        """Turn the rows gathered so far into columns and store them (then `on_chunk`)."""
        if not len(self._raw):
            if self._on_chunk is not None:
                self._on_chunk()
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
        self._flushed_at = time.monotonic()
        if self._parts is not None:
            self._parts.append(chunk)
        else:
            for name, column in chunk.items():
                self._memory.setdefault(name, []).append(column)
        if self._on_chunk is not None:
            self._on_chunk()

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


# The run's trace on disk (docs/sim.md, "truth/"): one .npy file per column, each a valid
# array whose header is rewritten, in place and at a fixed length, after every chunk, so a
# crash leaves every file readable (`np.load`) up to its last whole chunk; `columns.json`
# names the columns in order with their dtype, unit and meaning.
TRUTH_DIR_NAME = "truth"
COLUMNS_JSON = "columns.json"
NPY_HEADER_BYTES = 128      # magic, version, length and the dict: room for 20-digit shapes


def npy_header(dtype: np.dtype, rows: int) -> bytes:
    """The .npy (version 1.0) header of a 1-D array of `rows` values, padded to a fixed
    NPY_HEADER_BYTES so it can be rewritten in place as the column grows."""
    text = repr({"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                 "shape": (rows,)})
    room = NPY_HEADER_BYTES - 10
    body = text.ljust(room - 1).encode("latin1") + b"\n"
    if len(body) != room:
        raise ValueError(f"npy header of {rows} rows does not fit {NPY_HEADER_BYTES} bytes")
    return b"\x93NUMPY\x01\x00" + len(body).to_bytes(2, "little") + body


class _NpyColumnsWriter:
    """Writes a `truth/` directory chunk by chunk: each chunk's values are appended to every
    column's file first, then every header is rewritten to the new length. A kill between
    the two leaves the headers at the last chunk; a kill among the headers leaves columns one
    chunk apart, which the reader cuts to the shortest. A directory left by an earlier run is
    replaced."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        if directory.is_dir():
            for old in directory.iterdir():
                old.unlink()
        directory.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, Any] = {}
        self._dtypes: dict[str, np.dtype] = {}
        self.rows = 0

    def append(self, chunk: Mapping[str, np.ndarray]) -> None:
        if not self._files:
            self._start(chunk)
        n = len(next(iter(chunk.values())))
        for name, fh in self._files.items():
            fh.write(np.ascontiguousarray(chunk[name], dtype=self._dtypes[name]).tobytes())
        self.rows += n
        for name, fh in self._files.items():
            os.pwrite(fh.fileno(), npy_header(self._dtypes[name], self.rows), 0)

    def _start(self, chunk: Mapping[str, np.ndarray]) -> None:
        known = {**TRUTH_COLUMNS, **OBSERVER_COLUMNS}
        spec = {name: {"dtype": column.dtype.str, "unit": known.get(name, ("", ""))[0],
                       "meaning": known.get(name, ("", ""))[1]} for name, column in chunk.items()}
        write_atomic(self.directory / COLUMNS_JSON, json.dumps({"columns": spec}, indent=1) + "\n")
        for name, column in chunk.items():
            self._dtypes[name] = column.dtype
            fh = open(self.directory / f"{name}.npy", "wb", buffering=0)
            fh.write(npy_header(column.dtype, 0))
            self._files[name] = fh

    def close(self) -> None:
        for fh in self._files.values():
            fh.close()
        self._files.clear()


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write a whole file under a temporary name beside it and rename it into place: a
    reader sees the old file or the new one, never half of one."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _npy_rows(path: Path) -> tuple[np.dtype, int, int]:
    """(dtype, rows, data offset) of a 1-D .npy column file; a UserError if it is none."""
    fix = "replay the run directory as maxloop sim wrote it (docs/sim.md, truth/)"
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                    else np.lib.format.read_array_header_2_0)
            shape, fortran, dtype = read(fh)
            offset = fh.tell()
        size = path.stat().st_size
    except (OSError, ValueError, EOFError) as err:
        raise UserError(f"cannot read truth column {path}: {err}", fix) from None
    if len(shape) != 1 or fortran or dtype.kind not in "iufb" or dtype.hasobject:
        raise UserError(f"truth column {path} is not a 1-D column of numbers "
                        f"(shape {shape}, dtype {dtype})", fix)
    rows = min(shape[0], (size - offset) // dtype.itemsize)     # a header ahead of its data
    return dtype, rows, offset


class DiskColumn:
    """One column of a `truth/` directory, read from its file by index or slice when asked
    (no cache: a 34-minute walk's 2 million rows are never all in memory unless a caller
    asks for the whole column with `np.asarray`)."""

    def __init__(self, path: Path, dtype: np.dtype, rows: int, offset: int = NPY_HEADER_BYTES) -> None:
        self.path, self.dtype, self.rows, self.offset = path, dtype, rows, offset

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
        return np.fromfile(self.path, dtype=self.dtype, count=count,
                           offset=self.offset + start * self.dtype.itemsize)


class DiskColumns(Mapping[str, Any]):
    """The columns of a `truth/` directory (`DiskColumn` each), in columns.json's order. The
    length is that of the shortest column, i.e. the last whole chunk; `ragged` says a column
    was longer (the run was cut while it wrote a chunk)."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        fix = "give the truth/ directory of a maxloop sim run (docs/sim.md)"
        try:
            spec = json.loads((self.directory / COLUMNS_JSON).read_text(encoding="utf-8"))["columns"]
            names = [str(name) for name in spec]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise UserError(f"cannot read the truth's column list {self.directory / COLUMNS_JSON}: "
                            f"{err}", fix) from None
        self._cols: dict[str, tuple[np.dtype, int, int]] = {}
        for name in names:
            path = self.directory / f"{name}.npy"
            self._cols[name] = _npy_rows(path) if path.is_file() else (np.dtype("<f8"), 0, NPY_HEADER_BYTES)
        lengths = [rows for _, rows, _ in self._cols.values()]
        self.rows = min(lengths) if lengths else 0
        self.ragged = bool(lengths) and max(lengths) != self.rows

    def __getitem__(self, name: str) -> DiskColumn:
        dtype, _, offset = self._cols[name]
        return DiskColumn(self.directory / f"{name}.npy", dtype, self.rows, offset)

    def __iter__(self) -> Iterator[str]:
        return iter(self._cols)

    def __len__(self) -> int:
        return len(self._cols)


def save_truth(path: Path, columns: Mapping[str, Any]) -> None:
    """Write a `truth/` directory at `path` from columns held elsewhere (in memory, or a
    DiskColumns: one column in memory at a time)."""
    writer = _NpyColumnsWriter(Path(path))
    try:
        names = list(columns)
        if names:
            writer._start({k: np.asarray(columns[k][:0]) for k in names})
            for name in names:
                writer._files[name].write(np.ascontiguousarray(np.asarray(columns[name]),
                                                               dtype=writer._dtypes[name]).tobytes())
            writer.rows = len(columns[names[0]])
            for name, fh in writer._files.items():
                os.pwrite(fh.fileno(), npy_header(writer._dtypes[name], writer.rows), 0)
    finally:
        writer.close()


def find_truth(run_dir: Path) -> Path | None:
    """Where a run directory keeps its truth trace: `truth/`, or the `truth.npz` of a run
    written before it streamed; None when it has neither."""
    run_dir = Path(run_dir)
    for path in (run_dir / TRUTH_DIR_NAME, run_dir / "truth.npz"):
        if path.exists():
            return path
    return None


TRUTH_FIX = "give the truth/ of a maxloop sim run directory (docs/sim.md)"


def load_truth(path: Path) -> Mapping[str, np.ndarray]:
    """Column name -> array of a run's truth trace: `path` is the `truth/` directory, the run
    directory, or a `truth.npz` (one written by earlier versions; where it is missing, the
    `truth/` beside it). A trace cut by a crash reads up to its last whole chunk; a damaged one
    (no rows, ragged columns, a column that is not 1-D numbers, ticks that are not finite and
    rising) is a UserError."""
    path = Path(path)
    if path.suffix == ".npz" and not path.exists():
        path = path.parent / TRUTH_DIR_NAME
    elif path.is_dir() and not (path / COLUMNS_JSON).exists() and find_truth(path) is not None:
        path = find_truth(path)
    if path.is_dir():
        cols = DiskColumns(path)
        return check_columns({name: np.asarray(cols[name]) for name in cols}, path)
    try:
        with np.load(path, allow_pickle=False) as data:
            columns = {k: data[k] for k in data.files if not k.startswith("_")}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise UserError(f"cannot read truth trace {path}: {err}", TRUTH_FIX) from None
    return check_columns(columns, path)


def check_columns(columns: dict[str, np.ndarray], where: Path) -> dict[str, np.ndarray]:
    """The columns as they are, if they are a trace: each 1-D numbers, all of one length, at
    least one row, t_s and tick_ms finite and never falling."""
    if not columns:
        raise UserError(f"truth trace {where} holds no columns", TRUTH_FIX)
    for name, col in columns.items():
        if col.ndim != 1 or col.dtype.kind not in "iufb":
            raise UserError(f"truth trace {where}: column {name} is not a 1-D column of numbers "
                            f"(shape {col.shape}, dtype {col.dtype})", TRUTH_FIX)
    lengths = {len(c) for c in columns.values()}
    if len(lengths) != 1:
        raise UserError(f"truth trace {where} has ragged columns ({min(lengths)} to "
                        f"{max(lengths)} rows)", TRUTH_FIX)
    if lengths == {0}:
        raise UserError(f"truth trace {where} holds no rows", TRUTH_FIX)
    for name in ("t_s", "tick_ms"):
        col = columns.get(name)
        if col is not None and not (np.all(np.isfinite(col)) and np.all(np.diff(col) >= 0)):
            raise UserError(f"truth trace {where}: {name} is not finite and rising", TRUTH_FIX)
    return columns
