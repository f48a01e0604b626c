"""The PIC16F877 image (build/pic16f877/maxloop.cod) run in gpsim against the host build.

The same input script drives both: the host library through binding.firmware, and the PIC's
pins through gpsim stimuli at exact instruction cycles (foot switches active low on
RB0-RB2, encoder channels on RD0-RD7, the gyro at 2.5 V on AN0). What the PIC does is read
back from its pins and its UART: PORTC writes (the valves), TXREG writes (with their cycles)
and the bytes gpsim's USART receiver decoded on RC6.

Timing: the PIC's fast tick k fires 500 k cycles after the firmware starts Timer2 (the
logged T2CON write, t0); its control tick m at t0 + 5000 m, plus the main loop's latency.
An input that the host sees from control tick m + 1 on changes on the PIC at
t0 + 5000 m + 4000: after tick m has read its inputs, before tick m + 1 does.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from maxloop.host import pic_eeprom
from maxloop.firmware.firmware import Firmware
from maxloop.host.gpsim import GpsimResult, GpsimScript, TCY_HZ
from maxloop.host.telemetry import Frame, decode_all

pytestmark = pytest.mark.pic

ROOT = Path(__file__).resolve().parents[1]
COD = ROOT / "build" / "pic16f877" / "maxloop.cod"
CONTROL_TCY = TCY_HZ // 1000          # 5000 cycles per 1 ms control tick
FAST_TCY = CONTROL_TCY // 10          # 500 cycles per fast tick (10 kHz)
INPUT_PHASE_TCY = 4000                # where in a control period a PIC input changes
GYRO_VOLTS, GYRO_CODE = 2.5, 511      # 2.5 V of 5 V on the 10-bit ADC: floor(1023 / 2)
PORTC, TXREG, T2CON = 0x07, 0x19, 0x12
IN_OUTER, IN_INNER, IN_START = 1, 2, 4
SWITCH_PINS = (("portb0", IN_OUTER), ("portb1", IN_INNER), ("portb2", IN_START))

if not COD.is_file() or shutil.which("gpsim") is None:
    pytest.skip("needs the PIC image and gpsim: run make firmware", allow_module_level=True)


# ---- the input script ---------------------------------------------------------------------

# (ms, inputs byte from then on). A launch on the outer foot, five heel strikes alternating
# inner/outer with the stance foot lifting 50 ms later, and one bouncing contact (2 ms on,
# 1 ms off, then closed: the 5 ms debounce must take it as one strike). The strikes are
# 400 ms apart (over min_stance_ms) and the hip encoder swings 100 counts the step's way
# before each (WALK_HIP), so all five are plausible (docs/firmware.md "Strikes").
WALK_SCRIPT = (
    (0, 0),
    (50, IN_OUTER),
    (80, IN_OUTER | IN_START),
    (110, IN_OUTER),
    (400, IN_OUTER | IN_INNER), (450, IN_INNER),
    (800, IN_OUTER | IN_INNER), (850, IN_OUTER),
    (1200, IN_OUTER | IN_INNER), (1250, IN_INNER),
    (1600, IN_OUTER | IN_INNER), (1650, IN_OUTER),
    (2000, IN_OUTER | IN_INNER), (2002, IN_OUTER), (2003, IN_OUTER | IN_INNER),
    (2050, IN_INNER),
)
# (start ms, hip counts): one count per 2 ms from then on; down before an INNER strike, up
# before an OUTER one
WALK_HIP = ((150, -100), (450, +100), (850, -100), (1250, +100), (1650, -100))
WALK_MS = 2300


def hip_pins(moves, total_ms: int) -> np.ndarray:
    """Encoder pin bytes per fast tick: the hip encoder (RD0, RD1) stepping one count per
    2 ms through each (start ms, counts) move, the other encoders still. Each edge comes on
    the 8th fast tick of a control period, after the PIC's frame tick has read the counts
    (a frame samples them over its first ~4 fast ticks), so both builds send the same."""
    gray = (0, 1, 3, 2)
    count = np.zeros(10 * total_ms, dtype=np.int64)
    for start, counts in moves:
        k = np.arange(10 * total_ms) - 10 * start - 8
        count += np.sign(counts) * np.clip(k // 20 + 1, 0, abs(counts))
    return np.array([gray[c % 4] for c in count], dtype=np.uint8)


def inputs_at(script, ms: int) -> int:
    level = 0
    for t, v in script:
        if t <= ms:
            level = v
    return level


@dataclass(frozen=True)
class HostRun:
    valve_events: list[tuple[int, int]]   # (control tick number, valves byte from then on)
    frames: list[Frame]
    counts: tuple[int, int, int, int]
    errors: tuple[int, int, int, int]


def run_host(script, total_ms: int, pins_per_fast_tick: np.ndarray | None = None,
             stored: pic_eeprom.EepromParams | None = None, blank: bool = False) -> HostRun:
    fw = Firmware()
    try:
        if stored is not None:
            fw.reset(stored=replace(fw.params, **stored.__dict__))
        else:
            fw.reset(eeprom_blank=blank)
        events, last, uart = [], 0, bytearray()
        for m in range(total_ms):
            fw.set_inputs(outer=bool(inputs_at(script, m) & IN_OUTER),
                          inner=bool(inputs_at(script, m) & IN_INNER),
                          start=bool(inputs_at(script, m) & IN_START), gyro_adc=GYRO_CODE)
            if pins_per_fast_tick is None:
                v = fw.run(10)
            else:
                v = fw.run_pins(np.ascontiguousarray(pins_per_fast_tick[10 * m:10 * m + 10]))
            if v != last:
                events.append((m + 1, v))
                last = v
            uart += fw.read_uart()
        frames, stats = decode_all(bytes(uart))
        assert stats.crc_failures == 0
        return HostRun(events, frames, fw.encoder_counts, fw.encoder_errors)
    finally:
        fw.close()


def pic_script(script, total_ms: int, t0: int) -> GpsimScript:
    """Switch waveforms (closed = 0 V) for a run whose Timer2 starts at cycle t0."""
    gs = GpsimScript(COD).uart().analog("porta0", GYRO_VOLTS)
    for pin, bit in SWITCH_PINS:
        edges, level = [], 1
        for m in range(total_ms):
            want = 0 if inputs_at(script, m) & bit else 1
            if want != level:
                edges.append((t0 + CONTROL_TCY * m + INPUT_PHASE_TCY, want))
                level = want
        gs.wave(pin, 1, edges)
    return gs.log_writes(PORTC, TXREG, T2CON)


def timer_start_cycle(eeprom: bytes | None = None) -> int:
    """The cycle at which the image starts Timer2 (the same in every run with the same
    EEPROM: the set-up's path depends only on it)."""
    gs = GpsimScript(COD).log_writes(T2CON)
    if eeprom is not None:
        gs.eeprom(eeprom)
    res = gs.run_to(200_000).execute(timeout_s=60)
    starts = [w.cycle for w in res.writes_to(T2CON) if w.value & 0x04]
    assert starts, "the image never starts Timer2"
    return starts[0]


def assert_valve_events_as_host(pic: list[tuple[float, int]], host_events) -> None:
    """The same valve bytes in the same order; the host's change belongs to control tick
    `tick_host`, and the PIC's pin changes while that tick runs, i.e. between its due instant
    and the next one."""
    assert [v for _, v in pic] == [v for _, v in host_events]
    for (tick_pic, v), (tick_host, _) in zip(pic, host_events):
        assert tick_host <= tick_pic < tick_host + 1, f"valves {v:#04x}: PIC at tick {tick_pic:.3f}, host {tick_host}"


def pic_valve_events(res: GpsimResult, t0: int) -> list[tuple[float, int]]:
    """(control ticks since t0, valves byte) at each change of the RC0-RC3 output latch."""
    events, last = [], 0
    for w in res.writes_to(PORTC):
        v = w.value & 0x0F
        if v != last and w.cycle > t0:
            events.append(((w.cycle - t0) / CONTROL_TCY, v))
            last = v
    return events


@pytest.fixture(scope="module")
def t0() -> int:
    return timer_start_cycle()


@pytest.fixture(scope="module")
def walk(t0):
    pins = hip_pins(WALK_HIP, WALK_MS)
    host = run_host(WALK_SCRIPT, WALK_MS, pins_per_fast_tick=pins, blank=True)
    gs = pic_script(WALK_SCRIPT, WALK_MS, t0)
    for bit in (0, 1):
        gs.wave(f"portd{bit}", 0, _pin_edges(pins, bit, t0))
    res = gs.run_to(t0 + CONTROL_TCY * WALK_MS + 1000).execute()
    return host, res


# ---- valves -------------------------------------------------------------------------------

def test_valve_pins_follow_the_host_library(walk, t0):
    host, res = walk
    pic = pic_valve_events(res, t0)
    assert len(host.valve_events) >= 12, "the script should make every valve action happen"
    assert_valve_events_as_host(pic, host.valve_events)


# ---- telemetry ----------------------------------------------------------------------------

def complete(frames: list[Frame], total_ms: int) -> list[Frame]:
    """The frames sampled early enough to be on the wire in full by the end of a run."""
    return [f for f in frames if f.tick_ms <= total_ms - 20]


def test_uart_telemetry_decodes_with_consecutive_sequence_and_20ms_period(walk, t0):
    host, res = walk
    frames, stats = decode_all(res.uart_bytes)
    assert stats.crc_failures == 0 and stats.bytes_skipped == 0 and stats.sequence_gaps == 0
    assert len(complete(frames, WALK_MS)) == WALK_MS // 20 - 1
    assert [f.seq for f in frames] == [i % 256 for i in range(len(frames))]
    assert [f.tick_ms for f in frames] == [20 * (i + 1) for i in range(len(frames))]
    # The USART receiver got the bytes written to TXREG, in order (all but the one or two
    # still being shifted out when the run stopped).
    tx = res.writes_to(TXREG)
    sent = bytes(w.value for w in tx)
    assert sent[:len(res.uart_bytes)] == res.uart_bytes and len(sent) - len(res.uart_bytes) <= 2
    starts = [tx[i].cycle for i in range(0, len(tx), 37)]
    assert all(tx[i].value == 0xA5 for i in range(0, len(tx), 37))
    periods_ms = np.diff(starts) / CONTROL_TCY
    assert np.all(np.abs(periods_ms - 20.0) <= 0.2), f"frame periods {periods_ms.min():.3f}..{periods_ms.max():.3f} ms"


def test_pic_frames_equal_host_frames(walk):
    host, res = walk
    frames = complete(decode_all(res.uart_bytes)[0], WALK_MS)
    assert frames == complete(host.frames, WALK_MS)
    assert frames[-1].step_count == 5 and frames[-1].flags == 0x02   # blank EEPROM: defaults


# ---- encoders -----------------------------------------------------------------------------

def _pin_edges(levels, bit: int, t0: int) -> list[tuple[int, int]]:
    """(cycle, level) edges of one pin of a per-fast-tick pin byte sequence, each set half a
    fast tick before fast tick k + 1 samples it (it fires at t0 + 500 (k + 1) plus latency)."""
    edges, level = [], 0
    for k, v in enumerate(levels):
        b = (int(v) >> bit) & 1
        if b != level:
            edges.append((t0 + FAST_TCY * k + FAST_TCY // 2, b))
            level = b
    return edges


def quadrature_pins(rng: np.random.Generator, fast_ticks: int) -> np.ndarray:
    """Encoder pin bytes per fast tick: each encoder walks its Gray sequence at its own
    random speed and direction (at most one edge per two fast ticks), encoder 3 also skips
    a state now and then (both channels at once: a missed edge)."""
    gray = np.array([0, 1, 3, 2])
    pos = np.zeros(4, dtype=int)
    out = np.zeros(fast_ticks, dtype=np.uint8)
    for k in range(0, fast_ticks, 2):
        if k % 400 == 0:
            vel = rng.integers(-1, 2, size=4)
        step = vel * (rng.random(4) < 0.7)
        if k % 97 == 0:
            step[3] = 2
        pos = pos + step
        out[k:k + 2] = sum(int(gray[p % 4]) << (2 * i) for i, p in enumerate(pos))
    return out


def test_quadrature_counts_match_the_host_build(t0):
    ms = 400
    pins = quadrature_pins(np.random.default_rng(3), 10 * (ms - 40))
    pins = np.concatenate([pins, np.full(400, pins[-1], dtype=np.uint8)])  # then stand still
    host = run_host((), ms, pins_per_fast_tick=pins, blank=True)
    gs = pic_script((), ms, t0)
    for bit in range(8):
        gs.wave(f"portd{bit}", 0, _pin_edges(pins, bit, t0))
    res = gs.run_to(t0 + CONTROL_TCY * ms + 1000).execute()
    frames, stats = decode_all(res.uart_bytes)
    assert stats.crc_failures == 0 and frames
    last = frames[-1]
    assert last.tick_ms == host.frames[-1].tick_ms
    assert max(abs(c) for c in host.counts) > 50, "the pattern should move every encoder"
    assert host.errors[3] > 0 and host.errors[:3] == (0, 0, 0)
    assert last.encoder_counts == host.counts
    assert last.encoder_errors == host.errors


# ---- EEPROM parameter block ---------------------------------------------------------------

LATCH_SCRIPT = ((0, IN_OUTER), (20, IN_OUTER | IN_START), (40, IN_OUTER))
LATCH_MS = 260


def latch_inner_pulse_ticks(events: list[tuple[float, int]]) -> float:
    on = next(t for t, v in events if v & 0x08)
    off = next(t for t, v in events if t > on and not v & 0x08)
    return off - on


def test_eeprom_block_is_used_after_reset_and_a_corrupt_one_gives_defaults(t0):
    stored = pic_eeprom.EepromParams(latch_pulse_ms=120, step_timeout_ms=2000,
                                     double_support_max_ms=400, launch_delay_ms=0,
                                     min_stance_ms=300, strike_hip_counts=80,
                                     debounce_ms=5, gyro_avg_samples=16, chatter_edges=4)
    good = pic_eeprom.block(stored)
    fw = Firmware()
    try:
        assert int.from_bytes(good[-2:], "little") == fw.params_checksum(replace(fw.params, **stored.__dict__))
    finally:
        fw.close()
    corrupt = good[:2] + bytes([good[2] ^ 0x01]) + good[3:]

    reset_at = t0 + 30 * CONTROL_TCY

    def sequence(gs: GpsimScript, block: bytes) -> GpsimScript:
        gs.eeprom(bytes([0xFF]) * pic_eeprom.BLOCK_BYTES)          # a new chip: blank
        gs.run_to(reset_at)
        gs.eeprom(block)
        return gs.reset()

    for block, want_pulse, want_flags in ((good, 120, 0x00), (corrupt, 60, 0x02)):
        # The boot after the reset takes a little longer or shorter with a good block
        # (params_apply runs): find its Timer2 start first, then script the inputs from it.
        probe = sequence(GpsimScript(COD).log_writes(T2CON), block)
        probe = probe.run_to(reset_at + 2 * t0 + 10_000).execute(timeout_s=60)
        starts = [w.cycle for w in probe.writes_to(T2CON) if w.value & 0x04]
        assert len(starts) == 2, "the reset should restart the firmware"
        t1 = starts[1]
        res = sequence(pic_script(LATCH_SCRIPT, LATCH_MS, t1), block)
        res = res.run_to(t1 + CONTROL_TCY * (LATCH_MS + 10)).execute()
        frames, stats = decode_all(res.uart_bytes)
        assert stats.crc_failures == 0
        before = [f for f in frames if f.tick_ms <= 20][:1]
        assert before and before[0].flags == 0x02                   # blank before the write
        after = complete([f for f in frames if f.tick_ms > 20 or f is not before[0]], LATCH_MS)[-5:]
        assert len(after) == 5 and all(f.flags == want_flags for f in after)
        events = pic_valve_events(res, t1)
        host = run_host(LATCH_SCRIPT, LATCH_MS,
                        stored=stored if block is good else None, blank=block is not good)
        assert [v for _, v in events] == [v for _, v in host.valve_events]
        assert abs(latch_inner_pulse_ticks(events) - want_pulse) < 1.0
        assert host.frames[-1].flags == want_flags


# ---- faults -------------------------------------------------------------------------------

# Short timeouts from the EEPROM so both faults happen in well under a second: a launch, one
# strike, both feet then kept down (stuck after double_support_max_ms), START to clear the
# fault, a second launch and no strike at all (a fall after step_timeout_ms). The strike
# comes 175 ms after the launch with the hip still: min_stance_ms 100, no hip check.
FAULT_PARAMS = pic_eeprom.EepromParams(latch_pulse_ms=60, step_timeout_ms=300,
                                       double_support_max_ms=100, launch_delay_ms=0,
                                       min_stance_ms=100, strike_hip_counts=0,
                                       debounce_ms=5, gyro_avg_samples=16, chatter_edges=4)
FAULT_SCRIPT = (
    (0, IN_OUTER), (20, IN_OUTER | IN_START), (40, IN_OUTER),
    (200, IN_OUTER | IN_INNER),                               # strike, then both stay down
    (400, IN_OUTER | IN_INNER | IN_START), (420, IN_OUTER | IN_INNER),   # clear the fault
    (430, IN_INNER),
    (460, IN_INNER | IN_START), (480, IN_INNER),              # launch again, then no strike
)
FAULT_MS = 880


def test_fault_paths_reach_the_safe_state_on_the_pins():
    block = pic_eeprom.block(FAULT_PARAMS)
    t1 = timer_start_cycle(block)
    host = run_host(FAULT_SCRIPT, FAULT_MS, stored=FAULT_PARAMS)
    gs = pic_script(FAULT_SCRIPT, FAULT_MS, t1)
    gs.eeprom(block)
    res = gs.run_to(t1 + CONTROL_TCY * FAULT_MS + 1000).execute()
    events = pic_valve_events(res, t1)
    assert_valve_events_as_host(events, host.valve_events)
    frames = complete(decode_all(res.uart_bytes)[0], FAULT_MS)
    assert frames == complete(host.frames, FAULT_MS)
    faults = [f.fault for f in frames]
    assert 2 in faults and faults[-1] == 1                    # stuck switches, then a fall
    assert frames[-1].valves == 0 and frames[-1].state == 4   # safe: all valves off, FAULT
    # The fall is declared step_timeout_ms after the second launch's valve action.
    launch = next(t for t, v in events if t > 460 and v != 0)
    assert events[-1][1] == 0 and abs(events[-1][0] - launch - FAULT_PARAMS.step_timeout_ms) <= 1


# ---- telemetry under sustained encoder motion ---------------------------------------------

def test_frames_keep_their_period_under_sustained_maximum_encoder_motion(t0):
    """All four encoders at the rated maximum (one edge per encoder per fast tick, the
    resource report's worst case) for 600 ms: the ISR then takes up to 56 % of the processor,
    and the frames must still leave every 20 ms with consecutive sequence numbers. (With the
    main loop writing TXREG on TXIF, gpsim's transmitter wedged at some code alignments, e.g.
    once controller_reset called go_safe, and telemetry stopped; board.c waits for TRMT.)"""
    ms = 600
    gray = (0, 1, 3, 2)
    gs = pic_script((), ms, t0)
    for enc in range(4):
        direction = 1 if enc % 2 == 0 else -1
        levels = [gray[(direction * k) % 4] for k in range(10 * ms)]
        for ch in range(2):
            gs.wave(f"portd{2 * enc + ch}", 0, _pin_edges(levels, ch, t0))
    res = gs.run_to(t0 + CONTROL_TCY * ms + 1000).execute()
    frames, stats = decode_all(res.uart_bytes)
    assert stats.crc_failures == 0 and stats.bytes_skipped == 0 and stats.sequence_gaps == 0
    assert len(complete(frames, ms)) == ms // 20 - 1, f"{len(frames)} frames in {ms} ms"
    assert [f.seq for f in frames] == [i % 256 for i in range(len(frames))]
    assert [f.tick_ms for f in frames] == [20 * (i + 1) for i in range(len(frames))]
    assert frames[-1].flags == 0x02                       # defaults, no UART overflow
    counts = frames[-1].encoder_counts
    assert all(abs(c) >= 10 * (frames[-1].tick_ms - 1) for c in counts), counts
    tx = res.writes_to(TXREG)
    starts = [tx[i].cycle for i in range(0, len(tx), 37)]
    assert all(tx[i].value == 0xA5 for i in range(0, len(tx), 37))
    periods_ms = np.diff(starts) / CONTROL_TCY
    assert np.all(np.abs(periods_ms - 20.0) <= 0.2), f"frame periods {periods_ms.min():.3f}..{periods_ms.max():.3f} ms"


# ---- chatter and scuffs (docs/firmware.md "Strikes") ---------------------------------------

# The pattern: a launch on the inner foot, then OUTER and INNER alternating every 5 ms
# (100 Hz): the first OUTER edge is the launch stance's strike (a step, unchecked), the 4th
# too-soon edge after it is CHATTER. Then START clears the fault, a second launch, a first
# step at once (the outer foot down, the inner up), and the inner foot touching 400 ms later
# without a hip swing: a scuff, no step, and the fall fault step_timeout_ms after that first
# step. Default parameters (blank EEPROM).
CHATTER_SCRIPT = (
    ((0, IN_INNER), (20, IN_INNER | IN_START), (40, IN_INNER))
    + tuple((60 + 5 * k, IN_OUTER if k % 2 == 0 else IN_INNER) for k in range(40))
    + ((300, IN_INNER | IN_START), (320, IN_INNER), (340, IN_INNER | IN_START), (360, IN_INNER),
       (380, IN_OUTER), (780, IN_OUTER | IN_INNER), (820, IN_OUTER))
)
CHATTER_MS = 2500


def test_chatter_and_a_scuff_do_the_same_on_the_pic_as_on_the_host(t0):
    host = run_host(CHATTER_SCRIPT, CHATTER_MS, blank=True)
    res = pic_script(CHATTER_SCRIPT, CHATTER_MS, t0).run_to(t0 + CONTROL_TCY * CHATTER_MS + 1000).execute()
    events = pic_valve_events(res, t0)
    assert_valve_events_as_host(events, host.valve_events)
    frames = complete(decode_all(res.uart_bytes)[0], CHATTER_MS)
    assert frames == complete(host.frames, CHATTER_MS)
    faults = [f.fault for f in frames]
    assert 3 in faults and faults[-1] == 1                    # chatter, then a fall
    chatter = next(f for f in frames if f.fault == 3)
    assert chatter.step_count == 1 and chatter.tick_ms <= 100  # one step, then CHATTER at once
    assert frames[-1].step_count == 2                         # the second launch's first step only
    first_step = next(t for t, v in events if t > 380 and v & 0x02)    # BACK: the OUTER strike
    assert events[-1][1] == 0 and abs(events[-1][0] - first_step - 2000) <= 1   # step_timeout_ms
    assert frames[-1].valves == 0 and frames[-1].state == 4
