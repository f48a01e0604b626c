"""Declared once: the firmware's parameters (firmware/src/params_list.h) and signal bits
(firmware/src/signals.h) are written in one place in C, and the Python side either builds
itself from the library's export of those lists or is checked against it at load."""
from __future__ import annotations

import ctypes
import dataclasses
import re
from pathlib import Path

import pytest

from maxloop.firmware import firmware as fwmod
from maxloop.firmware import signals
from maxloop.firmware.firmware import Firmware, LibraryMismatch
from maxloop.core.errors import UserError
from fw_support import documented_params
from maxloop.host import pic_eeprom

SRC = Path(__file__).resolve().parents[1] / "firmware" / "src"


def c_params_list() -> list[dict]:
    """PARAMS_LIST read by this test's own parser (not host/pic_eeprom.py's)."""
    body = (SRC / "params_list.h").read_text().split("#define PARAMS_LIST(X)", 1)[1]
    body = re.sub(r"/\*.*?\*/", " ", body, flags=re.S).split("#endif")[0]
    rows = re.findall(r"X\((\w+),\s*(uint8_t|uint16_t),\s*(\d+)u,\s*(\d+)u,\s*(\d+)u,"
                      r"\s*\"(\w+)\",\s*([01])\)", body)
    assert len(rows) == body.count("X("), "an entry this parser cannot read"
    return [{"name": n, "size_bytes": 1 if t == "uint8_t" else 2, "default": int(d),
             "low": int(lo), "high": int(hi), "unit": u, "power_of_two": p == "1"}
            for n, t, d, lo, hi, u, p in rows]


def c_signals() -> dict[str, int]:
    """The X(name, bit, meaning) entries of signals.h, as masks."""
    text = (SRC / "signals.h").read_text()
    rows = re.findall(r"X\((\w+),\s*(\d+),\s*\"", text)
    assert rows
    return {name: 1 << int(bit) for name, bit in rows}


def _spec_dict(spec) -> dict:
    return {k: getattr(spec, k) for k in
            ("name", "size_bytes", "default", "low", "high", "unit", "power_of_two")}


def test_python_parameters_are_the_c_list(fw):
    listed = c_params_list()
    assert len(listed) >= 6
    # the library's table, as the binding read it
    assert [_spec_dict(s) for s in fw.param_specs] == listed
    # FirmwareParams: its fields, in struct order, its defaults and ranges
    assert [f.name for f in dataclasses.fields(fwmod.FirmwareParams)] == [p["name"] for p in listed]
    assert dataclasses.asdict(fw.default_params) == {p["name"]: p["default"] for p in listed}
    assert fw.param_limits == {p["name"]: (p["low"], p["high"]) for p in listed}
    # the ctypes mirror: sizes, and offsets the C compiler gave them
    mirror = fwmod._Params
    assert [ctypes.sizeof(t) for _, t in mirror._fields_] == [p["size_bytes"] for p in listed]
    assert [getattr(mirror, p["name"]).offset for p in listed] == [s.offset_bytes for s in fw.param_specs]
    # what the firmware does with a fresh reset is what the list says
    assert dataclasses.asdict(fw.params) == {p["name"]: p["default"] for p in listed}


def test_the_eeprom_layout_is_the_c_list_and_the_library_table(fw):
    listed = c_params_list()
    assert [{**dataclasses.asdict(s), "size_bytes": s.size_bytes} for s in pic_eeprom.PARAMS] == [
        {**p, "c_type": "uint8_t" if p["size_bytes"] == 1 else "uint16_t"} for p in listed]
    assert [s.offset_bytes for s in fw.param_specs] == [
        sum(p["size_bytes"] for p in listed[:i]) for i in range(len(listed))]
    assert pic_eeprom.BLOCK_BYTES == sum(p["size_bytes"] for p in listed) + 2
    assert [f.name for f in dataclasses.fields(pic_eeprom.EepromParams)] == [p["name"] for p in listed]
    # a block the Python side writes is one the firmware's own checksum accepts
    block = pic_eeprom.block(fw.default_params)
    assert int.from_bytes(block[-2:], "little") == fw.params_checksum(fw.default_params)


