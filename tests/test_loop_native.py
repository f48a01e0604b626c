"""The native loop (sim/native/, sim/loop/native.py) walks the same bits as the Python loop.

Every walk here is walked twice, `Cosim(native=False)` and `Cosim(native=True)`, and the two
runs must agree byte for byte: every truth column, the UART stream, the gait, the run's meta,
what observers saw, and the Python objects' state after the run (a walk walked on in the
Python loop after a native run ends where an all-Python one does).
"""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fw_support import sanitizer_runtime

import maxloop.sim.loop.native_lib as native_lib
from maxloop.core.errors import UserError
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.faults import FAULT_KINDS, parse_fault
from maxloop.sim.loop.spread import SOURCES
from maxloop.sim.loop.trace import TRUTH_COLUMNS
from maxloop.sim.plant.dissipation import DissipationObserver
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.floor import Floor
from maxloop.sim.plant.gas import gas_params_of
from maxloop.sim.plant.params import load_params

REPO = Path(__file__).resolve().parents[1]
PARAMS = load_params()
LOOP = load_loop_config()
NO_SPREAD = dataclasses.replace(LOOP, spread=LOOP.spread.without(SOURCES))


class _Seen:
    """An observer of UART reads and heel strikes (no per-step hook: the walk stays native)."""

    def __init__(self) -> None:
        self.uart: list[tuple[bytes, float]] = []
        self.strikes: list[tuple[float, float, int]] = []

    def on_uart(self, data: bytes, t_s: float) -> None:
        self.uart.append((data, t_s))

    def on_heel_strike(self, cosim, strike) -> None:
        # what a strike observer reads of the cosim must be current at the strike
        self.strikes.append((strike.t_s, cosim.robot.t_s, cosim.robot.pneumatics.valves))


# the knee as built, its figures all on, and a latch delay equal to the firmware's 60 ms pulse
KNEE_AS_BUILT = PARAMS.replace(
    knee=dataclasses.replace(PARAMS.knee, latch_play_rad=0.05, coulomb_friction_nm=0.03,
                             viscous_damping_nms_rad=0.005),
    latch=dataclasses.replace(PARAMS.latch, cylinder_delay_s=0.06))


def _walk(native_loop: bool, *, seed=0, loop=LOOP, runs=((8.0, None),), observer=False,
          params=PARAMS, **kw):
    seen = _Seen() if observer else None
    cosim = Cosim(params, loop, seed=seed, native=native_loop,
                  observers=[seen] if seen else None, **kw)
    results = []
    for max_time_s, max_steps in runs:
        results.append(cosim.run(max_time_s=max_time_s, max_steps=max_steps))
    return cosim, results, seen


def _same(a, b) -> None:
    (ca, ra, sa), (cb, rb, sb) = a, b
    for x, y in zip(ra, rb):
        assert set(x.truth) == set(y.truth) >= set(TRUTH_COLUMNS)
        for name in x.truth:
            u, v = np.asarray(x.truth[name]), np.asarray(y.truth[name])
            assert u.dtype == v.dtype and u.tobytes() == v.tobytes(), name
        assert x.uart == y.uart and len(x.uart) > 0
        assert x.gait.summary() == y.gait.summary()
        assert x.gait.heel_strikes == y.gait.heel_strikes
        assert x.meta == y.meta
    assert ca.status == cb.status and ca.robot.t_s == cb.robot.t_s
    assert ca.robot.state == cb.robot.state
    assert ca.robot.pneumatics.events == cb.robot.pneumatics.events
    assert ca.sensors.encoders.last_counts == cb.sensors.encoders.last_counts
    if sa is not None:
        assert sa.uart == sb.uart and sa.strikes == sb.strikes and sa.strikes
    for oa, ob, x, y in zip(ca.observers, cb.observers, ra, rb):
        if isinstance(oa, GasObserver):
            assert oa.summary(x) == ob.summary(y)


def _walk_metered(native_loop: bool, co2_kg: float | None, seconds: float):
    cosim = Cosim(PARAMS, LOOP, seed=9, native=native_loop, observers=[GasObserver(co2_kg)])
    result = cosim.run(max_time_s=seconds)
    return cosim, [result], None


