"""Counts and codes to physical units (host/units.py), from the parameter file."""
from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from maxloop.core.errors import UserError
from maxloop.host.units import DEFAULT_PARAMS_PATH, load_units, units_from_dict


def _doc(**telemetry_units):
    doc = tomllib.loads(DEFAULT_PARAMS_PATH.read_text())
    if telemetry_units:
        doc["telemetry_units"] = telemetry_units
    return doc


def test_default_units_are_the_plants_sensor_numbers():
    doc = _doc()
    u = load_units()
    cpr = doc["sensors_model"]["encoder"]["counts_per_rev"]
    assert all(e.counts_per_rev == cpr and e.sign == 1 and e.zero_count == 0 for e in u.encoders)
    g = doc["sensors_model"]["gyro"]
    assert (u.gyro.null_v, u.gyro.sensitivity_v_per_rad_s) == (g["null_v"], g["sensitivity_v_per_rad_s"])
    # a quarter revolution, read at the middle of its count
    assert u.encoders[0].angle_rad(cpr // 4) == pytest.approx((cpr // 4 + 0.5) * 2 * math.pi / cpr)


def test_rate_conversion_agrees_with_the_plants_gyro_model():
    from maxloop.sim.plant.engine import ffi, library, point
    from maxloop.sim.plant.sensors.gyro import Gyro, GyroParams
    doc = _doc()
    params = GyroParams(**doc["sensors_model"]["gyro"])
    u = load_units()
    # noise-free gyro: the code the plant (the engine's gyro) produces converts back to within one ADC step
    c_side = ffi.new("ml_gyro *")
    gyro = Gyro(dataclasses.replace(params, noise_v_rms=0.0), np.random.default_rng(0), c_side[0])
    gyro.noise.extend()                               # a block of (zero) noise for the engine to read
    point(c_side.noise, gyro.noise, 1)
    for rate in np.linspace(-5.9, 5.9, 101):
        code = library().ml_gyro_update(c_side, float(rate))
        back = float(u.gyro.rate_rad_s(code * 16))
        assert abs(back - rate) <= 0.5 * u.gyro.rad_s_per_code + 1e-12
        assert back == pytest.approx(params.code_to_rate_rad_s(code))


def test_sign_zero_and_resolution_per_encoder():
    u = units_from_dict(_doc(encoder_sign=[1, -1, 1, 1], encoder_zero_count=[10, 0, -5, 0],
                             encoder_counts_per_rev=[2000, 4000, 2000, 1000]))
    a = u.angles_rad([10, 100, -5, 250])
    half = [0.5 * 2 * math.pi / c for c in (2000, 4000, 2000, 1000)]   # half a count, rad
    assert float(a[0]) == pytest.approx(half[0])
    assert float(a[1]) == pytest.approx(-100 * 2 * math.pi / 4000 - half[1])
    assert float(a[2]) == pytest.approx(half[2])
    assert float(a[3]) == pytest.approx(math.pi / 2 + half[3])
    # arrays convert element-wise
    assert np.allclose(u.encoders[0].angle_rad(np.array([10, 510])),
                       [half[0], math.pi / 2 + half[0]])


def test_zeroed_at_puts_the_reset_pose_at_count_zero():
    u = load_units()
    k = u.encoders[0].counts_per_rev / (2 * math.pi)
    pose = [0.3, 0.01, -0.2, -0.2]
    z = u.zeroed_at(pose)
    for e, a in zip(z.encoders, pose):
        # the firmware shows 0 at reset; the angle then decodes to within half a count
        assert e.zero_count == -math.floor(a * k)
        assert abs(a - float(e.angle_rad(0))) <= 0.5 * e.rad_per_count


def test_gyro_null_override():
    u = units_from_dict(_doc(gyro_null_v=2.6))
    code_at_null = 2.6 / u.gyro.volts_per_code - 0.5
    assert float(u.gyro.rate_rad_s(code_at_null * 16)) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("bad, word", [
    ({"encoder_sign": [1, 1, 1]}, "list of 4 integers"),
    ({"encoder_sign": [1, 1, 0, 1]}, "one of [-1, 1]"),
    ({"encoder_zero_count": [0, 0, 0, 0.5]}, "list of 4 integers"),
    ({"encoder_counts_per_rev": [2000, 2, 2000, 2000]}, "fewer than 4"),
    ({"gyro_null_v": "2.5"}, "not a number"),
    ({"encoder_signs": [1, 1, 1, 1]}, "unknown key"),
])
def test_bad_units_section_is_a_clear_error_naming_the_key(bad, word):
    with pytest.raises(UserError) as err:
        units_from_dict(_doc(**bad), "max.toml")
    assert word in err.value.cause and "[telemetry_units]" in err.value.cause


def test_missing_sensor_section_is_a_clear_error(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text("[body]\nmass_kg = 8.0\n")
    with pytest.raises(UserError, match="sensors_model"):
        load_units(p)
    with pytest.raises(UserError, match="not found"):
        load_units(tmp_path / "nope.toml")


@pytest.mark.parametrize("key,value,words", [("adc_bits", 9.5, "adc_bits must be an integer"),
                                             ("adc_vref_v", 0.0, "adc_vref_v must be > 0")])
def test_the_decoder_checks_the_sensor_sections_as_the_plant_does(key, value, words):
    # one set of numbers for the plant and the decoder, checked by one rule: a value the
    # simulation refuses cannot silently become a decoding unit (9.5 bits was read as 9)
    doc = _doc()
    doc["sensors_model"]["gyro"][key] = value
    with pytest.raises(UserError) as err:
        units_from_dict(doc, "max.toml")
    assert words in err.value.cause and "[sensors_model.gyro]" in err.value.cause
