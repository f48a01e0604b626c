"""The public API (docs/api.md): `maxloop.walk()` gives what `maxloop sim` writes, the pytest
plugin's `walk` fixture tells a walk over a 3 mm step down from a fall at a 30 mm ledge, and a
library older than its sources is refused with the command that rebuilds it."""
from __future__ import annotations

import ctypes
import ctypes.util
import json
import shutil
import textwrap
from pathlib import Path

import pytest

import maxloop
from maxloop.core.errors import UserError
from maxloop.core.paths import checkout, source_root
from maxloop.core.source_hash import LIBRARIES
from maxloop.core.stale import built_hash, current_hash, refuse_stale
from maxloop.host.cli import main

# what differs between two runs of the same walk: the machine's speed
WALL_CLOCK_KEYS = ("wall_s", "x_real_time", "x_real_time_cpu")
# The user's test of the README, run by pytest in another folder with only the plugin's fixture.
USER_TEST = textwrap.dedent("""
    from maxloop import assert_walk

    def test_a_3_mm_step_down(walk):
        assert_walk(walk(seconds=20, floor="step:3:-0.003"))

    def test_a_30_mm_ledge(walk):
        assert_walk(walk(seconds=20, floor="step:3:0.03"))
""")


def comparable(summary: dict) -> dict:
    doc = json.loads(json.dumps(summary, default=str))
    return {k: v for k, v in doc.items() if k not in WALL_CLOCK_KEYS}


def test_walk_summary_is_the_summary_json_of_maxloop_sim(tmp_path):
    out = tmp_path / "run"
    assert main(["sim", "--seconds", "6", "--floor", "step:3:-0.003", "--seed", "2",
                 "--no-plots", "--out", str(out)]) == 0
    written = json.loads((out / "summary.json").read_text())
    w = maxloop.walk(seconds=6, floor="step:3:-0.003", seed=2)
    assert comparable(w.summary) == comparable(written)
    assert set(WALL_CLOCK_KEYS) <= set(written)          # the keys left out are there
    assert "energy" in written and "firmware" in written and "gate" in written
    assert w.steps == written["steps"] > 3 and w.fell is False and w.fall is None
    assert w.uart == (out / "telemetry.bin").read_bytes()
    assert len(w.truth["t_s"]) > 0


def test_a_walk_given_steps_stops_at_them():
    w = maxloop.walk(steps=4)
    assert w.steps == 4 and not w.fell


def test_bad_walk_arguments_are_one_clear_error():
    for kwargs in ({"seconds": -1}, {"steps": 0}, {"seed": -3}, {"floor": "stairs"},
                   {"target": "fpga"}, {"launch": "jump"}, {"firmware": Path("/nonexistent.so")},
                   {"inject": "no-such-fault"}):
        with pytest.raises(UserError):
            maxloop.walk(**{"seconds": 1, **kwargs})


def test_assert_walk_names_the_failed_requirement():
    w = maxloop.walk(seconds=8)
    maxloop.assert_walk(w, "speed_m_s>=0.3")
    with pytest.raises(AssertionError, match=r"requirement speed_m_s>=0.9 failed: speed_m_s = 0\.4"):
        maxloop.assert_walk(w, "speed_m_s>=0.9")


def test_the_walk_fixture_passes_a_step_down_and_names_the_fall_at_a_ledge(pytester):
    """The plugin as a user's project gets it (the pytest11 entry point; another folder)."""
    pytester.makepyfile(test_user=USER_TEST)
    run = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    run.assert_outcomes(passed=1, failed=1)
    text = run.stdout.str()
    assert "test_a_30_mm_ledge" in text and "FAILED" in text
    # the failure names the fall: its kind, time and step
    assert "the walk fell (" in text and " s simulated, in step " in text


def test_the_plugin_runs_the_firmware_its_options_name(pytester):
    """--maxloop-firmware PATH is what `walk` runs; baseline_walk runs --maxloop-baseline-rev's
    firmware, built once in the cache from that revision (here HEAD of this checkout)."""
    lib = checkout() / "build" / "host" / "libmaxloop.so"
    pytester.makepyfile(test_options=f"""
        from pathlib import Path

        def test_walk_runs_the_given_library(walk, maxloop_firmware):
            assert maxloop_firmware == Path({str(lib)!r})
            assert walk(seconds=3).firmware.library == maxloop_firmware

        def test_baseline_walk_runs_the_revision(baseline_walk, maxloop_baseline_firmware):
            assert "fw-rev" in maxloop_baseline_firmware.parts
            w = baseline_walk(seconds=8)
            assert w.firmware.library == maxloop_baseline_firmware and not w.fell
    """)
    run = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", "--maxloop-firmware", str(lib),
                                        "--maxloop-baseline-rev", "HEAD", "--maxloop-repo", str(checkout()))
    run.assert_outcomes(passed=2)


def test_a_library_older_than_its_sources_is_refused_with_the_rebuild(tmp_path, monkeypatch):
    from maxloop.firmware import firmware as binding

    tree = tmp_path / "tree"
    for folder in LIBRARIES["firmware"]["folders"]:
        shutil.copytree(source_root() / folder, tree / folder)
    fw = binding.Firmware()
    assert built_hash(fw._lib, "firmware") == current_hash("firmware", tree)   # a copy is as fresh
    (tree / "firmware" / "src" / "controller.c").open("a").write("/* a change */\n")
    with pytest.raises(UserError, match="older than its sources") as err:
        refuse_stale(fw._lib, fw.library_path, "firmware", root=tree)
    assert "make lib" in err.value.fix
    fw.close()
    # the same through Firmware(): its sources are the tree's now
    monkeypatch.setattr("maxloop.core.stale.source_root", lambda: tree)
    with pytest.raises(UserError, match="older than its sources"):
        binding.Firmware()
    # where the sources are not all there (an installed wheel's view), the library is trusted
    (tree / "firmware" / "bsp" / "host" / "cflags.txt").unlink()
    binding.Firmware().close()


def test_a_library_without_a_source_hash_is_refused():
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    with pytest.raises(UserError, match="carries no source hash"):
        refuse_stale(libc, Path("libc.so"), "firmware")


def test_every_library_of_the_checkout_carries_todays_source_hash():
    from maxloop.firmware.firmware import Firmware
    from maxloop.sim.plant import engine as native_lib

    fw = Firmware()
    assert built_hash(fw._lib, "firmware") == current_hash("firmware")
    fw.close()
    native_lib.library()            # loads, and refuses a stale library (its binding is cffi's)
    assert built_hash(ctypes.CDLL(str(native_lib.LIBRARY_PATH)), "engine") == current_hash("engine")
    root = checkout()
    assert root is not None        # the tests run from the checkout's editable install
    for rel, name in (("build/host/libmaxloop.so", "firmware"), ("build/sim/libmaxloop_sim.so", "engine")):
        assert built_hash(ctypes.CDLL(str(root / rel)), name) == current_hash(name), rel
