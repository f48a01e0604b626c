"""SDCC against gcc: the application compiled for the PIC (the differential harness image in
gpsim, tests/pic_twin.py) and for the host, driven with the same calls and inputs, every output
and every UART byte compared after every call.

The sequences are tests/test_fw_properties.py's (random switches, START, encoders with missed
edges, gyro codes, live parameter changes accepted and refused, a held UART, resets from the
EEPROM block and from a blank one), so the host build is checked against the documented model
at the same time; and long drives for what those never reach: encoder counts wrapping at
+-32768, error counters and switch-ons saturating, tick_ms past 65535, step_count past 255.

gpsim holds one processor per process, so the comparisons run in a child pytest process
(MAXLOOP_PIC_TWIN_CHILD=1) started by the tests at the bottom. MAXLOOP_PIC_DIFF_EXAMPLES sets
the number of random sequences (default 15; the slow mode is 10000).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.pic
REPO = Path(__file__).resolve().parents[1]
CHILD = os.environ.get("MAXLOOP_PIC_TWIN_CHILD") == "1"
EXAMPLES = int(os.environ.get("MAXLOOP_PIC_DIFF_EXAMPLES", "15"))
GRAY = np.array([0, 1, 3, 2], dtype=np.uint8)

if CHILD:
    from hypothesis import HealthCheck, given, settings
    from pic_twin import PicHarness, SdccTwin, TwinDiffers
    from test_fw_properties import Run, _example, sequences

    from maxloop.firmware.firmware import FLAG_CONTROL_OVERRUN, State

    @pytest.fixture(scope="module")
    def twin():
        return SdccTwin(PicHarness(Path(os.environ["MAXLOOP_PIC_HARNESS_DIR"])))

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                     HealthCheck.data_too_large])
    @given(seq=sequences())
    def test_child_random_sequences_agree(twin, seq):
        Run(twin, seq).run()

    def test_child_fixed_batch_agrees(twin):
        """The property test's fixed batch (it reaches every path: walks, refusals, drops,
        missed edges, resets, the three faults) through both builds."""
        rng = np.random.default_rng(0)
        seen: dict[str, int] = {}
        for _ in range(10):
            for k, v in Run(twin, _example(rng)).run().items():
                seen[k] = seen.get(k, 0) + v
        assert all(v > 0 for v in seen.values()), seen

    def _walk(twin, steps: int, stance_ms: int) -> None:
        """Heel strikes alternating feet, the hip swinging the step's way at one edge per two
        fast ticks, the other encoders missing edges now and then."""
        hip = 0
        rng = np.random.default_rng(7)
        twin.run_pins(np.zeros(10, np.uint8), outer=True, inner=False, start=True)
        for _ in range(6):
            twin.run_pins(np.zeros(10, np.uint8))
        twin.run_pins(np.zeros(10, np.uint8), start=False)
        for k in range(steps):
            direction = -1 if twin.state == State.OUTER_STANCE else 1
            swing_inner = twin.state == State.OUTER_STANCE
            for t in range(stance_ms):
                hip += direction * 5
                edges = hip + np.arange(10) * direction // 2
                pins = GRAY[edges % 4] | (GRAY[rng.integers(0, 4, 10)] << 2)
                last = t == stance_ms - 1
                twin.run_pins(pins.astype(np.uint8), outer=swing_inner or last,
                              inner=not swing_inner or last)
            for _ in range(12):                      # double support, then the old foot lifts
                twin.run_pins(np.full(10, GRAY[hip % 4], np.uint8), outer=True, inner=True)
            twin.run_pins(np.full(10, GRAY[hip % 4], np.uint8), outer=swing_inner, inner=not swing_inner)
        twin.read_uart()

    def test_child_counts_wrap_and_counters_saturate(twin):
        """Encoder 0 forward past +32767 and back past -32768 at one edge per fast tick,
        encoder 1 missing an edge at every other fast tick (its error counter saturates at
        255): counts and frames equal at every control tick."""
        twin.set_params(twin.default_params)
        twin.reset()
        pos = 0
        for block in range(3400 + 6800):
            step = 1 if block < 3400 else -1
            edges = pos + step * np.arange(1, 11)
            pos = int(edges[-1])
            miss = (np.arange(10) % 2) * 2          # encoder 1: both channels every other tick
            pins = GRAY[edges % 4] | (GRAY[miss % 4] << 2)
            twin.run_pins(pins.astype(np.uint8))
            if block == 3399:
                assert twin.outputs().encoder_counts[0] == 34000 - 65536      # wrapped up
        out = twin.outputs()
        assert pos == -34000 and out.encoder_counts[0] == 65536 - 34000      # wrapped down
        assert out.encoder_errors[1] == 255
        twin.read_uart()

    def test_child_torn_reads_retry(twin):
        """The encoders' torn-read retry: on each encoder, a fast tick landing inside a read of
        its count (after the high byte's load, or the low byte's), on edges that carry into the
        high byte (255 -> 256), borrow from it (256 -> 255, 0 -> -1) and on one that does not:
        the read returns the count after the tick, as the gcc build's read after it does."""
        twin.set_params(twin.default_params)
        twin.reset()
        for enc in range(4):
            pos = 0

            def pins(p: int, enc: int = enc) -> int:
                return int(GRAY[p % 4]) << (2 * enc)

            def move(to: int) -> int:
                step = 1 if to > pos else -1
                seq = [pins(p) for p in range(pos + step, to + step, step)]
                for k in range(0, len(seq), 10):
                    twin.run_pins(np.array(seq[k:k + 10], np.uint8))
                return to

            pos = move(255)
            for after_low, step, want in ((False, 1, 256), (True, -1, 255), (True, 1, 256),
                                          (False, 1, 257), (False, -1, 256)):
                pos += step
                assert twin.run_pin_torn(pins(pos), enc, after_low) == want
            pos = move(0)
            for after_low, step, want in ((False, -1, -1), (True, 1, 0), (True, -1, -1)):
                pos += step
                assert twin.run_pin_torn(pins(pos), enc, after_low) == want
            pos = move(0)
        twin.read_uart()

    def test_child_steps_past_255_and_ticks_past_65535(twin):
        """520 heel strikes (step_count and the wrapping switch-on counters past 255), then the tick
        count past 65535 (the UART held meanwhile, then frames again with the overflow flag)."""
        twin.set_params(twin.default_params, min_stance_ms=50, step_timeout_ms=5000,
                        strike_hip_counts=20)
        twin.reset()
        _walk(twin, 520, 52)
        out = twin.outputs()
        # 520 strikes: the frame's step count byte and each valve's 8-bit switch-on counter
        # (260 or 261 switch-ons each) wrapped, docs/telemetry.md
        assert out.step_count == 520 and all(0 < n < 10 for n in out.valve_switch_ons)
        twin.hold_uart(True)                # nothing received: many ticks per command
        twin.run(10 * (65_540 - out.tick_ms))
        twin.hold_uart(False)
        twin.run(10 * 100)                  # frames past tick 65535, and the overflow flag
        assert twin.outputs().tick_ms > 65_536
        twin.read_uart()

    def test_child_telemetry_raise_reaches_the_frame_on_the_pic(twin):
        """telemetry_raise (the scheduler's overrun flag; the host build never overruns, so
        its library has no entry for it): raised on the SDCC build, the next frames carry
        bit 3 in their flags, as docs/firmware.md says."""
        twin.reset()
        twin.raise_flag_on_pic(FLAG_CONTROL_OVERRUN)
        assert twin.pic.read("ho.flags") & FLAG_CONTROL_OVERRUN
        with pytest.raises(TwinDiffers, match="flags"):
            twin.run(10)
        twin.reset()


