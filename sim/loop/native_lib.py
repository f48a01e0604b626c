"""The native loop's library (`maxloop/sim/native/libmaxloop_sim.so`, from sim/native/) and its
`ml_loop` struct mirrored in ctypes, checked when it loads against the library's own size of
the struct and offset of each of its fields (sim/native/native.h is the C side; a field added
there is added here, in the same place). Inside a part (the pneumatics' struct, ...) only its
size is checked; two like fields swapped there would load the wrong figures, which the walks of
tests/test_loop_native.py would show. sim/loop/native.py drives it.
"""
from __future__ import annotations

import ctypes as C
import os

from maxloop.core.errors import UserError
from maxloop.core.paths import build_dir, package_file
from maxloop.core.stale import refuse_stale
from maxloop.sim.plant.blocks import Draws
from maxloop.sim.loop.trace import CHUNK_ROWS
from maxloop.sim.plant.robot import STATE_FIELDS

# MAXLOOP_NATIVE_SANITIZED=1: the ASan/UBSan build instead (tests/test_loop_native.py runs
# its walks on it, in a process with the sanitizers' runtime preloaded); else the package's
LIBRARY_PATH = (build_dir() / "sim" / "libmaxloop_sim_san.so"
                if os.environ.get("MAXLOOP_NATIVE_SANITIZED") == "1"
                else package_file("maxloop.sim", "native", "libmaxloop_sim.so"))
# why ml_loop_run returned (sim/native/native.h)
ML_LIMIT, ML_WATCH, ML_UART, ML_REFILL, ML_ERROR = 0x01, 0x02, 0x04, 0x08, 0x80
ML_MAX_TICKS, ML_MAX_PENDING = 64, 128
EVENT_KINDS = ("fill", "vent", "latch_release", "latch_return")
EVENT_WHICH = ("front", "back", "outer", "inner")
EVENT_CAP = 4096
UART_CAP = 1 << 18
ROW_CAP = CHUNK_ROWS        # a truth chunk's rows: handed over at the chunk, or when full

d, i64, vp = C.c_double, C.c_int64, C.c_void_p


class ChipmunkStruct(C.Structure):
    _fields_ = [(name, vp) for name in (
        "space_step", "body_angle", "body_position", "body_angular_velocity", "body_set_torque",
        "rotary_limit_set_min", "arbiter_total_impulse", "arbiter_normal")]


# the ChipmunkStruct function behind each field of _Chipmunk
CHIPMUNK_FUNCTIONS = dict(zip((f for f, _ in ChipmunkStruct._fields_), (
    "cpSpaceStep", "cpBodyGetAngle", "cpBodyGetPosition", "cpBodyGetAngularVelocity",
    "cpBodySetTorque", "cpRotaryLimitJointSetMin", "cpArbiterTotalImpulse", "cpArbiterGetNormal")))


class DrawsStruct(C.Structure):
    _fields_ = [("values", vp), ("n", i64), ("next", i64), ("need", i64)]


class MuscleStruct(C.Structure):
    _fields_ = [(n, d) for n in ("arm_m", "limit_rad", "stiffness_per_mpa_n_m", "end_stiffness_n_m",
                                 "preload_m", "end_damping_n_s_m", "force_zero_mpa")] + [("on", i64)]


class ChainStruct(C.Structure):
    _fields_ = [("stiffness_nm_rad", d), ("damping_nms_rad", d), ("half_slack_rad", d), ("on", i64)]


class PneumaticsStruct(C.Structure):
    _fields_ = ([(n, d) for n in ("supply_mpa", "relief_mpa", "gain", "delay_s", "target_front",
                                  "target_back", "p_front_mpa", "p_back_mpa", "outer_switch_t",
                                  "inner_switch_t")]
                + [(n, i64) for n in ("valves", "outer_cylinder_on", "inner_cylinder_on",
                                      "fills_front", "fills_back", "latch_strokes_outer",
                                      "latch_strokes_inner")]
                + [("event_t", vp), ("event_code", vp), ("events", i64), ("event_cap", i64)])


class SwitchStruct(C.Structure):
    _fields_ = [("close_force_n", d), ("open_force_n", d), ("bounce_s", d), ("bounce_until_s", d),
                ("settled", i64), ("closed", i64), ("levels", DrawsStruct)]


class EncodersStruct(C.Structure):
    _fields_ = [("counts_per_rad", d), ("x", d * 3), ("counts", i64 * 3), ("fields", (i64 * 4) * 3),
                ("ticks", i64)]


class GyroStruct(C.Structure):
    _fields_ = ([(n, d) for n in ("null_v", "sensitivity_v_per_rad_s", "lo_v", "hi_v", "scale", "volts")]
                + [("top", i64), ("code", i64), ("noise", DrawsStruct)])


