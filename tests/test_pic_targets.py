"""`--target both`'s frame pairing (host/targets.py): frames are paired by tick within each run
of the firmware, so a reset (a brown-out: tick_ms starts again) compares cleanly."""
from __future__ import annotations

from types import SimpleNamespace

from maxloop.host.targets import firmware_runs, pair_frames


def frames(*ticks: int, tag: str) -> list:
    return [SimpleNamespace(tick_ms=t, tag=tag) for t in ticks]


def test_a_reset_starts_a_new_run_and_runs_pair_in_order():
    host = frames(20, 40, 60, 80, 20, 40, tag="h")
    pic = frames(20, 40, 60, 20, 40, 60, tag="p")
    assert [[f.tick_ms for f in r] for r in firmware_runs(host)] == [[20, 40, 60, 80], [20, 40]]
    pairs = pair_frames(host, pic)
    # run 1: 20, 40, 60 (the PIC's 80 is missing); run 2: 20, 40 (the host's 60 is missing)
    assert [(a.tick_ms, b.tick_ms) for a, b in pairs] == [(20, 20), (40, 40), (60, 60), (20, 20), (40, 40)]
    # no frame of one run paired with the other run's frame of the same tick
    first, second = host[:4], host[4:]
    assert all(any(a is f for f in first) for a, _ in pairs[:3])
    assert all(any(a is f for f in second) for a, _ in pairs[3:])
