"""Processor in the loop: the PIC image itself walks the plant in gpsim (binding/pic.py).

One launch walked twice, by the host library and by the PIC image through the gpsim shim
(build/pil/), compared. The valve logic sees the same switch inputs at the same control ticks
on both builds (the PIC's control tick reads the switches set at its period's start and writes
PORTC before the period ends), so every valve change must come in the same millisecond;
measured over 60 s of walking: 128 of 128 events at 0 ms. A control tick overrunning its
period would move an event by 1 ms: that is a failure here, not noise.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from maxloop.firmware.firmware import FLAG_CONTROL_OVERRUN, FLAG_PARAM_DEFAULTS, Firmware, State
from maxloop.core.errors import UserError

pytestmark = pytest.mark.pic

ROOT = Path(__file__).resolve().parents[1]
COD = ROOT / "build" / "pic16f877" / "maxloop.cod"
SHIM = ROOT / "build" / "pil" / "libmaxloop_pil.so"
WALK_S = 5.0
FRAME_MS = 20

if not COD.is_file() or not SHIM.is_file():
    pytest.skip("needs the PIC image and the gpsim shim: run make firmware pil",
                allow_module_level=True)


@pytest.fixture(scope="module")
def pic():
    from maxloop.firmware.pic import PicFirmware
    return PicFirmware()


@pytest.fixture(scope="module")
def walks(pic):
    """The same 5 s launch on the host build and on the PIC image."""
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.plant.params import load_params

    params, loop = load_params(), load_loop_config()
    host_fw = Firmware()
    out = {}
    for name, fw in (("host", host_fw), ("pic", pic)):
        cosim = Cosim(params, loop, seed=3, firmware=fw)
        if name == "pic":
            pic.start_timing()
        out[name] = cosim.run(max_time_s=WALK_S)
    out["timing"] = pic.timing()
    host_fw.close()
    return out


def valve_events(truth):
    v = truth["fw_valves"].astype(int)
    idx = np.nonzero(np.diff(np.concatenate(([0], v))))[0]
    return [(round(float(truth["t_s"][i]) * 1000), int(v[i])) for i in idx]


def test_the_pic_walks_as_the_host_build_does(walks):
    host, pic = walks["host"], walks["pic"]
    assert host.gait.fall is None and pic.gait.fall is None
    assert host.gait.summary()["steps"] >= 4            # 5 s at ~1 step/s, after the launch
    assert pic.gait.summary()["steps"] == host.gait.summary()["steps"]
    assert pic.meta["firmware_end"]["step_count"] == host.meta["firmware_end"]["step_count"]
    assert pic.meta["firmware_end"]["state"] == host.meta["firmware_end"]["state"]
    # The last fast tick of a period samples the same pin byte on both builds.
    assert pic.meta["firmware_end"]["encoder_counts"] == host.meta["firmware_end"]["encoder_counts"]
    assert pic.meta["firmware_end"]["encoder_errors"] == [0, 0, 0, 0]
    assert pic.meta["firmware_end"]["tick_ms"] == round(WALK_S * 1000)


def test_valve_events_come_in_the_same_millisecond(walks):
    host, pic = valve_events(walks["host"].truth), valve_events(walks["pic"].truth)
    assert len(host) >= 8                               # two valve actions per step
    assert pic == host


def test_pic_telemetry_is_every_frame_crc_valid_and_in_sequence(walks):
    from maxloop.host.telemetry import Decoder

    dec = Decoder()
    frames = dec.feed(walks["pic"].uart)
    # finish() also counts the bytes of a frame still on the wire when the walk stopped
    assert dec.stats.crc_failures == 0 and dec.stats.bytes_skipped == 0
    frames += dec.finish()
    assert dec.stats.bytes_skipped < 37
    assert dec.stats.frames_lost == 0 and dec.stats.sequence_gaps == 0
    # A frame every 20 ms from tick 20; the last one may still be on the wire at the end.
    assert [f.tick_ms for f in frames] == list(range(FRAME_MS, FRAME_MS * (len(frames) + 1), FRAME_MS))
    assert len(frames) >= round(WALK_S * 1000) // FRAME_MS - 1
    assert [f.seq for f in frames] == [i % 256 for i in range(len(frames))]
    assert not any(f.flags & FLAG_CONTROL_OVERRUN for f in frames)   # no tick overran
    # The frames carry the PIC's own walk: its step count and state at each frame's tick.
    pic_truth = walks["pic"].truth
    last = frames[-1]
    row = int(np.searchsorted(pic_truth["tick_ms"], last.tick_ms))
    assert last.state == int(pic_truth["fw_state"][row])


def test_pic_frames_sample_one_fast_tick_earlier_than_the_host_builds(walks):
    """Where the builds differ, and exactly how (docs/pic.md): the PIC's control tick follows
    the period's first interrupt and reads the ADC conversion started one tick before, so
    its gyro mean is the host's shifted by one sample, and its encoder counts lie between the
    plant's counts at the ends of the period before and of this one."""
    from maxloop.host.telemetry import Decoder

    for name, lag in (("host", 0), ("pic", 1)):
        run = walks[name]
        adc = run.truth["gyro_adc"].astype(int)          # row k - 1 is control tick k
        d = Decoder()
        frames = d.feed(run.uart) + d.finish()
        samples = run.meta["firmware_params"]["gyro_avg_samples"]
        for f in frames[2:]:
            end = f.tick_ms - lag                         # the last tick the mean includes
            assert f.gyro_x16 == adc[end - samples:end].sum() * 16 // samples, (name, f.tick_ms)
    truth = walks["pic"].truth
    counts = {"hip": truth["enc_hip"], "inner_knee": truth["enc_inner_knee"],
              "outer_knee": truth["enc_outer_knee"]}
    d = Decoder()
    for f in (d.feed(walks["pic"].uart) + d.finish())[1:]:
        k = f.tick_ms
        for i, col in ((0, "hip"), (1, "inner_knee"), (2, "outer_knee"), (3, "outer_knee")):
            lo, hi = sorted((int(counts[col][k - 2]), int(counts[col][k - 1])))
            assert lo <= f.encoder_counts[i] <= hi, (k, col)