class ValvesStruct(C.Structure):
    _fields_ = ([(n, i64) for n in ("mask", "applied", "stuck_on", "keep", "start_steps",
                                    "idle_state", "jitter_on", "commanded", "delivered", "pending")]
                + [("due", i64 * ML_MAX_PENDING), ("bit", i64 * ML_MAX_PENDING),
                   ("level", i64 * ML_MAX_PENDING), ("last_due", i64 * 8),
                   ("last_due_set", i64 * 8), ("delays", DrawsStruct)])


class GasStruct(C.Structure):
    _fields_ = ([(n, d) for n in ("r_j_per_kg_k", "temperature_k", "rt_j_per_kg", "canister_volume_m3",
                                  "saturation_pa", "stage1_pa", "stage2_pa", "relief_pa",
                                  "liquid_gone_below_kg", "pa_per_mpa", "co2_left_kg", "drawn_kg",
                                  "exergy_j", "canister_pa", "delivered_pa")]
                + [("saturated", i64), ("line_gas_kg", d * 2)]
                + [(n, d) for n in ("stroke_kg_per_pa", "a", "c2", "d", "s_min")]
                + [("drawn_by_valve_kg", d * 4), ("valves", i64), ("switch_on_counts", i64 * 4)]
                + [(n, d) for n in ("muscle_work_j", "muscle_positive_work_j", "supply_mpa",
                                    "fails_below_kg", "muscle_extended_length_m")]
                + [("on", i64), ("rows", vp)])


class SinkStruct(C.Structure):
    _fields_ = [("loop", vp), ("foot", i64)]


class LoopStruct(C.Structure):
    _fields_ = [
        ("cp", ChipmunkStruct), ("space", vp), ("bodies", vp * 5), ("knees", vp * 2),
        ("t_s", d), ("dt_s", d), ("state", d * len(STATE_FIELDS)), ("forces_n", d * 2),
        ("impulse", d * 2), ("max_flexion_rad", d), ("latch_catch_rad", d),
        ("muscle_torque_nm", d), ("chain_torque_nm", d), ("sinks", SinkStruct * 2),
        ("outer_latched", i64), ("inner_latched", i64),
        ("muscle", MuscleStruct), ("chain", ChainStruct), ("pn", PneumaticsStruct), ("switches", SwitchStruct * 2),
        ("enc", EncodersStruct), ("gyro", GyroStruct), ("start_steps", i64), ("valves", ValvesStruct), ("gas", GasStruct),
        ("fw_step_pins", vp), ("fw_read_uart", vp), ("status", i64), ("inputs", i64), ("adc", i64),
        ("uart", vp), ("uart_len", i64), ("uart_cap", i64), ("uart_steps", i64),
        ("uart_each_read", i64), ("rows", vp), ("n_rows", i64), ("row_cap", i64),
        ("contact_force_n", d), ("floor_top_m", d), ("fall_hip_height_m", d),
        ("last_event_s", d), ("stall_timeout_s", d), ("in_contact", i64 * 2),
        ("fall_armed", i64), ("stall_armed", i64), ("every_step", i64), ("k", i64),
        ("k_limit", i64), ("time_space_step", i64), ("space_step_s", d)]


_library: C.CDLL | None = None


def library() -> C.CDLL:
    """The native loop's library (built by `make lib`), checked against the mirror above."""
    global _library
    if _library is None:
        if not LIBRARY_PATH.is_file():
            raise UserError(f"the native loop's library {LIBRARY_PATH} is not built", "run: make lib")
        lib = C.CDLL(str(LIBRARY_PATH))
        refuse_stale(lib, LIBRARY_PATH, "engine")
        lib.ml_loop_run.argtypes, lib.ml_loop_run.restype = [C.POINTER(LoopStruct)], C.c_uint32
        lib.ml_loop_size.restype = C.c_uint64
        lib.ml_loop_offsets.argtypes, lib.ml_loop_offsets.restype = [C.POINTER(C.c_uint64), C.c_uint64], C.c_uint64
        offsets = (C.c_uint64 * 64)()
        n = lib.ml_loop_offsets(offsets, 64)
        mine = [getattr(LoopStruct, name).offset for name, _ in LoopStruct._fields_]
        if lib.ml_loop_size() != C.sizeof(LoopStruct) or list(offsets[:n]) != mine:
            raise UserError(f"{LIBRARY_PATH} does not match sim/loop/native_lib.py's mirror of its struct",
                            "rebuild it: make lib")
        _library = lib
    return _library


def point(c_side: DrawsStruct, draws: Draws, need: int) -> None:
    """The C side of a stream's draws at its current block (which `draws` keeps alive), at the
    same place, a step taking at most `need`."""
    block = draws.block
    c_side.values = block.ctypes.data if len(block) else None
    c_side.n, c_side.next, c_side.need = len(block), draws.next, need
