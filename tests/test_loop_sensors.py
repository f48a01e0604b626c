"""Sensor models: encoder pin levels, gyro voltage through the ADC, foot switches, their config."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from maxloop.core.errors import UserError
from maxloop.sim.loop.config import DEFAULT_PARAMS_PATH, load_loop_config, loop_config_from_dict
from maxloop.sim.plant.sensors import EncoderParams, FootSwitchParams, GyroParams
from oracle.encoder import QuadratureEncoders      # the models' per-step oracles (the engine's: test_native_parts)
from oracle.foot_switch import FootSwitch
from oracle.gyro import Gyro
from maxloop.sim.plant.sensors.encoder import ENCODER_JOINT, QUADRATURE_AB, angle_to_count

PARAMS = EncoderParams(counts_per_rev=2000)
TICKS = 10


class ReferenceDecoder:
    """A 4x quadrature decoder written from the pin table of docs/architecture.md: a change of
    one channel is +1 or -1 along 00 -> A -> AB -> B -> 00; both channels at once is an error."""

    PHASE = {ab: i for i, ab in enumerate(QUADRATURE_AB)}

    def __init__(self, pins: int) -> None:
        self.prev = pins
        self.counts = [0, 0, 0, 0]
        self.errors = [0, 0, 0, 0]

    def tick(self, pins: int) -> None:
        for i in range(4):
            old = self.PHASE[(self.prev >> 2 * i) & 3]
            new = self.PHASE[(pins >> 2 * i) & 3]
            step = (new - old) % 4
            if step == 1:
                self.counts[i] += 1
            elif step == 3:
                self.counts[i] -= 1
            elif step == 2:
                self.errors[i] += 1
        self.prev = pins


def brute_force_pins(x0: list[float], x1: list[float], n: int, origin) -> list[int]:
    """Pin byte at each tick from the interpolation formula, tick by tick; the pins read 00
    at the origin counts."""
    out = []
    for t in range(n):
        counts = [(math.floor(a + (b - a) * (t + 1) / n) if t < n - 1 else math.floor(b)) - o
                  for a, b, o in zip(x0, x1, origin)]
        byte = 0
        for shift, joint in enumerate(ENCODER_JOINT):
            byte |= QUADRATURE_AB[counts[joint] & 3] << (2 * shift)
        out.append(byte)
    return out


motion = st.lists(
    st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3), min_size=1, max_size=60)


@settings(max_examples=60, deadline=None)
@given(start=st.tuples(*[st.floats(-1.0, 1.0)] * 3), moves=motion)
def test_encoder_pins_match_the_interpolation_tick_by_tick(start, moves):
    enc = QuadratureEncoders(PARAMS, TICKS, start)
    k = PARAMS.counts_per_rad
    x = [a * k for a in start]
    angles = list(start)
    for frac in moves:
        # each step moves each joint by up to TICKS counts
        new = [a + f * TICKS / k for a, f in zip(angles, frac)]
        pins = enc.pins(tuple(new))
        x_new = [a * k for a in new]
        assert list(pins) == brute_force_pins(x, x_new, TICKS, enc.initial_counts)
        x, angles = x_new, new


@settings(max_examples=40, deadline=None)
@given(start=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
       rates=st.lists(st.tuples(*[st.floats(-30.0, 30.0)] * 3), min_size=1, max_size=200))
def test_decoded_counts_equal_the_joint_angle_to_one_count_below_rated_speed(start, rates):
    """Up to 31 rad/s (one count per 0.1 ms tick at 2000 counts/rev) no edge is lost."""
    dt = 1e-3
    enc = QuadratureEncoders(PARAMS, TICKS, start)
    dec = ReferenceDecoder(enc.byte())
    angles = list(start)
    for rate in rates:
        angles = [a + w * dt for a, w in zip(angles, rate)]
        for byte in enc.pins(tuple(angles)):
            dec.tick(int(byte))
        for i, joint in enumerate(ENCODER_JOINT):
            truth = angle_to_count(angles[joint], PARAMS) - enc.initial_counts[joint]
            assert dec.counts[i] == truth
    assert dec.errors == [0, 0, 0, 0]


def test_a_joint_faster_than_one_count_per_tick_shows_missed_edges():
    enc = QuadratureEncoders(PARAMS, TICKS, (0.0, 0.0, 0.0))
    dec = ReferenceDecoder(enc.byte())
    angle = 0.0
    for _ in range(20):
        angle += 25 / PARAMS.counts_per_rad  # 25 counts per 10 ticks: edges must be lost
        for byte in enc.pins((angle, 0.0, 0.0)):
            dec.tick(int(byte))
    assert dec.errors[0] > 0
    assert dec.errors[1:] == [0, 0, 0]


def test_outer_knee_drives_both_outer_knee_encoders():
    enc = QuadratureEncoders(PARAMS, TICKS, (0.0, 0.0, 0.0))
    dec = ReferenceDecoder(enc.byte())
    for step in range(1, 50):
        for byte in enc.pins((0.0, 0.0, -step * 3 / PARAMS.counts_per_rad)):
            dec.tick(int(byte))
    assert dec.counts == [0, 0, -147, -147]


def test_the_pins_read_00_at_the_start_and_the_zero_angles_round_down():
    enc = QuadratureEncoders(PARAMS, TICKS, (0.3, -0.2, 0.01))
    assert enc.byte() == 0
    for zero, angle in zip(enc.zero_rad, (0.3, -0.2, 0.01)):
        assert 0 <= angle - zero < 1 / PARAMS.counts_per_rad


def test_a_step_with_no_count_change_returns_a_constant_pin_array():
    enc = QuadratureEncoders(PARAMS, TICKS, (0.1, 0.2, 0.3))
    pins = enc.pins((0.1 + 1e-6, 0.2, 0.3))
    assert len(pins) == TICKS and len(set(pins.tolist())) == 1 and pins[0] == enc.byte()


GYRO = GyroParams(null_v=2.5, sensitivity_v_per_rad_s=0.4, range_rad_s=6.0, noise_v_rms=0.004,
                  adc_vref_v=5.0, adc_bits=10)


@pytest.mark.parametrize("rate", [-4.0, -1.04, 0.0, 0.3, 1.04, 5.5])
def test_gyro_mean_code_recovers_the_rate_within_quantisation(rate):
    gyro = Gyro(GYRO, np.random.default_rng(1))
    codes = np.array([gyro.update(rate) for _ in range(4000)])
    # noise of 0.8 code dithers the quantiser: the mean is good to a small fraction of a code
    lsb_rate = GYRO.adc_vref_v / 1024 / GYRO.sensitivity_v_per_rad_s
    assert GYRO.code_to_rate_rad_s(codes.mean()) == pytest.approx(rate, abs=0.1 * lsb_rate)
    noise_codes = GYRO.noise_v_rms * 1024 / GYRO.adc_vref_v
    assert codes.std() == pytest.approx(math.hypot(noise_codes, 1 / math.sqrt(12)), rel=0.1)


def test_gyro_saturates_at_its_range_and_the_adc_at_its_rails():
    quiet = GyroParams(2.5, 0.4, 6.0, 0.0, 5.0, 10)
    assert Gyro(quiet, np.random.default_rng(0)).update(100.0) == math.floor(4.9 / 5 * 1024)
    assert Gyro(quiet, np.random.default_rng(0)).update(-100.0) == math.floor(0.1 / 5 * 1024)
    wide = GyroParams(2.5, 0.4, 60.0, 0.0, 5.0, 10)
    assert Gyro(wide, np.random.default_rng(0)).update(100.0) == 1023
    assert Gyro(wide, np.random.default_rng(0)).update(-100.0) == 0


def test_gyro_noise_is_reproducible_from_the_seed():
    a = [Gyro(GYRO, np.random.default_rng(7)).update(0.5) for _ in range(3)]
    g1, g2, g3 = (Gyro(GYRO, np.random.default_rng(s)) for s in (7, 7, 8))
    s1 = [g1.update(0.5) for _ in range(5000)]
    assert s1 == [g2.update(0.5) for _ in range(5000)]
    assert s1 != [g3.update(0.5) for _ in range(5000)]
    assert len(set(a)) == 1


SWITCH = FootSwitchParams(close_force_n=5.0, open_force_n=2.0)


def test_foot_switch_closes_above_and_opens_below_its_thresholds():
    sw = FootSwitch(SWITCH, np.random.default_rng(0))
    forces = [0, 4.9, 5.1, 3.0, 2.1, 1.9, 4.0, 6.0]
    levels = [sw.update(f, i * 1e-3) for i, f in enumerate(forces)]
    assert levels == [False, False, True, True, True, False, False, True]


def test_foot_switch_bounces_only_within_its_bounce_time_then_settles():
    bouncy = FootSwitchParams(5.0, 2.0)
    sw = FootSwitch(bouncy, np.random.default_rng(3), bounce_s=0.004)
    dt = 1e-4
    levels = [sw.update(0.0 if i < 100 else 50.0, i * dt) for i in range(200)]
    assert levels[:100] == [False] * 100
    bounce = levels[100:140]
    assert True in bounce and False in bounce      # it does bounce...
    assert levels[140:] == [True] * 60             # ...and settles closed after 4 ms
    again = FootSwitch(bouncy, np.random.default_rng(3), bounce_s=0.004)
    assert [again.update(0.0 if i < 100 else 50.0, i * dt) for i in range(200)] == levels


def _default_doc() -> dict:
    import tomllib
    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text())


def test_default_loop_config_loads():
    cfg = load_loop_config()
    assert cfg.sensors.encoder.counts_per_rev == 2000
    assert cfg.cosim.uart_read_every_s > 0


@pytest.mark.parametrize("section,key,value,words", [
    ("gyro", "null_v", None, "null_v is missing"),
    ("gyro", "noise_v_rms", -0.1, "noise_v_rms must be >= 0, got -0.1"),
    ("gyro", "adc_bits", 9.5, "adc_bits must be an integer, got 9.5"),
    ("gyro", "noise_v_rms", float("nan"), "noise_v_rms must be finite, got nan"),
    ("encoder", "counts_per_rev", "2000", "must be an integer, got '2000'"),
    ("encoder", "counts_per_rev", 3, "counts_per_rev must be in [4, 65536], got 3"),
    ("foot_switch", "close_force_n", 0.0, "close_force_n must be > 0, got 0.0"),
    ("foot_switch", "open_force_n", 9.0, "open_force_n > close_force_n"),
])
def test_a_bad_sensor_value_names_its_key(section, key, value, words):
    doc = _default_doc()
    if value is None:
        del doc["sensors_model"][section][key]
    else:
        doc["sensors_model"][section][key] = value
    with pytest.raises(UserError) as err:
        loop_config_from_dict(doc, "test.toml")
    assert words in str(err.value) and "test.toml" in str(err.value)


def test_an_unknown_key_is_named():
    doc = _default_doc()
    doc["cosim"]["physics_step_s"] = 0.001     # lives in [physics] step_s
    with pytest.raises(UserError, match=r"\[cosim\] has unknown key\(s\) \['physics_step_s'\]"):
        loop_config_from_dict(doc, "test.toml")
