"""Parameters: one struct with defaults and ranges; an out-of-range block is refused whole,
the firmware keeps what it had and raises telemetry flag bit0."""
from __future__ import annotations

import dataclasses

import pytest

from fw_support import decode_frames, documented_params
from maxloop.firmware.firmware import (
    FLAG_PARAM_DEFAULTS,
    FLAG_PARAM_REFUSED,
    FirmwareParams,
    ParameterRefused,
)

# docs/firmware.md, "Parameters": name -> (default, low, high)
DOCUMENTED = {name: (row["default"], row["low"], row["high"])
              for name, row in documented_params().items()}


def test_defaults_and_ranges_are_the_documented_ones(fw):
    assert len(DOCUMENTED) >= 6   # the table was found and read
    assert dataclasses.asdict(fw.default_params) == {k: v[0] for k, v in DOCUMENTED.items()}
    assert fw.param_limits == {k: (v[1], v[2]) for k, v in DOCUMENTED.items()}
    assert fw.params == fw.default_params


@pytest.mark.parametrize("name", list(DOCUMENTED))
def test_values_just_outside_the_range_are_refused_and_nothing_changes(fw, name):
    _, low, high = DOCUMENTED[name]
    before = fw.params
    for bad in ([low - 1] if low > 0 else []) + [high + 1]:
        with pytest.raises(ParameterRefused) as err:
            fw.set_params(**{name: bad})
        assert err.value.field == name and (err.value.low, err.value.high) == (low, high)
        assert name in str(err.value) and f"{low}..{high}" in str(err.value)
        assert fw.params == before
    assert fw.flags & FLAG_PARAM_REFUSED


@pytest.mark.parametrize("name", list(DOCUMENTED))
def test_values_at_the_range_ends_are_accepted(fw, name):
    _, low, high = DOCUMENTED[name]
    for good in (low, high):
        assert getattr(fw.set_params(**{name: good}), name) == good
        assert getattr(fw.params, name) == good
    assert not fw.flags & FLAG_PARAM_REFUSED


@pytest.mark.parametrize("n,ok", [(1, True), (2, True), (3, False), (8, True), (12, False)])
def test_gyro_samples_must_be_a_power_of_two(fw, n, ok):
    if ok:
        fw.set_params(gyro_avg_samples=n)
        assert fw.params.gyro_avg_samples == n
    else:
        with pytest.raises(ParameterRefused, match="power of two"):
            fw.set_params(gyro_avg_samples=n)


def test_a_block_with_one_bad_field_is_refused_whole(fw):
    block = dataclasses.replace(fw.params, latch_pulse_ms=100, debounce_ms=0)
    with pytest.raises(ParameterRefused, match="debounce_ms"):
        fw.set_params(block)
    assert fw.params.latch_pulse_ms == 60


def test_the_refusal_flag_reaches_telemetry(fw):
    fw.run(10 * 40)
    with pytest.raises(ParameterRefused):
        fw.set_params(step_timeout_ms=100)
    fw.run(10 * 100)
    frames, _ = decode_frames(fw.read_uart())
    assert [f.flags & FLAG_PARAM_REFUSED for f in frames] == [0, 0] + [1] * (len(frames) - 2)


def test_a_blank_eeprom_starts_on_defaults_with_flag_bit1(fw):
    fw.set_params(latch_pulse_ms=80)
    fw.reset(eeprom_blank=True)
    assert fw.params == fw.default_params and fw.flags == FLAG_PARAM_DEFAULTS
    fw.set_params(latch_pulse_ms=80)                # an accepted block clears bit1
    assert fw.flags == 0


def test_an_out_of_range_stored_block_is_refused_at_start_up(fw):
    bad = dataclasses.replace(fw.default_params, double_support_max_ms=1)
    assert not fw.params_valid(bad)
    fw.reset(stored=bad)  # e.g. an EEPROM written by another firmware version
    assert fw.params == fw.default_params
    assert fw.flags == FLAG_PARAM_REFUSED | FLAG_PARAM_DEFAULTS


def test_accepted_parameters_survive_a_reset_like_eeprom(fw):
    fw.set_params(latch_pulse_ms=120, debounce_ms=8)
    fw.reset()
    assert (fw.params.latch_pulse_ms, fw.params.debounce_ms) == (120, 8)
    assert fw.flags == 0


def test_non_integer_or_unknown_parameters_are_rejected_in_python(fw):
    with pytest.raises(TypeError):
        fw.set_params(latch_pulse_ms=50.5)
    with pytest.raises(ValueError, match="unknown"):
        fw.set_params(pulse=50)
    with pytest.raises(ParameterRefused):
        fw.set_params(step_timeout_ms=70_000)      # does not even fit the 16-bit field
    assert isinstance(fw.params, FirmwareParams)