def test_every_parameter_has_its_doc_line(fw):
    documented = documented_params()
    assert documented == {s.name: {k: v for k, v in _spec_dict(s).items() if k != "name"}
                          for s in fw.param_specs}


def test_the_library_exports_the_signal_bits_of_signals_h_and_python_has_the_same(fw):
    lib = fw._lib
    exported = {}
    mask = ctypes.c_uint32()
    for i in range(lib.ml_signal_count()):
        name = lib.ml_signal(i, ctypes.byref(mask)).decode()
        exported[name] = mask.value
    assert lib.ml_signal(lib.ml_signal_count(), ctypes.byref(mask)) is None
    assert exported == c_signals() == signals.C_NAMES
    assert len(exported) == 13


def test_the_modules_that_re_export_the_bits_give_the_same_values():
    from maxloop.host import telemetry
    from maxloop.sim.plant import gas, pneumatics

    masks = (signals.VALVE_FRONT, signals.VALVE_BACK, signals.VALVE_LATCH_OUTER,
             signals.VALVE_LATCH_INNER)
    assert (pneumatics.FRONT, pneumatics.BACK, pneumatics.LATCH_OUTER, pneumatics.LATCH_INNER) == masks
    assert (telemetry.V_FRONT, telemetry.V_BACK, telemetry.V_LATCH_OUTER, telemetry.V_LATCH_INNER) == masks
    assert tuple(1 << b for b in (gas.VALVE_FRONT, gas.VALVE_BACK, gas.VALVE_LATCH_OUTER,
                                  gas.VALVE_LATCH_INNER)) == masks
    assert (fwmod.IN_OUTER, fwmod.IN_INNER, fwmod.IN_START) == (
        telemetry.IN_OUTER, telemetry.IN_INNER, telemetry.IN_START) == (1, 2, 4)
    assert (telemetry.F_PARAM_REFUSED, telemetry.F_PARAMS_DEFAULTED, telemetry.F_UART_OVERFLOW) == (
        fwmod.FLAG_PARAM_REFUSED, fwmod.FLAG_PARAM_DEFAULTS, fwmod.FLAG_UART_OVERFLOW)


def test_a_signal_bit_python_has_wrong_is_a_clear_error_at_load(monkeypatch):
    monkeypatch.setitem(signals.C_NAMES, "VALVE_BACK", 0x40)
    with pytest.raises(LibraryMismatch) as err:
        Firmware()
    assert isinstance(err.value, UserError)
    assert "VALVE_BACK is 0x02 in the library, 0x40 in Python" in str(err.value)
    assert "signals.h" in err.value.fix


def test_a_signal_only_one_side_has_is_a_clear_error_at_load(monkeypatch):
    monkeypatch.setitem(signals.C_NAMES, "VALVE_EXTRA", 0x10)
    with pytest.raises(LibraryMismatch, match="VALVE_EXTRA only in binding/signals.py"):
        Firmware()
    monkeypatch.delitem(signals.C_NAMES, "VALVE_EXTRA")
    monkeypatch.delitem(signals.C_NAMES, "IN_START")
    with pytest.raises(LibraryMismatch, match="IN_START only in the library"):
        Firmware()


def test_a_library_with_another_parameter_list_is_refused(monkeypatch):
    """Two libraries in one process must lay params_t out alike; a field of another size is
    refused. Defaults and ranges are each library's own: a revision that changes a default is
    what `maxloop compare --firmware-rev` runs side by side with the current one."""
    model = fwmod._param_model()
    first = model.specs[0]
    resized = (dataclasses.replace(first, size_bytes=3 - first.size_bytes), *model.specs[1:])
    monkeypatch.setattr(fwmod, "_model", fwmod._build_model(resized))
    with pytest.raises(LibraryMismatch, match="another parameter list.*latch_pulse_ms"):
        Firmware()
    other_default = (dataclasses.replace(first, default=first.default + 1), *model.specs[1:])
    monkeypatch.setattr(fwmod, "_model", fwmod._build_model(other_default))
    fw = Firmware()
    assert getattr(fw.default_params, first.name) == first.default, "the library's own default"
    fw.close()