def test_the_gas_account_walks_natively_to_the_bit():
    """The gas account's C twin (sim/native/gas.c): a full canister, and one that fails
    within the walk (the second stage's pressure falls, the muscles fill to less)."""
    python, fast = _walk_metered(False, None, 6.0), _walk_metered(True, None, 6.0)
    assert fast[1][0].loop == "native" and fast[0].native_loop().gas_observer is not None
    _same(python, fast)
    gas = gas_params_of(PARAMS)
    failing_kg = gas.stage2_pa * gas.canister_volume_m3 / gas.rt_j_per_kg + 0.5e-3
    python, fast = _walk_metered(False, failing_kg, 12.0), _walk_metered(True, failing_kg, 12.0)
    _same(python, fast)
    supply = fast[1][0].truth["supply_mpa"]
    assert supply[0] == pytest.approx(0.6) and supply[-1] < 0.55     # it did fail
    assert fast[0].robot.pneumatics.supply_mpa == python[0].robot.pneumatics.supply_mpa < 0.55


@pytest.mark.parametrize("case", ["spread", "no_spread", "standing", "step_target", "fall",
                                  "rough_floor", "observer", "knee_as_built"])
def test_native_walk_is_the_python_walk_to_the_bit(case):
    kw = {
        "spread": dict(seed=0),
        "no_spread": dict(seed=1, loop=NO_SPREAD),
        "standing": dict(seed=2, launch="standing"),
        "step_target": dict(seed=3, runs=((30.0, 5),)),
        "fall": dict(seed=4, valve_mask=0x0B, runs=((10.0, None),)),   # no outer latch: it falls
        "rough_floor": dict(seed=5, floor=Floor.random(7, amplitude_m=0.0015)),
        "observer": dict(seed=6, observer=True),
        "knee_as_built": dict(seed=7, params=KNEE_AS_BUILT),
    }[case]
    python, fast = _walk(False, **kw), _walk(True, **kw)
    assert [r.loop for r in fast[1]] == ["native"] * len(fast[1])
    assert [r.loop for r in python[1]] == ["python"] * len(python[1])
    _same(python, fast)
    if case == "fall":
        assert fast[1][0].gait.fell


def test_a_walk_goes_on_across_runs_and_loops():
    """Two runs on one cosim (the basin's and survival's launch: a mask, then none), the
    second in the other loop: the Python objects carry the state across."""
    def two(first_native: bool, second_native: bool):
        cosim = Cosim(PARAMS, LOOP, seed=8, valve_mask=0x0B, native=first_native)
        a = cosim.run(max_time_s=0.3)
        cosim.valve_mask = 0x0F
        cosim.native = second_native
        b = cosim.run(max_time_s=6.0)
        return cosim, [a, b], None

    reference = two(False, False)
    _same(reference, two(True, True))
    _same(reference, two(True, False))
    _same(reference, two(False, True))


# one fault of each kind, at 1 s, with the names its keys need (sim/loop/faults.py)
_FAULT_NAMES = {"foot": "foot=outer", "encoder": "encoder=hip", "valve": "valve=front"}
_ONE_OF_EACH = [f"{kind}:" + "".join(_FAULT_NAMES[k] + "," for k in keys if k in _FAULT_NAMES) + "at=1"
                for kind, keys in FAULT_KINDS.items()]


@pytest.mark.parametrize("specs", [(spec,) for spec in _ONE_OF_EACH] + [
    ("switch-bounce:foot=inner,ms=80,at=0.5", "switch-stuck-closed:foot=inner,at=3"),  # one switch, two
    ("push:j=-2,at=1.5", "brownout:at=2.5", "supply-drift:mpa_per_s=-0.05,at=0.5"),
    ("switch-bounce:foot=outer,at=0.5", "encoder-noise:encoder=hip,p=0.05,at=0.5",   # a stream each
     "uart-corrupt:p=0.01,at=1", "encoder-noise:encoder=inner_knee,at=2")])