# ---- the parent tests: build the images, run the child ----------------------------------

def _child(harness_dir: Path, *select: str, examples: int = EXAMPLES) -> subprocess.CompletedProcess:
    env = dict(os.environ, MAXLOOP_PIC_TWIN_CHILD="1", MAXLOOP_PIC_HARNESS_DIR=str(harness_dir),
               MAXLOOP_PIC_DIFF_EXAMPLES=str(examples))
    return subprocess.run([sys.executable, "-m", "pytest", __file__, "-q", "-p", "no:xdist",
                           "-p", "no:cacheprovider", "-x", *select], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=None)


def _build(out: Path, override: Path | None = None) -> None:
    env = dict(os.environ, MAXLOOP_PIC_HARNESS="1", MAXLOOP_PIC_OUT=str(out))
    if override is not None:
        env["MAXLOOP_PIC_SRC_OVERRIDE"] = str(override)
    proc = subprocess.run(["tools/pic/build_firmware.sh"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]


@pytest.fixture(scope="module")
def workdir():
    path = Path(tempfile.mkdtemp(prefix="ml-twin-"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.mark.skipif(CHILD, reason="the parent's test")
def test_sdcc_and_gcc_builds_agree_on_every_output_and_frame(workdir):
    if shutil.which("gpsim") is None:
        pytest.skip("needs gpsim (make firmware pil)")
    _build(workdir / "harness")
    proc = _child(workdir / "harness", "-k", "child")
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert "6 passed" in proc.stdout, proc.stdout[-2000:]


@pytest.mark.skipif(CHILD, reason="the parent's test")
def test_a_read_without_its_retry_is_caught(workdir):
    """Negative control for the torn-read test: the harness built with an encoder_count that
    does not retry (one attempt) returns a torn count when the tick lands after the high byte's
    load on a carry: the child says so."""
    src = (REPO / "firmware" / "src" / "encoder.c").read_text()
    needle = "    } while (h != enc.hi[i])"
    assert needle in src
    override = workdir / "no-retry-src"
    override.mkdir(exist_ok=True)
    (override / "encoder.c").write_text(src.replace(needle, "    } while (0)"))
    _build(workdir / "no-retry", override)
    proc = _child(workdir / "no-retry", "-k", "torn_reads")
    assert proc.returncode == 1, (proc.stdout + proc.stderr)[-3000:]
    assert "TwinDiffers" in proc.stdout and "read across a fast tick" in proc.stdout, \
        proc.stdout[-3000:]


@pytest.mark.skipif(CHILD, reason="the parent's test")
def test_a_change_only_the_sdcc_build_sees_is_caught(workdir):
    """Negative control: the harness built with a controller whose latch pulse lasts one
    tick longer (as a miscompiled or #ifdef'd SDCC path would) differs on the fixed batch."""
    src = (REPO / "firmware" / "src" / "controller.c").read_text()
    needle = "ctl.latch_outer_ms = params_active.latch_pulse_ms;"
    assert needle in src
    override = workdir / "mutant-src"
    override.mkdir(exist_ok=True)
    (override / "controller.c").write_text(src.replace(
        needle, "ctl.latch_outer_ms = (uint8_t)(params_active.latch_pulse_ms + 1u);"))
    _build(workdir / "mutant", override)
    proc = _child(workdir / "mutant", "-k", "fixed_batch")
    assert proc.returncode == 1, (proc.stdout + proc.stderr)[-3000:]
    assert "TwinDiffers" in proc.stdout and "valves" in proc.stdout, proc.stdout[-3000:]
