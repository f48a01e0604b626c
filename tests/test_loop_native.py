"""The engine (sim/native/, sim/loop/native.py) walks the same bits as the oracle walk
(tests/oracle/walk.py: the closed loop in Python over the per-step oracles, which was the
Python loop until the engine took every walk over).

Every walk here is walked both ways and the two must agree byte for byte: every truth column
(the accounts' too), the UART stream, the heel strikes, what observers saw, and the state
the engine's views read after the walk.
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

import maxloop.sim.plant.engine as native_lib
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
from oracle import dissipation as oracle_dissipation
from oracle import energy as oracle_energy
from oracle.walk import OracleWalk

REPO = Path(__file__).resolve().parents[1]
PARAMS = load_params()
LOOP = load_loop_config()
NO_SPREAD = dataclasses.replace(LOOP, spread=LOOP.spread.without(SOURCES))


class _Seen:
    """An observer of UART reads and heel strikes (no per-step hook)."""

    def __init__(self) -> None:
        self.uart: list[tuple[bytes, float]] = []
        self.strikes: list[tuple[float, float, int]] = []

    def on_uart(self, data: bytes, t_s: float) -> None:
        self.uart.append((data, t_s))

    def on_heel_strike(self, cosim, strike) -> None:
        # what a strike observer reads of the cosim must be current at the strike
        self.strikes.append((strike.t_s, cosim.robot.t_s, cosim.robot.pneumatics.valves))


class _EveryStep:
    """An observer of every step: called back after each (the engine's callback slot)."""

    def __init__(self) -> None:
        self.seen: list[tuple] = []

    def on_step(self, cosim) -> None:
        r = cosim.robot
        self.seen.append((r.t_s, r.state, r.foot_forces_n, r.pneumatics.p_front_mpa, r.outer_latched,
                          tuple(cosim.sensors.counts), cosim.valves.applied))


# the knee as built, its figures all on, and a latch delay equal to the firmware's 60 ms pulse
KNEE_AS_BUILT = PARAMS.replace(
    knee=dataclasses.replace(PARAMS.knee, latch_play_rad=0.05, coulomb_friction_nm=0.03,
                             viscous_damping_nms_rad=0.005),
    latch=dataclasses.replace(PARAMS.latch, cylinder_delay_s=0.06))
# the ideal knee and rigid latch (the default's knee before it was the knee as built)
IDEAL_KNEE = PARAMS.replace(knee=dataclasses.replace(PARAMS.knee, latch_play_rad=0.0, coulomb_friction_nm=0.0,
                                                     viscous_damping_nms_rad=0.0))


def _both(*, seed=0, loop=LOOP, max_time_s=8.0, max_steps=None, observers=(), params=PARAMS, **kw):
    """(engine cosim, its result), (oracle walk, its result): the same walk both ways;
    `observers`: factories, (product class, oracle class) or one class for both."""
    def made(which: int):
        return [o[which]() if isinstance(o, tuple) else o() for o in observers]
    cosim = Cosim(params, loop, seed=seed, observers=made(0), **kw)
    result = cosim.run(max_time_s=max_time_s, max_steps=max_steps)
    walk = OracleWalk(params, loop, seed=seed, observers=made(1), **kw)
    return (cosim, result), (walk, walk.run(max_time_s=max_time_s, max_steps=max_steps))


def _same(engine, oracle) -> None:
    (cosim, r), (walk, w) = engine, oracle
    assert set(r.truth) == set(w.truth) >= set(TRUTH_COLUMNS)
    for name in r.truth:
        u, v = np.asarray(r.truth[name]), np.asarray(w.truth[name])
        assert u.dtype == v.dtype and u.tobytes() == v.tobytes(), name
    assert r.uart == w.uart and len(r.uart) > 0
    assert r.gait.heel_strikes == tuple(w.heel_strikes) or list(r.gait.heel_strikes) == w.heel_strikes
    assert cosim.status == w.status and cosim.robot.t_s == walk.robot.t_s
    assert cosim.robot.state == walk.robot.state
    assert cosim.robot.pneumatics.events == walk.robot.pneumatics.events
    assert cosim.sensors.encoders.last_counts == walk.sensors.encoders.last_counts
    assert cosim.valves.applied == walk.valves.applied
    for a, b in zip(cosim.observers, walk.observers):
        for name in ("uart", "strikes", "seen"):
            if hasattr(a, name):
                assert getattr(a, name) == getattr(b, name) and getattr(a, name), name


_GAS = (lambda: GasObserver(None), lambda: oracle_energy.GasObserver(None))


def test_the_gas_account_walks_in_the_engine_to_the_bit():
    """The gas account (sim/native/gas.c): a full canister, and one that fails within the walk
    (the second stage's pressure falls, the muscles fill to less)."""
    engine, oracle = _both(seed=9, max_time_s=6.0, observers=[_GAS])
    _same(engine, oracle)
    assert engine[0].observers[0].summary(engine[1]) == oracle[0].observers[0].summary(engine[1])
    gas = gas_params_of(PARAMS)
    failing_kg = gas.stage2_pa * gas.canister_volume_m3 / gas.rt_j_per_kg + 0.5e-3
    failing = (lambda: GasObserver(failing_kg), lambda: oracle_energy.GasObserver(failing_kg))
    engine, oracle = _both(seed=9, max_time_s=12.0, observers=[failing])
    _same(engine, oracle)
    supply = engine[1].truth["supply_mpa"]
    assert supply[0] == pytest.approx(0.6) and supply[-1] < 0.55     # it did fail
    assert engine[0].robot.pneumatics.supply_mpa == oracle[0].robot.pneumatics.supply_mpa < 0.55


@pytest.mark.parametrize("case", ["spread", "no_spread", "standing", "step_target", "fall",
                                  "rough_floor", "observer", "knee_as_built", "ideal_knee"])
def test_the_engine_walk_is_the_oracle_walk_to_the_bit(case):
    kw = {
        "spread": dict(seed=0),
        "no_spread": dict(seed=1, loop=NO_SPREAD),
        "standing": dict(seed=2, launch="standing"),
        "step_target": dict(seed=3, max_time_s=30.0, max_steps=5),
        "fall": dict(seed=4, valve_mask=0x0B, max_time_s=10.0),   # no outer latch: it falls
        "rough_floor": dict(seed=5, floor=Floor.random(7, amplitude_m=0.0015)),
        "observer": dict(seed=6, observers=[_Seen]),
        "knee_as_built": dict(seed=7, params=KNEE_AS_BUILT),
        "ideal_knee": dict(seed=7, params=IDEAL_KNEE),
    }[case]
    engine, oracle = _both(**kw)
    _same(engine, oracle)
    if case == "fall":
        assert engine[1].gait.fell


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
    the oracle's walk, and when the firmware noticed each fault and how."""
    faults = tuple(parse_fault(x) for x in specs)
    engine, oracle = _both(seed=0, faults=faults, max_time_s=4.0)
    _same(engine, oracle)
    mine, theirs = engine[0].faults.items, oracle[0].faults.items
    assert [(f.on, f.detected_s, f.fault_code, f.state_after) for f in mine] == \
        [(f.on, f.detected_s, f.fault_code, f.state_after) for f in theirs]
    assert [f.on for f in mine] == [True] * len(faults)


@pytest.mark.parametrize("knee", ["ideal", "as_built"])
def test_the_dissipation_account_walks_in_the_engine_to_the_bit(knee):
    """sim/native/dissipation.c against its oracle: the totals, the last step's events and the
    per-step figures of the summary (booked at the heel strikes), with the gas account beside
    it, as `maxloop sim --dissipation` walks; with the default's ideal knee and the knee as
    built (its friction and damping booked from their constraints' impulses)."""
    params = {"ideal": IDEAL_KNEE, "as_built": KNEE_AS_BUILT}[knee]
    engine, oracle = _both(seed=15, max_time_s=8.0, params=params,
                           observers=[(DissipationObserver, oracle_dissipation.DissipationObserver), _GAS])
    _same(engine, oracle)
    mine, theirs = engine[0].observers[0], oracle[0].observers[0]
    assert mine.totals == theirs.totals and mine.last_events == theirs.last_events
    assert mine.summary(engine[1]) == theirs.summary(engine[1])
    assert mine.summary(engine[1])["dissipation"]["steps"] > 3
    assert (mine.totals["knee_friction_loss_j"] > 0.0) == (knee == "as_built")


def test_an_observer_of_every_step_is_called_back_with_the_state_of_the_step():
    """The engine's callback slot: a Python `on_step` sees after each step what it sees in the
    oracle walk (the plant, the sensors, the valves), beside the engine's gas account."""
    engine, oracle = _both(seed=16, max_time_s=3.0, observers=[_EveryStep, _GAS])
    _same(engine, oracle)
    assert len(engine[0].observers[0].seen) == 3000


def test_a_walk_goes_on_across_runs():
    """Two runs on one cosim (the basin's and survival's launch: a mask, then none): the
    engine's struct carries the state across, and the second run starts where the first ended.
    The ideal knee: with the knee as built, the push launch with its LATCH_OUTER pulse masked
    keeps the swing knee straight and scuffs at 1.35 s, and the second run would end there."""
    cosim = Cosim(IDEAL_KNEE, LOOP, seed=8, valve_mask=0x0B)
    a = cosim.run(max_time_s=0.3)
    end = cosim.robot.state
    cosim.valves.mask = 0x0F
    b = cosim.run(max_time_s=2.0)
    assert a.truth["t_s"][-1] == pytest.approx(0.3) and len(b.truth["t_s"]) == 2300   # the trace goes on
    assert end != cosim.robot.state and cosim.steps_run == 2300 and cosim.robot.t_s == pytest.approx(2.3)


def test_two_accounts_of_a_kind_in_one_walk_are_one_clear_error():
    with pytest.raises(UserError, match="one"):
        Cosim(PARAMS, LOOP, seed=0, observers=[GasObserver(None), GasObserver(None)]).run(max_time_s=0.1)


class _OtherFirmware:
    """A firmware the engine has no entry points for (the interface, not the class)."""

    def __init__(self) -> None:
        from maxloop.firmware.firmware import Firmware
        self._fw = Firmware()

    def __getattr__(self, name):
        return getattr(self._fw, name)


def test_a_firmware_the_engine_has_no_entry_points_for_is_one_clear_error():
    with pytest.raises(UserError, match="neither the host library nor the PIC image"):
        Cosim(PARAMS, LOOP, seed=0, firmware=_OtherFirmware())


def test_the_random_blocks_are_the_single_draws():
    """The streams draw bounce levels and valve delays in blocks that the engine reads;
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
    assert cosim.run(max_time_s=0.5).sim_s > 0
    gone, firmware_gone = weakref.ref(cosim), weakref.ref(cosim.fw)
    enabled = gc.isenabled()
    gc.disable()
    try:
        del cosim
        assert gone() is None and firmware_gone() is None
    finally:
        if enabled:
            gc.enable()
