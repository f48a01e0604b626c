"""The resource analysis (tools/pic/resources.py) on small images whose answers are known,
and the EEPROM parameter file against gputils' own encoding of data EEPROM."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from maxloop.host import pic_eeprom

pytestmark = pytest.mark.pic
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools" / "pic"))
import resources  # noqa: E402

LKR = Path("/usr/share/gputils/lkr/16f877_g.lkr")
if shutil.which("gpasm") is None or shutil.which("gplink") is None or not LKR.is_file():
    pytest.skip("needs gputils (make firmware installs it)", allow_module_level=True)

# main calls a (depth 1), a calls b in another code page (2), b calls c (3); the ISR calls
# d, d calls c as well when SHARED is set. Reset goes to main through a PAGESEL'd goto.
ASM = """
    list p=16f877
    #include <p16f877.inc>
    global _main, _a, _b, _c, _d, _isr
STARTUP code 0x0000
    nop
    pagesel _main
    goto _main
INTVEC code 0x0004
_isr:
    pagesel _d
    call _d
    pagesel $
    retfie
P0 code
_main:
    pagesel _a
    call _a
    pagesel $
    goto _main
_a:
    pagesel _b
    call _b
    pagesel $
    return
_d:
    {d_body}
    return
_c:
    return
P1 code 0x0800
_b:
    pagesel _c
    call _c
    pagesel $
    return
    end
"""


def build(tmp: Path, shared: bool) -> resources.CallGraph:
    body = "pagesel _c\n    call _c\n    pagesel $" if shared else "nop"
    (tmp / "t.asm").write_text(ASM.replace("{d_body}", body))
    subprocess.run(["gpasm", "-c", "t.asm"], cwd=tmp, check=True, capture_output=True)
    subprocess.run(["gplink", "-q", "-m", "-s", str(LKR), "-o", "t.hex", "t.o"], cwd=tmp,
                   check=True, capture_output=True)
    info = resources.parse_map(tmp / "t.map")
    return resources.call_graph(resources.disassemble(tmp / "t.hex"), info)


def test_call_depth_follows_calls_across_code_pages(tmp_path):
    g = build(tmp_path, shared=False)
    by_name = {n: e for e, n in g.names.items()}
    assert g.depth(0x0000) == 3                      # main > a > b > c, reached by goto
    assert g.depth(0x0004) == 1                      # isr > d
    assert g.chain(by_name["_main"]) == ["_main", "_a", "_b", "_c"]
    assert not g.reachable(0x0000) & g.reachable(0x0004)


def test_a_function_shared_by_main_and_the_isr_is_found(tmp_path):
    g = build(tmp_path, shared=True)
    shared = {g.names[e] for e in g.reachable(0x0000) & g.reachable(0x0004)}
    assert shared == {"_c"}
    assert g.depth(0x0004) == 2


def test_the_built_image_report_is_within_budget():
    rep_path = ROOT / "build" / "pic16f877" / "resources.json"
    if not rep_path.is_file():
        pytest.skip("no PIC image: run make firmware")
    rep = json.loads(rep_path.read_text())
    assert rep["program_words"] <= rep["program_words_max"] == 8192
    assert rep["ram_bytes"] <= rep["ram_bytes_max"] == 368
    assert rep["stack_levels"] <= rep["stack_levels_max"] == 8
    assert rep["stack_levels"] == max(rep["stack_init_depth"],
                                      rep["stack_main_depth"] + 1 + rep["stack_isr_depth"])
    assert rep["isr_cycles_worst"] < rep["fast_tick_cycles"] == 500
    assert rep["isr_samples"] >= 1999


def test_eeprom_file_matches_gpasm_data_eeprom_and_the_firmware_checksum(tmp_path):
    from maxloop.firmware.firmware import Firmware

    fw = Firmware()
    try:
        params = replace(fw.params, latch_pulse_ms=80, debounce_ms=7)
        block = pic_eeprom.block(params)
        assert int.from_bytes(block[-2:], "little") == fw.params_checksum(params)
    finally:
        fw.close()
    assert pic_eeprom.parse_block(block) == pic_eeprom.EepromParams(**params.__dict__)
    assert pic_eeprom.parse_block(block[:3] + bytes([block[3] ^ 0x40]) + block[4:]) is None
    assert pic_eeprom.parse_block(b"\xff" * pic_eeprom.BLOCK_BYTES) is None   # a new chip
    (tmp_path / "ee.asm").write_text(
        "    list p=16f877\n    org 0x2100\n    de " + ",".join(f"{b:#04x}" for b in block) + "\n    end\n")
    subprocess.run(["gpasm", "ee.asm"], cwd=tmp_path, check=True, capture_output=True)
    assert pic_eeprom.eeprom_hex(block).split() == (tmp_path / "ee.hex").read_text().split()


def test_control_period_busy_cycles_add_the_interrupts_outside_the_tick():
    # Ticks at 1000 and 6000 (ADCON0 written twice each, as the board's read-modify-write
    # does), interrupts of 100 cycles every 500: three inside each tick (its wall time
    # includes them), the other seven of its control period outside it.
    adcon = [1000, 1002, 6000, 6002]
    portc = [2500, 7500]
    entries = [(k * 500 + 10, 100) for k in range(30)]
    ticks, busy = resources.control_ticks(adcon, portc, entries, 5000)
    assert ticks == [1498, 1498]
    assert busy == [1498 + 7 * 100, 1498 + 7 * 100]
    # A period the interrupt record does not cover is not judged.
    ticks, busy = resources.control_ticks(adcon, portc, entries[:12], 5000)
    assert ticks == [1498, 1498] and busy == []