def test_a_parameter_added_to_the_list_alone_reaches_python(tmp_path):
    """The list line is all the code a new parameter needs: a library built from a copy of
    the firmware with one more entry gives Python the new field, its default and range."""
    import shutil
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    fw_copy = tmp_path / "firmware"
    shutil.copytree(root / "firmware", fw_copy)
    header = fw_copy / "src" / "params_list.h"
    text = header.read_text()
    last = '"edges",   0) /* too-soon edges: chatter */'   # the list's last entry
    assert last in text
    header.write_text(text.replace(last, last + ' \\\n    X(extra_ms, uint8_t, 3u, 2u, 9u, "ms", 0)'))
    lib = tmp_path / "libmaxloop.so"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-fPIC",
                    "-shared", f"-I{fw_copy / 'src'}", f"-I{fw_copy / 'bsp' / 'host'}", "-o", str(lib),
                    *map(str, sorted((fw_copy / "src").glob("*.c"))),
                    str(fw_copy / "bsp" / "host" / "maxloop_host.c")], check=True)
    probe = f"""
import dataclasses
from maxloop.firmware.firmware import Firmware, ParameterRefused
from maxloop.host import pic_eeprom
fw = Firmware(library={str(lib)!r})     # the first library loaded: it makes FirmwareParams
from maxloop.firmware.firmware import FirmwareParams
assert [f.name for f in dataclasses.fields(FirmwareParams)][-1] == "extra_ms"
assert fw.default_params.extra_ms == 3 and fw.param_limits["extra_ms"] == (2, 9)
assert fw.params.extra_ms == 3
assert fw.set_params(extra_ms=9).extra_ms == 9
try:
    fw.set_params(extra_ms=10)
    raise SystemExit("extra_ms=10 accepted")
except ParameterRefused as err:
    assert err.field == "extra_ms" and (err.low, err.high) == (2, 9)
specs = pic_eeprom.read_params_list(pic_eeprom.Path({str(header)!r}))
assert specs[-1].name == "extra_ms" and sum(s.size_bytes for s in specs) + 2 == pic_eeprom.BLOCK_BYTES + 1
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    # and in a process that already has the repository's list, that library is refused
    probe = f"""
from maxloop.firmware.firmware import Firmware, FirmwareParams, LibraryMismatch
try:
    Firmware(library={str(lib)!r})
except LibraryMismatch as err:
    print(err.cause)
"""
    out = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True)
    assert "another parameter list" in out.stdout and "extra_ms only in" in out.stdout, out.stderr


def test_the_documented_signal_tables_are_the_c_list():
    """docs/architecture.md "Signals" tabulates the inputs and valves bits for people: they
    must say what signals.h says."""
    text = (SRC.parents[1] / "docs" / "architecture.md").read_text()
    section = text[text.index("## Signals"):text.index("Encoders, index i")]
    inputs = dict(re.findall(r"^\| (\d) \| (OUTER|INNER|START) ", section, re.M))
    valves = dict(re.findall(r"^\| (\d) \| (FRONT|BACK|LATCH_OUTER|LATCH_INNER) \|", section, re.M))
    listed = c_signals()
    assert {f"IN_{n}": 1 << int(b) for b, n in inputs.items()} == {
        k: v for k, v in listed.items() if k.startswith("IN_") and not k.endswith("_RAW")}
    assert {f"VALVE_{n}": 1 << int(b) for b, n in valves.items()} == {
        k: v for k, v in listed.items() if k.startswith("VALVE_")}
