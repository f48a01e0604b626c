"""Invariants under random input sequences (hypothesis), and the same driving on the
AddressSanitizer/UndefinedBehaviorSanitizer build in a subprocess."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from binding.firmware import (
    SANITIZED_LIBRARY_PATH,
    VALVE_BACK,
    VALVE_FRONT,
    VALVE_LATCH_INNER,
    VALVE_LATCH_OUTER,
    Firmware,
    State,
)

REPO = Path(__file__).resolve().parents[1]
WALKING = (State.INNER_STANCE, State.OUTER_STANCE)

# (inputs byte, control ticks): mostly foot-switch patterns, START now and then
segments = st.lists(
    st.tuples(st.sampled_from([0, 1, 2, 3, 1, 2, 1, 2, 4, 5, 6, 7]), st.integers(1, 150)),
    min_size=1,
    max_size=40,
)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    launch_first=st.booleans(),
    segs=segments,
    pulse=st.integers(5, 120),
    debounce=st.integers(1, 10),
    timeout=st.integers(300, 800),
    double=st.integers(20, 300),
)
def test_random_inputs_keep_the_valve_invariants(
    fw, launch_first, segs, pulse, debounce, timeout, double
):
    if os.environ.get("MAXLOOP_FW_SANITIZED") == "1":
        assert fw.library_path == SANITIZED_LIBRARY_PATH  # the subprocess re-run below
    fw.reset()
    fw.set_params(latch_pulse_ms=pulse, debounce_ms=debounce, step_timeout_ms=timeout,
                  double_support_max_ms=double)
    tick, prev_state, steps = 0, State.IDLE, 0
    entry = {State.INNER_STANCE: None, State.OUTER_STANCE: None}
    if launch_first:
        segs = [(6, debounce + 1)] + segs  # INNER + START: a launch
    for inputs, n in segs:
        fw.set_inputs(outer=bool(inputs & 1), inner=bool(inputs & 2), start=bool(inputs & 4))
        for _ in range(n):
            tick += 1
            v = fw.run(10)
            s = fw.state
            # the state is always a defined one, and FAULT exactly when a fault code is set
            assert s in State.__members__.values()
            assert (s == State.FAULT) == (fw.fault != 0)
            # muscles follow the stance: FRONT only in INNER_STANCE, BACK only in OUTER_STANCE
            assert bool(v & VALVE_FRONT) == (s == State.INNER_STANCE)
            assert bool(v & VALVE_BACK) == (s == State.OUTER_STANCE)
            assert not (v & VALVE_FRONT and v & VALVE_BACK)
            if s not in WALKING:
                entry = {State.INNER_STANCE: None, State.OUTER_STANCE: None}
            elif s != prev_state:
                entry[s] = tick
                steps += prev_state in WALKING
            # each latch pulse runs exactly `pulse` ticks from its stance entry, and ends
            for stance, bit in ((State.INNER_STANCE, VALVE_LATCH_OUTER),
                                (State.OUTER_STANCE, VALVE_LATCH_INNER)):
                e = entry[stance]
                assert bool(v & bit) == (e is not None and tick - e < pulse)
            prev_state = s
    assert fw.step_count == steps
    event(f"walked {'1+' if steps else 'no'} steps")


def _sanitizer_runtime() -> str:
    libs = []
    for name in ("libasan.so", "libubsan.so"):
        path = subprocess.run(["gcc", f"-print-file-name={name}"], capture_output=True,
                              text=True, check=True).stdout.strip()
        if not os.path.isabs(path):
            pytest.fail(f"gcc has no {name}: the sanitized build cannot be exercised")
        libs.append(os.path.realpath(path))
    return ":".join(libs)


DRIVER = """
import json, sys
sys.path.insert(0, "tests")
from fw_support import exercise
from binding.firmware import Firmware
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
        LD_PRELOAD=_sanitizer_runtime(),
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
         "-p", "no:cacheprovider", "-k", "test_random_inputs_keep_the_valve_invariants"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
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
from binding.firmware import Firmware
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
