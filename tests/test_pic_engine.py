"""The PIC image in the engine: the gpsim shim's `pil_step_pins`/`pil_read_uart` behind the
engine's firmware function pointers (sim/loop/native.py ENTRY_POINTS), against the oracle walk
(tests/oracle/walk.py) walking the same image: the same bits, faults included (polled through
`pil_status`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.faults import parse_fault
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.params import load_params

pytestmark = pytest.mark.pic

ROOT = Path(__file__).resolve().parents[1]
if not (ROOT / "build" / "pic16f877" / "maxloop.cod").is_file() or not (
        ROOT / "build" / "pil" / "libmaxloop_pil.so").is_file():
    pytest.skip("needs the PIC image and the gpsim shim: run make firmware pil", allow_module_level=True)

PARAMS, LOOP = load_params(), load_loop_config()


@pytest.fixture(scope="module")
def pic():
    from maxloop.firmware.pic import PicFirmware
    return PicFirmware()


class _Run:
    """The oracle walk's result in the shape the tests below read (truth, uart, faults)."""

    def __init__(self, walk, result) -> None:
        self.truth, self.uart, self.faults = result.truth, result.uart, walk.faults


def _walk(pic, engine: bool, **kw):
    if engine:
        cosim = Cosim(PARAMS, LOOP, seed=3, firmware=pic, **kw)
        return cosim, cosim.run(max_time_s=4.0)
    from oracle import energy
    from oracle.walk import OracleWalk
    kw = dict(kw, observers=[energy.GasObserver(None) for _ in kw.get("observers", ())])
    walk = OracleWalk(PARAMS, LOOP, seed=3, firmware=pic, **kw)
    return walk, _Run(walk, walk.run(max_time_s=4.0))


def _noticed(faults) -> list:
    return [(f.on, f.detected_s, f.fault_code, f.state_after) for f in faults.items]


@pytest.mark.parametrize("kw", [
    {},
    {"observers": [GasObserver(None)],
     "faults": (parse_fault("gyro-bias:rad_s=0.4,at=1.5"), parse_fault("uart-corrupt:p=0.01,at=1"))},
], ids=["plain", "gas_and_faults"])
def test_the_pic_walks_in_the_engine_as_in_the_oracle_walk(pic, kw):
    if "observers" in kw:                       # a fresh observer for each walk
        make = lambda: dict(kw, observers=[GasObserver(None)])
    else:
        make = lambda: dict(kw)
    (slow_cosim, slow), (fast_cosim, fast) = _walk(pic, False, **make()), _walk(pic, True, **make())
    assert set(slow.truth) == set(fast.truth)
    for name in slow.truth:
        a, b = np.asarray(slow.truth[name]), np.asarray(fast.truth[name])
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert slow.uart == fast.uart and len(fast.uart) > 0
    assert len(fast.gait.steps) > 2
    if fast_cosim.faults is not None:
        assert _noticed(fast_cosim.faults) == _noticed(slow_cosim.faults)


def test_a_pic_brownout_is_reset_by_python_before_its_step(pic):
    """The PIC's reset needs Python (its EEPROM, the period's timing): the engine returns
    before the step the brown-out is due in; the walk is the oracle's."""
    walks = [_walk(pic, native, faults=(parse_fault("brownout:at=1"), parse_fault("push:j=1,at=1")))
             for native in (False, True)]
    (slow_cosim, slow), (fast_cosim, fast) = walks
    for name in slow.truth:
        assert np.asarray(slow.truth[name]).tobytes() == np.asarray(fast.truth[name]).tobytes(), name
    assert slow.uart == fast.uart
    assert _noticed(fast_cosim.faults) == _noticed(slow_cosim.faults)
    t, state = fast.truth["t_s"], fast.truth["fw_state"]
    assert state[(t > 0.9) & (t < 1.0)].min() > 0 and state[t > 1.0][0] == 0   # walking, then IDLE