def test_a_faulty_walk_walks_in_the_engine_to_the_bit(specs):
    """Every fault kind inside the engine (sim/native/faults.c; the UART's on the byte stream):
    the Python loop's walk, and its report (when the firmware noticed, and how it ended)."""
    faults = tuple(parse_fault(x) for x in specs)
    kw = dict(seed=0, faults=faults, runs=((4.0, None),))
    python, fast = _walk(False, **kw), _walk(True, **kw)
    assert fast[1][0].loop == "native" and python[1][0].loop == "python"
    _same(python, fast)
    assert fast[0].faults.report() == python[0].faults.report()
    assert [f.on for f in fast[0].faults.items] == [True] * len(faults)


def test_a_faulty_walk_goes_on_across_runs_and_loops():
    """The faults' state (started, noticed, frozen levels, draws) is carried across runs."""
    def two(first_native: bool, second_native: bool):
        faults = (parse_fault("encoder-noise:encoder=inner_knee,p=0.2,at=0.8"),
                  parse_fault("gyro-stuck:at=1.5"), parse_fault("valve-stuck-shut:valve=back,at=2.5"))
        cosim = Cosim(PARAMS, LOOP, seed=12, faults=faults, native=first_native)
        a = cosim.run(max_time_s=2.0)
        cosim.native = second_native
        b = cosim.run(max_time_s=2.0)
        return cosim, [a, b], None

    reference = two(False, False)
    for first, second in ((True, True), (True, False), (False, True)):
        other = two(first, second)
        _same(reference, other)
        assert other[0].faults.report() == reference[0].faults.report()


def test_the_dissipation_account_walks_in_the_engine_to_the_bit():
    """sim/native/dissipation.c against DissipationObserver.on_step: the totals, the per-step
    figures of the summary (booked at the heel strikes), and the account carried across two
    runs in either loop; with the gas account beside it, as `maxloop sim --dissipation` walks."""
    def two(first_native: bool, second_native: bool):
        account = DissipationObserver()
        cosim = Cosim(PARAMS, LOOP, seed=15, native=first_native, observers=[account, GasObserver(None)])
        a = cosim.run(max_time_s=3.0)
        cosim.native = second_native
        b = cosim.run(max_time_s=5.0)
        return cosim, [a, b], None

    reference = two(False, False)
    assert [r.loop for r in two(True, True)[1]] == ["native", "native"]
    for first, second in ((True, True), (True, False), (False, True)):
        other = two(first, second)
        _same(reference, other)
        mine, theirs = other[0].observers[0], reference[0].observers[0]
        assert mine.totals == theirs.totals and mine.last_events == theirs.last_events
        assert mine.summary(other[1][1]) == theirs.summary(reference[1][1])
    assert reference[0].observers[0].summary(reference[1][1])["dissipation"]["steps"] > 3


class _EveryStep:
    """An observer of every step the engine does not walk: called back after each step."""

    def __init__(self) -> None:
        self.seen: list[tuple] = []

    def on_step(self, cosim) -> None:
        r = cosim.robot
        self.seen.append((r.t_s, r.state, r.foot_forces_n, r.pneumatics.p_front_mpa, r.outer_latched,
                          tuple(cosim.sensors.counts), cosim.valves.applied))


def test_an_observer_of_every_step_is_called_back_with_the_state_of_the_step():
    """The engine's callback slot: a Python `on_step` sees after each step what it sees in the
    Python loop (the plant, the sensors, the valves), and a subclass of
    an engine part that overrides `on_step` is called back too, beside the part itself."""
    class Metered(GasObserver):
        def on_step(self, cosim):
            super().on_step(cosim)

    def walk(native: bool):
        observers = [_EveryStep(), GasObserver(None), Metered(None)]
        cosim = Cosim(PARAMS, LOOP, seed=16, native=native, observers=observers)
        result = cosim.run(max_time_s=3.0)
        return cosim, [result], None

    python, fast = walk(False), walk(True)
    assert fast[1][0].loop == "native"
    _same(python, fast)
    a, b = python[0].observers, fast[0].observers
    assert a[0].seen == b[0].seen and len(b[0].seen) == 3000
    assert a[2].summary(python[1][0]) == b[2].summary(fast[1][0]) == b[1].summary(fast[1][0])


