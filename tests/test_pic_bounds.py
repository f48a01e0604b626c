"""The path analysis (tools/pic/wcet.py) and the response-time figures of tools/pic/resources.py
on small programs whose answers are counted by hand, and the built image's bounds against what
was observed of it."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.pic
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools" / "pic"))
import resources  # noqa: E402
import wcet  # noqa: E402


def program(lines: dict[int, str]) -> dict[int, tuple[str, str]]:
    out = {}
    for addr, text in lines.items():
        op, _, args = text.partition(" ")
        out[addr] = (op, args.strip())
    return out


def test_the_longest_path_takes_the_skip_and_the_callee():
    code = program({
        0x00: "btfsc 0x03, 0x2",   # 1 (fall through) or 2 (skip)
        0x01: "goto 0x0004",       # 2
        0x02: "call 0x0010",       # 2 + callee
        0x03: "return",            # 2
        0x04: "return",
        0x10: "nop",               # callee: 1 + 2
        0x11: "return",
    })
    w = wcet.Wcet(code, {0x00: "_f", 0x10: "_g"})
    # skip path: 2 (skip) + 2 + 3 (callee) + 2 = 9; fall-through: 1 + 2 + 2 = 5
    assert w.function(0x10) == 3
    assert w.path(0x00, stops=()) == 9


def test_a_loop_needs_a_bound_and_takes_it():
    code = program({
        0x00: "decfsz 0x20, 0x1",  # 1, or 2 when it skips out
        0x01: "goto 0x0000",       # 2: the back edge
        0x02: "return",
    })
    with pytest.raises(wcet.WcetError, match="no bound"):
        wcet.Wcet(code, {0x00: "_spin"}).path(0x00, stops=())
    w = wcet.Wcet(code, {0x00: "_spin"})
    # three passes round the loop: 3 x (1 + 2) then the skip (2) and the return (2)
    assert w.path(0x00, stops=(), back_edges=3) == 3 * 3 + 2 + 2


def test_a_path_that_cannot_end_within_its_bounds_is_no_path():
    # a main loop: the call that finds the tick not due (0x00), a UART pass (0x03-0x04), round
    # again, and the call that finds it due: one pass to GO (0x05) from the return of the first
    code = program({
        0x00: "call 0x0010",       # 2 + 2 (the due check)
        0x01: "btfsc 0x20, 0x0",   # 1, or 2 when not due
        0x02: "goto 0x0005",       # 2
        0x03: "nop",               # 1: the UART's work
        0x04: "goto 0x0000",       # 2: round the loop
        0x05: "nop",               # the stop: 1
        0x10: "return",
    })
    w = wcet.Wcet(code, {0x00: "_main", 0x10: "_due"})
    # not due (2) + pass (1 + 2) + due check (4) + due (1 + 2) + GO (1); a second UART pass
    # that could reach GO only round the loop again (over its bound) is not a path
    assert w.path(0x01, stops=(0x05,), back_edges=1) == 2 + 3 + 4 + 3 + 1
    spin = program({0x00: "nop", 0x01: "goto 0x0000"})     # no way out at all
    with pytest.raises(wcet.WcetError, match="within its loop bounds"):
        wcet.Wcet(spin, {0x00: "_spin"}).path(0x00, stops=(), back_edges=2)


def test_a_computed_jump_is_refused_but_a_switch_table_is_followed():
    computed = program({0x00: "movwf 0x02", 0x01: "return"})
    with pytest.raises(wcet.WcetError, match="computed jump"):
        wcet.Wcet(computed, {0x00: "_f"}).path(0x00, stops=())
    table = program({
        0x00: "movwf 0x02",   # 2
        0x01: "goto 0x0003",  # 2
        0x02: "goto 0x0004",
        0x03: "return",
        0x04: "nop",          # the longer case: 1 + 2
        0x05: "return",
    })
    assert wcet.Wcet(table, {0x00: "_f"}).path(0x00, stops=()) == 2 + 2 + 1 + 2


def test_response_time_is_the_least_fixed_point():
    # R = 1000 + ceil(R / 500) * 300: 1000 -> 1600 -> 2200 -> 2500 -> 2500
    assert resources.response_time(1000, 300, 500) == 2500
    # an interrupt that takes the whole period never lets the work finish
    assert resources.response_time(1000, 500, 500, limit=50_000) == 50_000


def test_the_demand_spreads_the_encoders_edges_over_the_window():
    by_movers = [100, 200, 230, 260, 290]
    # 4 ticks, one edge per 4 ticks on each: 4 edges in all, spread one per tick is worst
    assert resources.demand(4, by_movers, 4) == 4 * 200
    # one edge per tick on all four: every tick the worst
    assert resources.demand(3, by_movers, 1) == 3 * 290
    # 10 ticks at one edge per 15: still one edge each, so 4 ticks of one mover, 6 idle
    assert resources.demand(10, by_movers, 15) == 4 * 200 + 6 * 100


def test_the_images_bounds_hold_against_its_observed_maxima():
    rep_path = ROOT / "build" / "pic16f877" / "resources.json"
    if not rep_path.is_file():
        pytest.skip("needs the built image (make firmware)")
    rep = json.loads(rep_path.read_text())
    assert rep["isr_classes_measured"] == 2 * 6 ** 4
    assert rep["isr_cycles_worst_classes"] <= rep["isr_cycles_bound"] <= rep["fast_tick_cycles"]
    assert rep["isr_cycles_worst"] <= rep["isr_cycles_bound"]
    # every observed tick's own work lies under the path bound of GO..PORTC
    for key in ("control_tick_own_cycles_worst", "walking_control_tick_own_cycles_worst"):
        assert rep[key] <= rep["control_tick_cycles_bound"]
    resp = rep["control_response_cycles"]
    # the rated speed is one the BOUND meets (the build's budget check), not only the observed work
    assert resp[str(rep["rated_edges_every_fast_ticks"])]["bound"] <= rep["control_tick_cycles"]
    for r in resp.values():
        assert r["observed_work"] <= r["bound"]
