"""Random input sequences (hypothesis) against an independent model of the documented
behaviour (tests/fw_model.py), and the same driving on the AddressSanitizer /
UndefinedBehaviorSanitizer build in a subprocess.

Default: MAXLOOP_PROPERTY_EXAMPLES (100) sequences, a few seconds. The slow mode is
MAXLOOP_PROPERTY_EXAMPLES=10000 (README "Tests"); the sanitized re-run takes the same count."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fw_model import FAST_PER_CONTROL, FLAG_DEFAULTS, FRAME_PERIOD, FirmwareModel
from fw_support import decode_frames, sanitizer_runtime
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from maxloop.firmware.firmware import (
    FLAG_UART_OVERFLOW,
    SANITIZED_LIBRARY_PATH,
    VALVE_BACK,
    VALVE_FRONT,
    VALVE_LATCH_INNER,
    VALVE_LATCH_OUTER,
    Fault,
    Firmware,
    ParameterRefused,
    State,
)

REPO = Path(__file__).resolve().parents[1]
WALKING = (State.INNER_STANCE, State.OUTER_STANCE)
# The slow mode: MAXLOOP_PROPERTY_EXAMPLES=10000 (README "Tests"); the default keeps make test
# at a few seconds for this file.
EXAMPLES = int(os.environ.get("MAXLOOP_PROPERTY_EXAMPLES", "100"))

# ---- one random sequence --------------------------------------------------------------------

ACTIONS = ("none", "none", "none", "step", "step", "step", "step", "params", "bad_params",
           "hold", "release", "reset", "reset_blank")
# per parameter: a strategy of valid values (the ranges of docs/firmware.md, narrowed so that
# a few hundred ticks see launches, strikes and faults) and an out-of-range value
VALID = dict(latch_pulse_ms=st.integers(5, 120), step_timeout_ms=st.integers(300, 900),
             double_support_max_ms=st.integers(20, 300), launch_delay_ms=st.integers(0, 30),
             min_stance_ms=st.integers(50, 400), strike_hip_counts=st.integers(0, 150),
             debounce_ms=st.integers(1, 10), gyro_avg_samples=st.sampled_from([1, 2, 4, 8, 16]),
             chatter_edges=st.integers(2, 8))
INVALID = dict(latch_pulse_ms=4, step_timeout_ms=299, double_support_max_ms=5001,
               min_stance_ms=49, strike_hip_counts=1001, debounce_ms=0, gyro_avg_samples=3,
               chatter_edges=1, launch_delay_ms=5001)

segment = st.tuples(
    st.sampled_from([0, 1, 2, 3, 1, 2, 1, 2, 4, 5, 6, 7]),   # inputs byte (START now and then)
    st.integers(1, 250),                                    # control ticks
    st.sampled_from([0.0, 0.0, 0.02, 0.3]),                 # chance per tick a switch flips
    st.sampled_from([-1, 0, 1]),                            # hip direction
    st.sampled_from([1, 2, 5, 20]),                         # fast ticks per hip edge
    st.booleans(),                                          # other encoders random (glitches)
    st.integers(0, 1023),                                   # gyro code (or random per tick: -1)
    st.sampled_from(ACTIONS),
    st.sampled_from(sorted(INVALID)),                       # the field a bad block breaks
)


@st.composite
def sequences(draw):
    params = {name: draw(strat) for name, strat in VALID.items()}
    return dict(params=params, launch_first=draw(st.booleans()), seed=draw(st.integers(0, 2**31)),
                segs=draw(st.lists(segment, min_size=1, max_size=25)),
                changes=[{n: draw(s) for n, s in VALID.items()} for _ in range(3)])


class Run:
    """One sequence driven through the library and the model (tests/fw_model.py) at once;
    every control tick compared, every frame checked against the model's tick."""

    def __init__(self, fw: Firmware, seq: dict) -> None:
        self.fw, self.seq = fw, seq
        self.rng = np.random.default_rng(seq["seed"])
        self.specs = {s.name: (s.low, s.high, s.power_of_two) for s in fw.param_specs}
        self.stored = dict(seq["params"])
        self.seen = dict(ticks=0, steps=0, chatter=0, no_strike=0, stuck=0, refused=0,
                         frames=0, dropped=0, resets=0, errors=0)
        self.last_fault = 0
        fw.set_params(**self.stored)
        self._reset(blank=False)

    def _reset(self, blank: bool) -> None:
        if blank:
            self.fw.reset(eeprom_blank=True)
            params = {s.name: s.default for s in self.fw.param_specs}
        else:
            self.fw.reset()
            params = dict(self.stored)
        self.model = FirmwareModel(params=params, specs=self.specs)
        self.model.param_flags = FLAG_DEFAULTS if blank else 0
        self.snaps: dict[int, object] = {}
        self.held: set[int] = set()
        self.hold = False
        self.uart = bytearray()
        self.pin_state = dict(hip=0, others=0)

    # -- the inputs of one segment ---------------------------------------------------------
    def _pins(self, n: int, hip_dir: int, per_edge: int, glitchy: bool) -> np.ndarray:
        fast = FAST_PER_CONTROL * n
        k = np.arange(1, fast + 1)
        hip = self.pin_state["hip"] + hip_dir * (k // per_edge)
        if glitchy:   # now and then both hip channels at once: a missed edge
            hip = hip + 2 * np.cumsum(self.rng.random(fast) < 0.002)
        self.pin_state["hip"] = int(hip[-1])
        gray = np.array([0, 1, 3, 2])
        pins = gray[hip % 4].astype(np.int64)
        if glitchy:
            pins |= self.rng.integers(0, 64, size=fast) << 2        # encoders 1-3 at random
        else:
            pins |= self.pin_state["others"]
        self.pin_state["others"] = int(pins[-1] & 0xFC)
        return pins.astype(np.uint8)

    def step(self, seg: tuple) -> None:
        """A walker's step for the state the model is in (the generator's knowledge, not the
        checked behaviour): from IDLE or FAULT a START press on one foot; walking, the stance
        foot alone while the hip swings the step's way over n ticks, then the swing foot's
        contact (with the segment's flips: bounce or chatter) and the old stance foot lifting."""
        inputs, n, flip, _, per_edge, glitchy, adc, _, bad = seg
        state = self.model.state
        if state in (0, 4):            # IDLE, FAULT: clear it / launch
            foot = 1 if n % 2 else 2
            self.segment((foot | 4, self.model.params["debounce_ms"] + 1, 0.0, 0, 1, False, adc,
                          "none", bad))
            self.segment((foot, 5, 0.0, 0, 1, False, adc, "none", bad))
            return
        if state == 1:                  # LAUNCH: wait
            self.segment((inputs & 3, n, 0.0, 0, 1, glitchy, adc, "none", bad))
            return
        stance, swing, direction = (2, 1, 1) if state == 2 else (1, 2, -1)
        if n % 4:                       # mostly long enough to be a step; now and then not
            n = self.model.params["min_stance_ms"] + n // 4
            per_edge = min(per_edge, 5)
        self.segment((stance, n, 0.0, direction, per_edge, glitchy, adc, "none", bad))
        self.segment((stance | swing, 30, flip, 0, 1, glitchy, adc, "none", bad))
        self.segment((swing, 20, 0.0, 0, 1, glitchy, adc, "none", bad))

    def segment(self, seg: tuple) -> None:
        inputs, n, flip, hip_dir, per_edge, glitchy, adc, action, bad_field = seg
        fw, m = self.fw, self.model
        if action == "step":
            self.step(seg)
            return
        if action == "params":
            new = self.seq["changes"][self.rng.integers(0, 3)]
            fw.set_params(**new)
            assert m.set_params(new)
            self.stored = dict(new)
        elif action == "bad_params":
            new = dict(m.params, **{bad_field: INVALID[bad_field]})
            with pytest.raises(ParameterRefused) as err:
                fw.set_params(**new)
            assert err.value.field == bad_field
            assert not m.set_params(new)
            self.seen["refused"] += 1
        elif action == "hold":
            fw.hold_uart(True)
            self.hold = True
        elif action == "release":
            fw.hold_uart(False)
            self.hold = False
        elif action in ("reset", "reset_blank"):
            self.finish_epoch()
            self._reset(blank=action == "reset_blank")
            self.seen["resets"] += 1
        m = self.model                # a new one after a reset
        pins = self._pins(n, hip_dir, per_edge, glitchy)
        counts, errors = m.fast_ticks(pins)
        flips = self.rng.random((n, 3)) < flip
        codes = self.rng.integers(0, 1024, size=n) if adc % 7 == 0 else np.full(n, adc)
        for t in range(n):
            bits = inputs ^ int(flips[t] @ (1, 2, 4)) if flip else inputs
            v = fw.run_pins(pins[10 * t:10 * t + 10], outer=bool(bits & 1),
                            inner=bool(bits & 2), start=bool(bits & 4), gyro_adc=int(codes[t]))
            steps_before = m.steps
            snap = m.control_tick(bits, int(codes[t]), counts[10 * t + 9], errors[10 * t + 9])
            self._check_tick(v, snap, steps_before)
        o = fw.outputs()
        assert o.tick_ms == m.tick_ms
        assert o.encoder_counts == snap.counts and o.encoder_errors == snap.errors
        assert o.step_count == snap.step_count and o.valve_switch_ons == snap.switch_ons
        assert o.inputs == snap.inputs and o.flags & 3 == snap.param_flags
        assert o.uart_rx_dropped == 0
        self.seen["errors"] += sum(o.encoder_errors)
        self.uart += fw.read_uart()

    def _check_tick(self, v: int, snap, steps_before: int) -> None:
        fw, m = self.fw, self.model
        self.snaps[snap.tick_ms] = snap
        if self.hold:
            self.held.add(snap.tick_ms)
        s, f = fw.state, fw.fault
        assert (v, int(s), int(f)) == (snap.valves, snap.state, snap.fault), (
            f"tick {snap.tick_ms}: library valves {v:#x} {s.name} {f.name}, "
            f"model {snap.valves:#x} {State(snap.state).name} {Fault(snap.fault).name}")
        # the documented invariants, on top of the model's word
        assert (s == State.FAULT) == (f != 0)
        assert bool(v & VALVE_FRONT) == (s == State.INNER_STANCE)
        assert bool(v & VALVE_BACK) == (s == State.OUTER_STANCE)
        assert not (v & VALVE_LATCH_OUTER and v & VALVE_LATCH_INNER)   # one latch at most
        assert not (v & VALVE_LATCH_OUTER) or s == State.INNER_STANCE   # the swing leg's
        assert not (v & VALVE_LATCH_INNER) or s == State.OUTER_STANCE
        self.seen["ticks"] += 1
        self.seen["steps"] += m.steps - steps_before
        if snap.fault and not self.last_fault:
            self.seen[("no_strike", "stuck", "chatter")[snap.fault - 1]] += 1
        self.last_fault = snap.fault

    def finish_epoch(self) -> None:
        """The frames of the run since the last reset: each one equal to the model's tick,
        sequence and flag bit 2 as docs/telemetry.md says, drops only while the UART was held."""
        fw = self.fw
        self.uart += fw.read_uart()
        frames, skipped = decode_frames(bytes(self.uart))
        end = frames[-1].tick_ms if frames else 0
        tail_ok = skipped == 0 or (len(self.uart) - skipped >= 0 and skipped <= 1)
        assert tail_ok, f"{skipped} bytes of no frame"
        got = {f.tick_ms: f for f in frames}
        dropped_before = False
        for tick in range(FRAME_PERIOD, max(self.snaps, default=0) + 1, FRAME_PERIOD):
            snap = self.snaps[tick]
            f = got.get(tick)
            if f is None:
                if tick <= end:       # not merely still on the wire at the end: dropped
                    assert any(t in self.held for t in range(tick - 8, tick + 1)), (
                        f"frame {tick} missing though the UART was not held")
                    dropped_before = True
                    self.seen["dropped"] += 1
                continue
            self.seen["frames"] += 1
            assert f.seq == (tick // FRAME_PERIOD - 1) % 256
            assert (f.format, f.version) == (1, fw.firmware_version)
            assert f.encoder_counts == snap.counts and f.encoder_errors == snap.errors
            assert f.gyro_x16 == snap.gyro_x16
            assert (f.inputs, f.valves, f.state, f.fault) == (snap.inputs, snap.valves,
                                                              snap.state, snap.fault)
            assert f.step_count == snap.step_count and f.valve_switch_ons == snap.switch_ons
            assert f.flags & 3 == snap.param_flags
            assert bool(f.flags & FLAG_UART_OVERFLOW) == dropped_before, f"frame {tick} flags"
        self.uart.clear()

    def run(self) -> dict[str, int]:
        if self.seq["launch_first"]:
            deb = self.model.params["debounce_ms"]
            self.segment((6, deb + 1, 0.0, 0, 1, False, 512, "none", "debounce_ms"))
        for seg in self.seq["segs"]:
            self.segment(seg)
        # let every frame still held or on the wire arrive, then check them all
        self.segment((0, 60, 0.0, 0, 1, False, 512, "release", "debounce_ms"))
        self.finish_epoch()
        return self.seen


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(seq=sequences())
def test_random_inputs_follow_the_documented_model(fw, seq):
    """Random foot switches (held, flipping, bouncing), START, encoders at up to the rated
    speed with missed edges, gyro codes, live parameter changes (accepted and refused),
    a held UART and resets: the library does what docs/firmware.md and docs/telemetry.md
    say, as tests/fw_model.py writes it down, on every control tick and in every frame."""
    if os.environ.get("MAXLOOP_FW_SANITIZED") == "1":
        assert fw.library_path == SANITIZED_LIBRARY_PATH  # the subprocess re-run below
    seen = Run(fw, seq).run()
    event(f"steps: {'1+' if seen['steps'] else '0'}")
    event(f"frames dropped: {'1+' if seen['dropped'] else '0'}")


def test_the_random_driving_reaches_every_path(fw):
    """The generator is worth its examples: a fixed batch of sequences like the strategy's
    walks, refuses parameter blocks, drops frames under a held UART, counts missed edges,
    resets and raises each of the three faults (so a model that never left IDLE, or a
    comparison that never saw a frame, could not pass the test above)."""
    rng = np.random.default_rng(0)
    total: dict[str, int] = {}
    for _ in range(10):
        for k, v in Run(fw, _example(rng)).run().items():
            total[k] = total.get(k, 0) + v
    assert all(v > 0 for v in total.values()), total


@pytest.mark.parametrize("mutation", ["latch_pulse_one_tick_longer", "chatter_one_edge_later",
                                      "hip_swing_either_way", "gyro_period_latched_late",
                                      "launch_stance_checked"])
def test_the_model_comparison_catches_a_one_tick_difference(fw, monkeypatch, mutation):
    """Negative control: a model that differs from the documents by one tick or one count
    fails against the library on the fixed batch, so the passes above mean something."""
    import fw_model

    model = fw_model.FirmwareModel
    if mutation == "latch_pulse_one_tick_longer":
        orig = model._strike_action
        def action(self, stance):
            orig(self, stance)
            self.latch_outer += self.latch_outer > 0
            self.latch_inner += self.latch_inner > 0
        monkeypatch.setattr(model, "_strike_action", action)
    elif mutation == "chatter_one_edge_later":
        orig_set = model.__post_init__
        def post(self):
            orig_set(self)
            self.params = dict(self.params, chatter_edges=self.params["chatter_edges"] + 1)
        monkeypatch.setattr(model, "__post_init__", post)
    elif mutation == "hip_swing_either_way":     # (the exact limits: test_fw_strikes.py)
        orig_c = model._controller
        def controller(self, rising, hip):
            swing = (hip - self.hip_ref + 0x8000) % 0x10000 - 0x8000
            mirrored = (self.hip_ref - swing + 0x8000) % 0x10000 - 0x8000
            need = self.params["strike_hip_counts"]
            orig_c(self, rising, mirrored if need and abs(swing) >= need and swing * (
                1 if self.state == 2 else -1) < 0 else hip)
        monkeypatch.setattr(model, "_controller", controller)
    elif mutation == "launch_stance_checked":    # the launch taken as a strike to check from
        orig_l = model._controller
        def controller(self, rising, hip):
            orig_l(self, rising, hip)
            self.launch_stance = False
        monkeypatch.setattr(model, "_controller", controller)
    else:
        orig_t = model.control_tick
        def tick(self, inputs, adc, counts, errors):
            n = self.gyro_n
            snap = orig_t(self, inputs, adc, counts, errors)
            if snap.gyro_x16 is not None:
                self.gyro_n = n          # the new count one period late
            return snap
        monkeypatch.setattr(model, "control_tick", tick)
    rng = np.random.default_rng(0)
    with pytest.raises(AssertionError):
        for _ in range(10):
            Run(fw, _example(rng)).run()


def _example(rng: np.random.Generator) -> dict:
    """A sequence like the strategy's, drawn with numpy (fixed, not shrunk)."""
    def pick(xs):
        return xs[int(rng.integers(0, len(xs)))]
    params = dict(latch_pulse_ms=int(rng.integers(5, 121)), step_timeout_ms=int(rng.integers(300, 901)),
                  double_support_max_ms=int(rng.integers(20, 301)), launch_delay_ms=int(rng.integers(0, 31)),
                  min_stance_ms=int(rng.integers(50, 401)), strike_hip_counts=int(rng.integers(0, 151)),
                  debounce_ms=int(rng.integers(1, 11)), gyro_avg_samples=pick([1, 2, 4, 8, 16]),
                  chatter_edges=int(rng.integers(2, 9)))
    segs = [(pick([0, 1, 2, 3, 1, 2, 1, 2, 4, 5, 6, 7]), int(rng.integers(1, 251)),
             pick([0.0, 0.0, 0.02, 0.3]), pick([-1, 0, 1]), pick([1, 2, 5, 20]),
             bool(rng.integers(0, 2)), int(rng.integers(0, 1024)), pick(ACTIONS),
             pick(sorted(INVALID))) for _ in range(25)]
    return dict(params=params, launch_first=True, seed=int(rng.integers(0, 2**31)), segs=segs,
                changes=[dict(params) for _ in range(3)])


DRIVER = """
import json, sys
sys.path.insert(0, "tests")
from fw_support import exercise
from maxloop.firmware.firmware import Firmware
fw = Firmware(sanitized=True)
maps = open("/proc/self/maps").read()
seen = exercise(fw, seed=int(sys.argv[1]), control_ticks_total=int(sys.argv[2]))
seen["asan_loaded"] = int("libasan" in maps)
seen["san_library"] = int("libmaxloop_san" in maps)
print("RESULT " + json.dumps(seen))
"""


def _sanitizer_env() -> dict[str, str]:
    assert b"__asan_init" in SANITIZED_LIBRARY_PATH.read_bytes()  # it is instrumented
    env = dict(os.environ)
    env.update(
        LD_PRELOAD=sanitizer_runtime(),
        ASAN_OPTIONS="detect_leaks=0:abort_on_error=0:exitcode=86",  # CPython's own leaks
        UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=87",
        # every Python buffer handed to the library from malloc, so ASan guards it too
        PYTHONMALLOC="malloc",
    )
    return env


def test_the_property_test_passes_on_the_sanitized_build():
    """The hypothesis test above, re-run against ASan/UBSan: no report, same invariants."""
    env = _sanitizer_env()
    env["MAXLOOP_FW_SANITIZED"] = "1"
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "tests/test_fw_properties.py", "-q", "-p", "no:xdist",
         "-p", "no:cacheprovider", "-k", "test_random_inputs_follow_the_documented_model"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=None)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output[-3000:]
    assert "1 passed" in proc.stdout
    assert "runtime error" not in output and "AddressSanitizer" not in output


@pytest.mark.parametrize("seed", [1, 2])
def test_sanitized_build_runs_random_driving_without_a_report(seed):
    env = _sanitizer_env()
    proc = subprocess.run([sys.executable, "-c", DRIVER, str(seed), "40000"], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=300)
    report = proc.stderr[-3000:]
    assert proc.returncode == 0, report
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr, report
    seen = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert seen["asan_loaded"] == 1 and seen["san_library"] == 1
    # the random driving reached the interesting paths
    assert seen["frames"] > 100 and seen["refused"] > 0 and seen["encoder_errors"] > 0
    assert seen["faults"] > 0 and seen["steps"] > 0


def test_the_exercise_driver_is_deterministic():
    from fw_support import exercise

    a, b = Firmware(), Firmware()
    assert exercise(a, 5, 5000) == exercise(b, 5, 5000)


OVERFLOW = """
import ctypes, sys
sys.path.insert(0, "tests")
from maxloop.firmware.firmware import Firmware
fw = Firmware(sanitized=True)
fw.run(10 * 100)                       # two frames received: 74 bytes waiting
small = ctypes.create_string_buffer(8)
fw._lib.ml_read_uart(small, 1000)      # the caller lies about the buffer size
print("NOT CAUGHT")
"""


def test_the_sanitizer_run_would_catch_a_memory_error():
    """Negative control: the same set-up reports a heap overflow the library is made to do,
    so a clean run above means something."""
    proc = subprocess.run([sys.executable, "-c", OVERFLOW], cwd=REPO, env=_sanitizer_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 86, proc.stderr[-2000:]
    assert "heap-buffer-overflow" in proc.stderr and "ml_read_uart" in proc.stderr
    assert "NOT CAUGHT" not in proc.stdout