def test_every_interrupt_and_control_tick_is_timed_and_within_budget(walks):
    """Under the real walk: one interrupt per fast tick and one control tick per ms, each
    timed; every interrupt ends inside its 500-cycle fast tick and every control period's
    busy cycles fit its 5000 (the histograms sum to the counts)."""
    t = walks["timing"]
    ms = round(WALK_S * 1000)
    assert abs(t["isr"]["count"] - 10 * ms) <= 10
    assert abs(t["control_tick"]["count"] - ms) <= 1
    assert t["busy_per_period"]["count"] >= ms - 2
    for name in ("isr", "control_tick", "busy_per_period"):
        assert sum(t[name]["histogram"].values()) == t[name]["count"]
    assert 0 < t["isr"]["mean"] < t["isr"]["worst"] < 500
    assert t["control_tick"]["worst"] < t["busy_per_period"]["worst"] < 5000
    # the build's bounds hold against the walk's maxima; no tick overran; every tick's response
    # (from the interrupt that made it due to its PORTC write) inside its millisecond
    from maxloop.firmware.pic import build_bounds
    bounds = build_bounds()
    assert t["isr"]["worst"] <= bounds["isr"]
    assert t["overruns"] == 0
    assert abs(t["response"]["count"] - ms) <= 1
    assert t["control_tick"]["worst"] < t["response"]["worst"] < 5000


