"""The ctypes binding and the host library agree on layout, rates and identity."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from maxloop.firmware import firmware as fwmod
from maxloop.core.errors import UserError
from maxloop.firmware.firmware import Fault, Firmware, State


def test_library_reports_the_documented_tick_rates(fw):
    # docs/firmware.md: 10 kHz fast tick, 1 kHz control tick derived from it.
    assert fw.fast_tick_hz == 10_000
    assert fw.control_tick_hz == 1_000
    assert fw.fast_tick_hz % fw.control_tick_hz == 0


def test_reset_state_is_idle_safe_and_zeroed(fw):
    o = fw.outputs()
    assert (o.state, o.fault, o.valves, o.flags) == (State.IDLE, Fault.NONE, 0, 0)
    assert o.tick_ms == 0 and o.fast_ticks == 0 and o.step_count == 0
    assert o.encoder_counts == (0, 0, 0, 0) and o.encoder_errors == (0, 0, 0, 0)
    assert fw.read_uart() == b""


def test_ten_fast_ticks_make_one_control_tick(fw):
    fw.run(9)
    assert fw.tick_ms == 0
    fw.run(1)
    assert fw.tick_ms == 1
    fw.run(10 * 999)
    assert fw.outputs().fast_ticks == 10_000 and fw.tick_ms == 1000


def test_firmware_state_fits_the_pic_ram_budget(fw):
    # PIC16F877: 368 bytes of RAM in total, shared with SDCC's stack frames and the BSP.
    assert 0 < fw.ram_bytes <= 160


def test_a_layout_mismatch_is_a_clear_error(monkeypatch):
    class Wrong(ctypes.Structure):
        _fields_ = fwmod._Params._fields_[:-1]  # one field short

    monkeypatch.setattr(fwmod, "_STRUCT_IDS", {fwmod._Outputs: (0, "ml_outputs_t"), Wrong: (1, "params_t")})
    # one field short is a struct of another size, or (with padding) the same size with
    # fewer fields: either is named
    with pytest.raises(fwmod.LibraryMismatch, match=r"params_t (has more fields|is \d+ bytes in the library)"):
        Firmware()


def test_a_missing_library_names_the_fix(tmp_path):
    with pytest.raises(UserError) as err:
        Firmware(library=tmp_path / "nope.so")
    assert "make lib" in str(err.value)


def test_two_live_instances_do_not_share_state():
    a, b = Firmware(), Firmware()
    a.set_inputs(inner=True, start=True)
    a.run_control_ticks(50)
    assert a.state == State.INNER_STANCE
    b.run_control_ticks(50)
    assert b.state == State.IDLE and b.outputs().tick_ms == 50 and a.outputs().tick_ms == 50
    a.close()
    b.close()


def test_run_pins_rejects_a_non_uint8_array(fw):
    with pytest.raises(TypeError, match="uint8"):
        fw.run_pins(np.zeros(10, dtype=np.int64))


def test_run_pins_takes_inputs_in_the_same_call(fw):
    pins = np.zeros(10 * 10, dtype=np.uint8)
    valves = fw.run_pins(pins, inner=True, start=True)
    # START and INNER debounced after 5 control ticks -> launch: FRONT + LATCH_OUTER.
    assert valves == fwmod.VALVE_FRONT | fwmod.VALVE_LATCH_OUTER
    assert fw.state == State.INNER_STANCE
    assert fw.outputs().fast_ticks == 100


def test_step_pins_raw_runs_the_same_ticks_as_run_pins():
    # The hot path's raw entry point is ml_step_pins itself: the same inputs give the same
    # firmware, tick for tick, as the checked run_pins; the cached status follows on refresh.
    rng = np.random.default_rng(1)
    pins = rng.integers(0, 256, 10 * 40, dtype=np.uint8)
    checked, raw = Firmware(), Firmware()
    try:
        for k in range(40):
            chunk = pins[10 * k:10 * (k + 1)]
            inner, adc = k >= 3, 400 + k
            checked.run_pins(chunk, inner=inner, start=True, gyro_adc=adc)
            status = raw.step_pins_raw(chunk.tobytes(), 10,
                                       (fwmod.IN_INNER if inner else 0) | fwmod.IN_START, adc)
            assert status & 0xFF == checked.valves
        raw.refresh_status()
        assert raw.state == checked.state == State.INNER_STANCE
        assert raw.outputs() == checked.outputs()
        assert raw.read_uart() == checked.read_uart()
    finally:
        checked.close()
        raw.close()