class _OtherFirmware:
    """A firmware the engine has no entry points for (the interface, not the class)."""

    def __init__(self) -> None:
        from maxloop.firmware.firmware import Firmware
        self._fw = Firmware()

    def __getattr__(self, name):
        return getattr(self._fw, name)


def test_runs_the_native_loop_cannot_walk_stay_in_python():
    assert Cosim(PARAMS, LOOP, seed=0, firmware=_OtherFirmware()).run(max_time_s=1.0).loop == "python"
    plain = Cosim(PARAMS, LOOP, seed=0)
    assert plain.run(max_time_s=1.0).loop == "native"
    with pytest.raises(UserError, match="native"):
        Cosim(PARAMS, LOOP, seed=0, native=True, firmware=_OtherFirmware()).run(max_time_s=0.1)


def test_the_random_blocks_are_the_single_draws():
    """The sensors draw bounce levels and valve delays in blocks that the C side can read;
    that gives the numbers one draw at a time gave only because numpy's bounded integers and
    uniforms consume the generator value by value. If numpy changed that, this fails."""
    one, block = np.random.default_rng(3), np.random.default_rng(3)
    assert [int(one.integers(2)) for _ in range(300)] == block.integers(2, size=300).tolist()
    assert [one.uniform(0.0, 4.0) for _ in range(300)] == block.uniform(0.0, 4.0, 300).tolist()


def test_a_missing_native_library_is_one_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(native_lib, "LIBRARY_PATH", tmp_path / "libmaxloop_sim.so")
    monkeypatch.setattr(native_lib, "_library", None)
    with pytest.raises(UserError, match="make lib"):
        Cosim(PARAMS, LOOP, seed=0).run(max_time_s=0.1)


def test_the_loaded_library_is_the_one_asked_for():
    """With MAXLOOP_NATIVE_SANITIZED=1 (the test below) the walks above run on the ASan/UBSan
    build: this makes sure of it there, and of the plain build here."""
    native_lib.library()
    maps = open("/proc/self/maps").read()
    sanitized = os.environ.get("MAXLOOP_NATIVE_SANITIZED") == "1"
    assert ("libmaxloop_sim_san.so" in maps) == sanitized
    assert ("libmaxloop_sim.so" in maps) != sanitized


def test_the_native_walks_pass_on_the_sanitized_build():
    """Every walk of this file again, the parts' tests and the golden walks (every kind, and
    `make sim`'s), the engine built with ASan and UBSan: no report, the same bits."""
    env = dict(os.environ, LD_PRELOAD=sanitizer_runtime(), MAXLOOP_NATIVE_SANITIZED="1",
               ASAN_OPTIONS="detect_leaks=0:abort_on_error=0:exitcode=86",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=87", PYTHONMALLOC="malloc")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "tests/test_loop_native.py", "tests/test_native_parts.py",
         "tests/test_golden_walks.py", "-q", "-p", "no:xdist",
         "-p", "no:cacheprovider", "-k", "not sanitized_build"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=1800)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output[-3000:]
    assert " passed" in proc.stdout and "failed" not in proc.stdout
    assert "runtime error" not in output and "AddressSanitizer" not in output


def test_a_walked_cosim_is_freed_as_soon_as_it_is_dropped():
    """No reference cycle through the native loop: a study walks thousands of cosims, and one
    left to the cyclic collector keeps its space and firmware (a private library copy, if
    another is alive) until that runs, at any allocation."""
    import gc
    import weakref
    cosim = Cosim(PARAMS, LOOP, seed=0, observers=[GasObserver(None)])
    assert cosim.run(max_time_s=0.5).loop == "native"
    gone, firmware_gone = weakref.ref(cosim), weakref.ref(cosim.fw)
    enabled = gc.isenabled()
    gc.disable()
    try:
        del cosim
        assert gone() is None and firmware_gone() is None
    finally:
        if enabled:
            gc.enable()