def _dither_pins(ms: int, every: int) -> np.ndarray:
    """All four encoders dithering across a multiple of 256 (counts 0, -1, 0, ...: a borrow or
    a carry at every edge), one edge each per `every` fast ticks: 10 pin bytes per ms."""
    gray = np.array([0, 1, 3, 2])
    k = np.arange(10 * ms)
    pos = -((k // every) % 2)                   # 0, -1, 0, -1 ... per edge
    one = gray[pos % 4]
    return (one | one << 2 | one << 4 | one << 6).astype(np.uint8).reshape(ms, 10)


def _stress(pic, ms: int, every: int) -> dict:
    """Launch (START on the outer foot), then `ms` periods under the dithering encoders."""
    import ctypes as C
    pic.set_params(pic.default_params)
    pic.reset()
    pic.start_timing()
    pic._lib.pil_profile_clear()
    pins = _dither_pins(ms, every)
    for t in range(ms):
        inputs = 1 | (4 if 5 <= t < 15 else 0)     # OUTER closed; START pressed 10 ms
        buf = (C.c_uint8 * 10).from_buffer_copy(pins[t].tobytes())
        pic.step_pins_raw(buf, 10, inputs, 512)
    pic.read_uart()
    return pic.timing()


def test_the_isr_bound_holds_at_one_edge_per_tick_and_the_rated_speed_fits(pic, walks):
    """A stress walk of the board (launched, frames going out): at one edge per fast tick on
    all four encoders, every one a carry or borrow, the ISR stays within its path bound and
    every response within resources.json's response time at that speed (about 6300 cycles,
    over the millisecond: a tick with a strike's work would overrun; the stress run's ticks
    have none and may fit); at the rated speed (one edge per RATED_EDGES_EVERY fast ticks) no
    tick overruns and every response fits its millisecond."""
    from maxloop.firmware.pic import build_bounds
    rep = json.loads((ROOT / "build" / "pic16f877" / "resources.json").read_text())
    fast = _stress(pic, 400, 1)
    assert fast["isr"]["worst"] <= build_bounds()["isr"]
    assert fast["isr"]["worst"] >= rep["isr_cycles_worst_classes"] - 5      # the worst class met
    assert fast["response"]["worst"] <= rep["control_response_cycles"]["1"]["observed_work"]
    rated = _stress(pic, 400, rep["rated_edges_every_fast_ticks"])
    assert rated["overruns"] == 0
    assert rated["response"]["worst"] <= rep["control_response_cycles"][
        str(rep["rated_edges_every_fast_ticks"])]["bound"] <= 5000
    pic.set_params(pic.default_params)
    pic.reset()


def test_every_pin_byte_is_sampled_from_the_first_period_after_a_reset(pic, walks):
    """Encoders already turning at a reset (a brown-out mid-step): from the first 1 ms period
    on, the PIC's counts and missed-edge counters at each period's end are the host build's,
    at 0.3, 1 and 1.5 edges per fast tick (the last misses edges). The shim once timed a
    period's pin bytes 2..9 from the period's end, so the first 8 periods after a reset were
    fed stale bytes (seen as 6 counts and 3 errors more on the collapsing knee after
    `--inject brownout`)."""
    import ctypes as C
    host = Firmware()
    gray = np.array([0, 1, 3, 2], np.uint8)
    for per_tick in (0.3, 1.0, 1.5):
        got = []
        for fw in (host, pic):
            fw.set_params(fw.default_params)
            fw.reset()
            seen = []
            for t in range(12):
                pos = (per_tick * (10 * t + np.arange(10))).astype(int)
                byte = gray[pos % 4]
                pins = byte | (gray[(pos + 1) % 4] << 2) | (gray[(-pos) % 4] << 4) | (byte << 6)
                buf = (C.c_uint8 * 10).from_buffer_copy(pins.astype(np.uint8).tobytes())
                fw.step_pins_raw(buf, 10, 1, 512)
                out = fw.outputs()
                seen.append((tuple(out.encoder_counts), tuple(out.encoder_errors)))
            got.append(seen)
        assert got[1] == got[0], per_tick
        assert got[0][-1][0][0] != 0
    pic.set_params(pic.default_params)
    pic.reset()


def test_the_eeprom_block_is_honoured(pic, walks):
    """After a walk (gpsim's reset must restart the USART and the interrupts): a stored block
    is what the PIC runs on; the latch pulse on the valve pin lasts the stored time; a blank
    chip runs the defaults and says so (flags bit 1); an out-of-range value is refused before
    anything is stored."""
    stored = pic.set_params(latch_pulse_ms=120, debounce_ms=8)
    pic.reset()
    assert pic.params == stored
    on_ms = [ms for ms in range(1, 200)
             if pic.step_pins_raw(bytes(10), 10, 0x02 | 0x04, 512) & 0x04]   # INNER, START
    assert on_ms[0] == 8                                # START debounced for 8 ms
    assert len(on_ms) == 120 and on_ms[-1] - on_ms[0] == 119
    assert pic.outputs().flags & FLAG_PARAM_DEFAULTS == 0
    with pytest.raises(UserError, match="latch_pulse_ms"):
        pic.set_params(latch_pulse_ms=0)
    pic.reset()
    assert pic.params == stored
    pic.reset(eeprom_blank=True)
    assert pic.params == pic.default_params
    pic.step_pins_raw(bytes(10), 10, 0, 512)
    assert pic.outputs().flags & FLAG_PARAM_DEFAULTS
    assert pic.outputs().state == State.IDLE
    pic.set_params(pic.default_params)


def test_a_walk_after_resets_starts_clean(pic, walks):
    """The same processor walks again after resets at any point of the previous walk: every
    frame from tick 20, CRC-valid, none lost, no missed encoder edge. (Eight walks of scattered
    lengths: without the shim's reset repairs one of them gets no interrupt at all.)"""
    from maxloop.host.telemetry import Decoder
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.plant.params import load_params

    params, loop = load_params(), load_loop_config()
    for seconds in np.random.default_rng(1).uniform(0.05, 1.5, 8):
        run = Cosim(params, loop, seed=5, firmware=pic).run(max_time_s=seconds)
        dec = Decoder()
        frames = dec.feed(run.uart)
        assert dec.stats.crc_failures == 0 and dec.stats.bytes_skipped == 0
        frames += dec.finish()              # and a frame that may still be on the wire
        assert dec.stats.bytes_skipped < 37
        assert frames[0].tick_ms == FRAME_MS and frames[0].seq == 0
        assert len(frames) >= int(seconds * 1000) // FRAME_MS - 1
        assert dec.stats.frames_lost == 0
        assert run.meta["firmware_end"]["encoder_errors"] == [0, 0, 0, 0]


def test_a_start_on_the_basin_section_walks_on_the_pic_as_on_the_host(pic, walks):
    """The basin's and survival's start (sim/studies/endstate.py): launched about 10 ms before
    an outer heel strike. That strike is the launch stance's, taken unchecked (docs/firmware.md
    "Strikes"), so the muscles switch over (BACK on) within ~20 ms of the start and the walk
    goes on, on the image as on the host build, valve event for valve event."""
    from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
    from maxloop.sim.loop.spread import without_spread
    from maxloop.sim.studies.basin import fixed_point
    from maxloop.sim.studies.endstate import walk_in_progress

    doc, source = without_spread(read_toml(DEFAULT_PARAMS_PATH)), str(DEFAULT_PARAMS_PATH)
    fixed = fixed_point(doc, source, seconds=10.0)
    runs = {}
    for name, fw in (("host", Firmware()), ("pic", pic)):
        c = walk_in_progress(doc, source, fixed, seed=0, firmware=fw)   # as walk_from starts
        runs[name] = c.run(max_time_s=3.0)
    host, image = runs["host"], runs["pic"]
    back_on = next(ms for ms, v in valve_events(host.truth) if v & 0x02)
    assert back_on < 300       # the first strike was a step: min_stance_ms would reject it
    assert valve_events(image.truth) == valve_events(host.truth)
    assert not host.gait.fell and len(host.gait.heel_strikes) >= 3
    assert image.meta["firmware_end"]["step_count"] == host.meta["firmware_end"]["step_count"] >= 3


def test_sim_target_both_writes_both_runs_and_their_comparison(tmp_path):
    """`maxloop sim --target both`: a run directory per build (summary.json says which), the
    PIC's telemetry.bin decodes, and compare.json pairs every valve event at 0 ms."""
    from maxloop.host.telemetry import Decoder

    out = tmp_path / "both"
    proc = subprocess.run([sys.executable, "-m", "maxloop.host.cli", "sim", "--target", "both", "--steps",
                           "3", "--no-plots", "--out", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    for target in ("host", "pic"):
        summary = json.loads((out / target / "summary.json").read_text())
        assert summary["target"] == target and summary["steps"] == 3
        assert json.loads((out / target / "run.json").read_text())["target"] == target
    pic_summary = json.loads((out / "pic" / "summary.json").read_text())
    assert pic_summary["pic_timing"]["busy_per_period"]["headroom_cycles"] > 0
    assert (out / "pic" / "pic_timing.json").is_file()
    dec = Decoder()
    frames = dec.feed((out / "pic" / "telemetry.bin").read_bytes()) + dec.finish()
    assert frames and dec.stats.crc_failures == 0 and dec.stats.frames_lost == 0
    cmp = json.loads((out / "compare.json").read_text())
    ev = cmp["valve_events"]
    assert ev["host"] == ev["pic"] == ev["paired"] >= 6 and ev["unpaired_or_different"] == 0
    assert ev["largest_abs_difference_ms"] == 0
    assert cmp["gait"]["steps"]["host"] == cmp["gait"]["steps"]["pic"] == 3
    for name in ("valves", "state", "step_count", "fault", "inputs"):
        assert cmp["telemetry"]["fields"][name]["frames_differing"] == 0


def test_sweep_target_pic_walks_every_point_on_the_pic(tmp_path):
    """`maxloop sweep --target pic`: each point walked on the PIC image in a worker process of
    its own, the firmware parameter reaching the PIC through its EEPROM block; the figures
    equal the host build's sweep of the same points (docs/pic.md: the same trajectory)."""
    rows = {}
    for target in ("host", "pic"):
        out = tmp_path / target
        proc = subprocess.run([sys.executable, "-m", "maxloop.host.cli", "sweep", "--target", target,
                               "--set", "firmware.debounce_ms=2,12", "--seconds", "4", "--jobs", "2",
                               "--no-plots", "--out", str(out)], cwd=ROOT, capture_output=True,
                              text=True, timeout=300, stdin=subprocess.DEVNULL)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
        sweep = json.loads((out / "sweep.json").read_text())
        assert sweep["settings"]["target"] == target and sweep["complete"]
        rows[target] = sweep["rows"]
    assert [r["steps"] for r in rows["pic"]] == [r["steps"] for r in rows["host"]]
    assert all(r["steps"] >= 2 for r in rows["pic"])
    for h, p in zip(rows["host"], rows["pic"]):
        assert p["speed_m_s"] == pytest.approx(h["speed_m_s"], rel=1e-9)


def test_a_missing_image_or_shim_is_one_clear_error(tmp_path):
    from maxloop.firmware.pic import PicFirmware

    with pytest.raises(UserError, match="make firmware"):
        PicFirmware(build_dir=tmp_path)
    shutil.copy(COD, tmp_path / "maxloop.cod")
    shutil.copy(COD.with_suffix(".map"), tmp_path / "maxloop.map")
    with pytest.raises(UserError, match="make pil"):
        PicFirmware(build_dir=tmp_path, library=tmp_path / "libmaxloop_pil.so")


def test_a_damaged_cod_is_one_clear_error(short_tmp):
    """A cut .cod (gpsim reads past its end: a hang or a program of garbage) is refused
    before gpsim sees it; a whole-block one whose program is not the build's .hex after
    gpsim loaded it (in a process of its own: one processor per process)."""
    for name in ("maxloop.hex", "maxloop.map", "maxloop.lst"):
        shutil.copy(COD.with_name(name), short_tmp / name)
    (short_tmp / "maxloop.cod").write_bytes(COD.read_bytes()[:3000])
    tmp_path = short_tmp
    code = ("import sys\nfrom maxloop.firmware.pic import PicFirmware\nfrom maxloop.core.errors import UserError\n"
            "try:\n    PicFirmware(build_dir=sys.argv[1])\nexcept UserError as err:\n"
            "    print(err)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "damaged" in proc.stdout and "make firmware" in proc.stdout
    # Whole blocks, another program: the build's .hex with one word changed.
    (tmp_path / "maxloop.cod").write_bytes(COD.read_bytes())
    hex_lines = (tmp_path / "maxloop.hex").read_text().splitlines()
    first = next(i for i, line in enumerate(hex_lines) if line[7:9] == "00")
    raw = bytearray(bytes.fromhex(hex_lines[first][1:]))
    raw[4] ^= 0x01                                        # the record's first data byte
    raw[-1] = (-sum(raw[:-1])) & 0xFF                     # its checksum
    hex_lines[first] = ":" + raw.hex().upper()
    (tmp_path / "maxloop.hex").write_text("\n".join(hex_lines) + "\n")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "1 of" in proc.stdout and "damaged or stale" in proc.stdout


def test_another_gpsim_version_is_refused(monkeypatch):
    import maxloop.firmware.pic as pic_binding

    monkeypatch.setattr(pic_binding, "installed_gpsim_version", lambda: "0.32.1-1")
    with pytest.raises(UserError, match="(?s)0.32.1-1.*make pil"):
        pic_binding.PicFirmware()


OVERRUN_AT_MS = 500
OVERRUN_SCRIPT = """
import json, sys
from maxloop.firmware.pic import PicFirmware
from maxloop.host.telemetry import Decoder
pic = PicFirmware(build_dir=sys.argv[1])
dec, frames, per_ms = Decoder(), [], []
for ms in range(1, 1001):
    status = pic.step_pins_raw(bytes(10), 10, 0x02 | (0x04 if ms < 30 else 0), 512)
    o = pic.outputs()
    per_ms.append((ms, o.tick_ms, o.flags, int(o.state), status & 0xFF, pic.overruns))
    frames += [(f.tick_ms, f.flags) for f in dec.feed(pic.read_uart())]
frames += [(f.tick_ms, f.flags) for f in dec.finish()]
print(json.dumps({"per_ms": per_ms, "frames": frames, "messages": pic.messages()}))
"""


@pytest.fixture
def short_tmp():
    """A temporary directory of a plain name: gpsim's command line (which the image's resource
    report drives) did not run the image loaded from some of pytest's directories (seen with
    /tmp/pytest-of-root/pytest-110/test_an_overrunning_control_ti0/, not with pytest-99 or
    mkdtemp's names; not understood), so the test image is built in one of mkdtemp's."""
    path = Path(tempfile.mkdtemp(prefix="ml-pil-"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


def test_an_overrunning_control_tick_is_flagged_and_the_watchdog_resets_the_chip(short_tmp):
    """A test image whose control tick 500 burns 1.5 ms more: that tick ends after the next
    one is due, so the firmware counts an overrun and raises flag bit 3 in every frame from
    then on, and the board stops feeding the watchdog, which resets the chip into the safe
    state (valves off, IDLE, flags clear) within its 112-288 ms timeout."""
    out = short_tmp / "overrun"
    env = dict(os.environ, MAXLOOP_PIC_OUT=str(out),
               MAXLOOP_PIC_DEFINES=f"-DML_TEST_OVERRUN_AT_MS={OVERRUN_AT_MS}",
               MAXLOOP_PIC_OVER_BUDGET="report")
    build = subprocess.run(["tools/pic/build_firmware.sh"], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stderr[-2000:]
    # Its own process: gpsim holds one processor per process (this one runs the real image).
    proc = subprocess.run([sys.executable, "-c", OVERRUN_SCRIPT, str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = json.loads(proc.stdout)       # the shim keeps gpsim's messages off stdout
    per_ms = run["per_ms"]
    # The reset: the valve pins go off (while walking FRONT or BACK is always on).
    restart = next(ms for ms, tick, flags, state, valves, _ in per_ms
                   if tick > OVERRUN_AT_MS and valves == 0)
    before = [r for r in per_ms if r[1] < OVERRUN_AT_MS]
    assert before and all(flags & FLAG_CONTROL_OVERRUN == 0 for _, _, flags, *_ in before)
    flagged = [r for r in per_ms if OVERRUN_AT_MS < r[1] and r[0] < restart]
    assert flagged and all(r[2] & FLAG_CONTROL_OVERRUN and r[5] >= 1 for r in flagged)
    assert all(r[3] in (int(State.INNER_STANCE), int(State.OUTER_STANCE)) for r in flagged)
    assert 112 <= restart - OVERRUN_AT_MS <= 300          # the watchdog's timeout
    after = [r for r in per_ms if r[0] > restart and r[1] < OVERRUN_AT_MS]   # the new run
    assert after and after[0][1] < 20 and len(after) == len(per_ms) - restart
    assert all(r[4] == 0 and r[3] == int(State.IDLE) and r[2] & FLAG_CONTROL_OVERRUN == 0
               for r in after)
    assert "Watch Dog" in run["messages"]
    frames = run["frames"]
    assert any(flags & FLAG_CONTROL_OVERRUN for tick, flags in frames if tick > OVERRUN_AT_MS)
    assert not any(flags & FLAG_CONTROL_OVERRUN for tick, flags in frames if tick <= OVERRUN_AT_MS)


LATE_OVERRUN_AT_MS = 3000


def test_a_walk_whose_tick_overruns_late_fails_its_gate_with_the_count(short_tmp):
    """A test image whose control tick 3000 (after some steps of the walk) burns 1.5 ms more:
    `maxloop sim --target pic` exits 1 naming the overrun count, and summary.json and
    pic_timing.json carry it, with the observed worst response beside the build's bound."""
    out = short_tmp / "late"
    env = dict(os.environ, MAXLOOP_PIC_OUT=str(out),
               MAXLOOP_PIC_DEFINES=f"-DML_TEST_OVERRUN_AT_MS={LATE_OVERRUN_AT_MS}",
               MAXLOOP_PIC_OVER_BUDGET="report")
    build = subprocess.run(["tools/pic/build_firmware.sh"], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stderr[-2000:]
    run_dir = short_tmp / "run"
    proc = subprocess.run([str(Path(sys.executable).with_name("maxloop")), "sim", "--target", "pic",
                           "--seconds", "4", "--no-plots", "--allow-fall", "--out", str(run_dir)],
                          cwd=ROOT, env=dict(os.environ, MAXLOOP_PIC_BUILD=str(out)),
                          capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    t = summary["pic_timing"]
    # the burning tick, and the one it made late
    assert t["overruns"] == 2
    assert "control tick overran its millisecond 2 times" in " ".join((proc.stdout + proc.stderr).split())
    # the burn comes after the tick's PORTC write: the response does not see it, the count does
    assert t["response"]["count"] > 3900 and t["isr"]["bound_cycles"] is not None
    assert json.loads((run_dir / "pic_timing.json").read_text())["overruns"] == 2
    assert summary["gate"]["passed"] is False
