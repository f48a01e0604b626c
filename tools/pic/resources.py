"""Resource report of the linked PIC16F877 image, checked against the chip's budgets.

Everything is taken from the build's own outputs, not estimated:
  program words  - the words the .hex image fills in program memory (0x0000-0x1FFF);
  RAM bytes      - the distinct general-purpose file-register addresses the .map gives to
                   data sections (SFRs excluded, overlaid sections counted once);
  EEPROM bytes   - the parameter block the board reads (params_t + its 2-byte checksum);
  call depth     - the longest chain of CALLs in the disassembled image (library routines
                   included), from the reset vector and from the interrupt vector; the
                   worst case is the deepest main-context chain + 1 (the interrupt's own
                   return address) + the deepest chain inside the ISR, against 8 levels;
  ISR cycles     - measured in gpsim: the interrupt's instruction cycles from its first
                   instruction to the end of RETFIE, plus the 2-cycle jump to the vector,
                   over fast ticks in which every encoder moves, reverses or misses an edge;
                   against the fast-tick period;
  control tick   - also measured: the main loop's worst control tick, wall clock from its
                   ADC start to its valve write (the interrupts inside it included), and the
                   worst busy share of a control period (that tick plus every other
                   interrupt of the same 1 ms), both against the control-tick period.

Also checked: no function is reachable from both main and the ISR (SDCC's pic14 code keeps
locals in static registers, so such a function would be corrupted), and no initialised data
exists (the board's startup does not copy any).

Standard library only (runs before the venv exists). Usage: resources.py --build DIR
"""

from __future__ import annotations

import argparse
import json
import random
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _module(name: str, rel: str):
    """One standard-library-only module of host/ loaded from its file: this script runs
    before the venv (and so the `maxloop` package's folder mapping) exists."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod   # dataclasses look their module up while the class is built
    spec.loader.exec_module(mod)
    return mod


_gpsim = _module("maxloop_pic_gpsim", "host/gpsim.py")
_eeprom = _module("maxloop_pic_eeprom", "host/pic_eeprom.py")   # params_list.h
wcet = _module("maxloop_pic_wcet", "tools/pic/wcet.py")
GpsimError, GpsimScript, TCY_HZ = _gpsim.GpsimError, _gpsim.GpsimScript, _gpsim.TCY_HZ
BLOCK_BYTES, PARAMS, EepromParams, block = _eeprom.BLOCK_BYTES, _eeprom.PARAMS, _eeprom.EepromParams, _eeprom.block

PROGRAM_WORDS = 8192
RAM_BYTES = 368
EEPROM_BYTES = 256
STACK_LEVELS = 8
# General-purpose RAM of the 16F877 (data sheet fig. 2-3); 0x70-0x7F is mirrored in all banks.
GPR_RANGES = ((0x020, 0x07F), (0x0A0, 0x0EF), (0x110, 0x16F), (0x190, 0x1EF))


def fail(msg: str) -> None:
    print(f"maxloop: {msg}", file=sys.stderr)
    sys.exit(1)


def header_int(path: Path, name: str) -> int:
    m = re.search(rf"#define\s+{name}\s+\(?(\d+)u?l?\)?", path.read_text())
    if not m:
        fail(f"cannot find #define {name} in {path}")
    return int(m.group(1))


# ---- image --------------------------------------------------------------------------------

def hex_words(hex_path: Path) -> dict[int, int]:
    """Intel hex (INHX32) -> {word address: word}."""
    mem: dict[int, int] = {}
    base = 0
    for line in hex_path.read_text().split():
        n, addr, kind = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
        data = bytes.fromhex(line[9:9 + 2 * n])
        if kind == 4:
            base = int.from_bytes(data, "big") << 16
        elif kind == 0:
            for i in range(n):
                a = base + addr + i
                mem[a // 2] = mem.get(a // 2, 0) | (data[i] << (8 * (a & 1)))
    return mem


@dataclass
class MapInfo:
    sections: list[tuple[str, str, int, int]]   # name, type, address, size in bytes
    symbols: dict[str, tuple[int, str]]          # name -> (address, location)


def parse_map(map_path: Path) -> MapInfo:
    text = map_path.read_text()
    sections = []
    for m in re.finditer(r"^\s*(\S+)\s+(code|romdata|udata|idata|udata_ovr|udata_shr|udata_acs)"
                         r"\s+0x([0-9a-f]+)\s+(program|data)\s+0x([0-9a-f]+)\s*$", text, re.M):
        sections.append((m.group(1), m.group(2), int(m.group(3), 16), int(m.group(5), 16)))
    symbols = {}
    for m in re.finditer(r"^\s*(\S+)\s+0x([0-9a-f]+)\s+(program|data)\s+(extern|static)\s", text, re.M):
        symbols.setdefault(m.group(1), (int(m.group(2), 16), m.group(3)))
    return MapInfo(sections, symbols)


def ram_used(info: MapInfo) -> tuple[int, list[str]]:
    used: set[int] = set()
    idata = []
    for name, kind, addr, size in info.sections:
        if kind in ("udata", "idata", "udata_ovr", "udata_shr"):
            if kind == "idata" and size:
                idata.append(name)
            for a in range(addr, addr + size):
                if any(lo <= a <= hi for lo, hi in GPR_RANGES):
                    used.add(a)
    return len(used), idata


# ---- call graph ---------------------------------------------------------------------------

_DASM = re.compile(r"^([0-9a-f]+):\s+[0-9a-f]{4}\s+(\w+)\s*(.*)$")


def disassemble(hex_path: Path) -> dict[int, tuple[str, str]]:
    out = subprocess.run(["gpdasm", "-p16f877", str(hex_path)], capture_output=True, text=True)
    if out.returncode != 0:
        fail(f"gpdasm could not disassemble {hex_path}: {out.stderr.strip()}")
    code = {}
    for line in out.stdout.splitlines():
        m = _DASM.match(line.strip())
        if m and int(m.group(1), 16) < PROGRAM_WORDS:
            code[int(m.group(1), 16)] = (m.group(2).lower(), m.group(3).strip())
    return code


@dataclass
class CallGraph:
    names: dict[int, str]
    calls: dict[int, set[int]]      # entry -> entries it CALLs
    tails: dict[int, set[int]]      # entry -> entries it reaches by GOTO or by falling through
    sites: dict[int, list[tuple[int, int]]]   # entry -> (address, callee) of each CALL in it

    def depth(self, entry: int, seen: tuple[int, ...] = ()) -> int:
        """Return addresses pushed by the deepest chain starting in `entry` (0 = no CALL)."""
        if entry in seen:
            fail(f"recursion in the call graph through {self.names.get(entry, hex(entry))}")
        seen = seen + (entry,)
        d = 0
        for c in self.calls.get(entry, ()):
            d = max(d, 1 + self.depth(c, seen))
        for t in self.tails.get(entry, ()):
            d = max(d, self.depth(t, seen))
        return d

    def chain(self, entry: int) -> list[str]:
        """The deepest chain's function names, for the report."""
        best: list[str] = [self.names.get(entry, hex(entry))]
        best_d = -1
        for c in self.calls.get(entry, ()):
            d = 1 + self.depth(c)
            if d > best_d:
                best_d, best = d, [best[0]] + self.chain(c)
        for t in self.tails.get(entry, ()):
            d = self.depth(t)
            if d > best_d:
                best_d, best = d, [best[0]] + self.chain(t)
        return best

    def reachable(self, entry: int) -> set[int]:
        out, todo = set(), [entry]
        while todo:
            e = todo.pop()
            if e not in out:
                out.add(e)
                todo += list(self.calls.get(e, ())) + list(self.tails.get(e, ()))
        return out


def call_graph(code: dict[int, tuple[str, str]], info: MapInfo) -> CallGraph:
    # CALL and GOTO carry 11 address bits; the page (bits 11-12) comes from PCLATH<4:3>.
    # SDCC sets PCLATH with bcf/bsf PCLATH,3/4 (PAGESEL) right before a CALL or GOTO to
    # another page and restores the current page after a CALL, so other GOTOs stay in theirs.
    def target(addr: int) -> int:
        op, args = code[addr]
        page = addr & 0x1800
        if op in ("call", "goto"):
            settled: set[int] = set()   # the nearest write of each PCLATH bit counts
            for back in (1, 2, 3):
                prev = code.get(addr - back)
                if prev is None or prev[0] not in ("bcf", "bsf"):
                    break
                reg, bit = [int(x, 16) for x in prev[1].split(",")]
                if reg == 0x0A and bit in (3, 4) and bit not in settled:
                    settled.add(bit)
                    mask = 1 << (bit + 8)
                    page = (page | mask) if prev[0] == "bsf" else (page & ~mask)
        return page | (int(args, 16) & 0x07FF)

    targets = {0x0000, 0x0004}
    for addr, (op, args) in code.items():
        if op == "call":
            targets.add(target(addr))
    sections = {addr: name for name, kind, addr, size in info.sections if kind == "code" and addr < PROGRAM_WORDS}
    entries = sorted(targets | set(sections))
    names = {}
    by_addr: dict[int, list[str]] = {}
    for name, (addr, loc) in info.symbols.items():
        if loc == "program":
            by_addr.setdefault(addr, []).append(name)
    for e in entries:
        cands = [n for n in by_addr.get(e, []) if not re.match(r"^_S_|^_\d+_DS_$|^END_OF", n)]
        names[e] = sorted(cands, key=len)[0] if cands else sections.get(e, f"0x{e:04x}")

    def owner(a: int) -> int:
        lo, hi = 0, len(entries) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if entries[mid] <= a:
                lo = mid
            else:
                hi = mid - 1
        return entries[lo]

    calls: dict[int, set[int]] = {}
    tails: dict[int, set[int]] = {}
    sites: dict[int, list[tuple[int, int]]] = {}
    for addr in sorted(code):
        op, args = code[addr]
        f = owner(addr)
        if op == "call":
            calls.setdefault(f, set()).add(owner(target(addr)))
            sites.setdefault(f, []).append((addr, owner(target(addr))))
        elif op == "goto":
            t = owner(target(addr))
            if t != f:
                tails.setdefault(f, set()).add(t)
    # Falling through from one entry's code into the next (a CALL target inside a routine).
    for i, e in enumerate(entries[:-1]):
        nxt = entries[i + 1]
        last = max((a for a in code if e <= a < nxt), default=None)
        if last is not None and code[last][0] not in ("return", "retlw", "retfie", "goto") \
                and last + 1 == nxt and nxt not in sections:
            tails.setdefault(e, set()).add(nxt)
    return CallGraph(names, calls, tails, sites)


# ---- timing in gpsim ----------------------------------------------------------------------

def pin_waves(levels: list[int], start: int, period: int) -> dict[str, tuple[int, list]]:
    """PORTD's eight pins as gpsim stimulus edges: level k of the encoders' byte from cycle
    start + k * period (each pin low before its first edge)."""
    waves = {}
    for bit in range(8):
        edges, prev = [], 0
        for k, v in enumerate(levels):
            b = (v >> bit) & 1
            if b != prev:
                edges.append((start + k * period, b))
                prev = b
        waves[f"portd{bit}"] = (0, edges)
    return waves


def encoder_waves(ticks: int, period: int, start: int, seed: int) -> dict[str, tuple[int, list]]:
    """PORTD levels changing once per fast tick: per encoder forward, backward, both channels
    (a missed edge) or still, chosen at random, so the ISR meets every branch mix."""
    rng = random.Random(seed)
    fwd = [0, 1, 3, 2]
    state = [0, 0, 0, 0]
    levels = []
    for k in range(ticks):
        for i in range(4):
            move = rng.choice(("fwd", "back", "both", "fwd", "back", "both", "still"))
            if k < ticks // 4:
                move = ("fwd", "back", "both")[(k // 8) % 3]   # uniform stretches first
            p = fwd.index(state[i])
            if move == "fwd":
                state[i] = fwd[(p + 1) % 4]
            elif move == "back":
                state[i] = fwd[(p - 1) % 4]
            elif move == "both":
                state[i] = fwd[(p + 2) % 4]
        levels.append(sum(s << (2 * i) for i, s in enumerate(state)))
    return pin_waves(levels, start, period)


# The walking run: heel strikes on frame ticks under the same encoder load, so the strike's
# checks (docs/firmware.md "Strikes": the hip count read, the swing compared, the valve
# action) meet the frame tick's sampling in one control period.
WALK_STRIKE_TICKS = (100, 160, 220, 280)   # acceptance ticks: all multiples of 20 (frames)
WALK_MS = 300
WALK_DEBOUNCE_MS = 5


def walking_params() -> bytes:
    """The EEPROM block of the walking run: the defaults but strikes allowed 50 ms apart,
    so four fit in the run; every check stays on (the hip check with its default)."""
    values = {p.name: p.default for p in PARAMS}
    values.update(min_stance_ms=50, chatter_edges=50)
    return block(EepromParams(**values))


def walking_waves(t0: int, fast_tick_tcy: int, control_tcy: int, seed: int) -> dict[str, tuple[int, list]]:
    """Pin waves of the walking run from Timer2's start t0: START pressed on the outer foot
    (OUTER_STANCE), then strikes alternating INNER/OUTER, each accepted on a frame tick of
    WALK_STRIKE_TICKS, the old stance foot lifting 30 ms later; the hip encoder turning one
    edge per fast tick the step's way (down before an INNER strike, up before an OUTER one),
    the other three as in encoder_waves (forward, backward, both, still)."""
    rng = random.Random(seed)
    fwd = [0, 1, 3, 2]
    state = [0, 0, 0, 0]
    ticks = 10 * WALK_MS
    levels = []
    for k in range(ticks):
        ms = k // 10
        n_done = sum(1 for s in WALK_STRIKE_TICKS if s <= ms)
        hip_dir = -1 if n_done % 2 == 0 else 1       # next strike INNER (even count): down
        for i in range(4):
            p = fwd.index(state[i])
            if i == 0:
                state[0] = fwd[(p + hip_dir) % 4]
                continue
            move = rng.choice(("fwd", "back", "both", "still"))
            step = {"fwd": 1, "back": -1, "both": 2, "still": 0}[move]
            state[i] = fwd[(p + step) % 4]
        levels.append(sum(s << (2 * i) for i, s in enumerate(state)))
    waves: dict[str, tuple[int, list]] = {}
    for bit in range(8):
        edges, prev = [], 0
        for k, v in enumerate(levels):
            b = (v >> bit) & 1
            if b != prev:
                # half a fast tick before fast tick k + 1 samples it
                edges.append((t0 + k * fast_tick_tcy + fast_tick_tcy // 2, b))
                prev = b
        waves[f"portd{bit}"] = (0, edges)
    # switches, active low; an input seen from control tick m changes at t0 + (m-1) T + 0.8 T
    def at(m: int) -> int:
        return t0 + (m - 1) * control_tcy + (4 * control_tcy) // 5
    outer, inner, start = [(at(2), 0)], [], [(at(10), 0), (at(40), 1)]
    for j, s in enumerate(WALK_STRIKE_TICKS):
        first = s - WALK_DEBOUNCE_MS + 1               # accepted debounce_ms - 1 ticks later
        closing, lifting = (inner, outer) if j % 2 == 0 else (outer, inner)
        closing.append((at(first), 0))
        lifting.append((at(first + 30), 1))
    waves["portb0"] = (1, sorted(outer))
    waves["portb1"] = (1, sorted(inner))
    waves["portb2"] = (1, start)
    return waves


def measure_walking(cod: Path, info: MapInfo, fast_tick_tcy: int, control_tcy: int) -> dict:
    """The walking run in gpsim: control ticks and busy periods with heel strikes (and
    their checks) on frame ticks, all four encoders at the rated speed."""
    retfie = info.symbols["END_OF_INTERRUPT"][0]
    eeprom = walking_params()
    probe = GpsimScript(cod).eeprom(eeprom).log_writes(0x12).run_to(200_000)
    try:
        starts = [w.cycle for w in probe.execute(timeout_s=60).writes_to(0x12) if w.value & 0x04]
    except GpsimError as exc:
        fail(f"could not time the image in gpsim: {exc}")
    if not starts:
        fail("the image never starts Timer2 in gpsim")
    t0 = starts[0]
    script = GpsimScript(cod).eeprom(eeprom).analog("porta0", 2.5)
    for pin, (init, edges) in walking_waves(t0, fast_tick_tcy, control_tcy, seed=16).items():
        script.wave(pin, init, edges)
    script.log_writes(0x07, 0x1F)
    begin = t0 + 60 * control_tcy                   # after the launch, before the first strike
    script.run_to(begin)
    script.break_at(0x0004, retfie)
    script.run_stops(2 * 10 * (WALK_MS - 60 - 5))
    try:
        res = script.execute(timeout_s=240)
    except GpsimError as exc:
        fail(f"could not time the image in gpsim: {exc}")
    adcon = [w.cycle for w in res.writes_to(0x1F) if w.cycle > begin]
    portc_writes = [w for w in res.writes_to(0x07) if w.cycle > begin]
    ticks, busy = control_ticks(adcon, [w.cycle for w in portc_writes],
                                isr_entries(res.stops), control_tcy)
    own = own_work(adcon, [w.cycle for w in portc_writes], isr_entries(res.stops), control_tcy)
    # the strikes happened: each one switches the muscles over (FRONT <-> BACK)
    muscles = [w.value & 0x03 for w in portc_writes]
    switches = sum(1 for a, b in zip(muscles, muscles[1:]) if a != b)
    if switches < len(WALK_STRIKE_TICKS):
        fail(f"the walking timing run made {switches} of {len(WALK_STRIKE_TICKS)} heel strikes: "
             "its input script no longer walks the image")
    return {
        "walking_strikes": switches,
        "walking_control_tick_own_cycles_worst": max(own) if own else None,
        "walking_control_tick_cycles_worst": max(ticks) if ticks else None,
        "walking_control_period_busy_cycles_worst": max(busy) if busy else None,
    }


def isr_entries(stops) -> list[tuple[int, int]]:
    """(entry cycle, cycles) of each complete interrupt, as isr_durations counts them."""
    out, entry = [], None
    for stop in stops:
        if stop.address == 0x0004:
            entry = stop.cycle
        elif entry is not None:
            out.append((entry, stop.cycle + 1 + 2 - (entry + 1)))
            entry = None
    return out


def isr_durations(stops) -> list[int]:
    """Cycles of each interrupt bracketed by a stop at 0x0004 and one at its RETFIE: from the
    end of the interrupted instruction to the end of RETFIE, i.e. the last instruction before
    the RETFIE stop (1 cycle) and RETFIE (2). The 2-cycle jump to the vector is inside."""
    out, entry = [], None
    for stop in stops:
        if stop.address == 0x0004:
            entry = stop.cycle
        elif entry is not None:
            out.append(stop.cycle + 1 + 2 - (entry + 1))
            entry = None
    return out


def control_ticks(adcon: list[int], portc: list[int], entries: list[tuple[int, int]],
                  control_tcy: int) -> tuple[list[int], list[int]]:
    """Each control tick's wall cycles (from the last ADCON0 write before its PORTC write to
    that write: the interrupts inside it included) and, for each tick whose whole control
    period the interrupt record covers, the period's busy cycles: the tick's wall cycles plus
    every interrupt that starts after the tick and inside the same control period."""
    ticks, busy = [], []
    j = 0
    for c in portc:
        while j + 1 < len(adcon) and adcon[j + 1] < c:
            j += 1
        if adcon and adcon[j] < c and c - adcon[j] < 10 * control_tcy:
            a = adcon[j]
            ticks.append(c - a)
            if entries and entries[0][0] <= a and a + control_tcy <= entries[-1][0]:
                outside = sum(n for e, n in entries if c < e < a + control_tcy)
                busy.append(c - a + outside)
    return ticks, busy


def own_work(adcon: list[int], portc: list[int], entries: list[tuple[int, int]],
             control_tcy: int) -> list[int]:
    """Each control tick's own cycles: its wall cycles (ADCON0 GO to PORTC write) less those of
    the interrupts that started inside it."""
    out = []
    j = 0
    for c in portc:
        while j + 1 < len(adcon) and adcon[j + 1] < c:
            j += 1
        if adcon and adcon[j] < c and c - adcon[j] < 10 * control_tcy:
            a = adcon[j]
            out.append(c - a - sum(n for e, n in entries if a < e < c))
    return out


def measure_timing(cod: Path, info: MapInfo, fast_tick_tcy: int, control_tcy: int) -> dict:
    """ISR and control-tick cycles in gpsim. Breakpoints on the ISR's first instruction
    (0x0004) and on its RETFIE bracket every interrupt; writes to ADCON0 (GO, the control
    tick's first act) and PORTC (the valves, its last) bracket every control tick."""
    retfie = info.symbols.get("END_OF_INTERRUPT", (None,))[0]
    if retfie is None:
        fail("the map has no END_OF_INTERRUPT symbol: cannot find the ISR's RETFIE")
    ticks = 2000
    start = 20_000 + fast_tick_tcy // 2
    script = GpsimScript(cod).analog("porta0", 2.5)
    for pin, (init, edges) in encoder_waves(ticks, fast_tick_tcy, start, seed=877).items():
        script.wave(pin, init, edges)
    script.log_writes(0x07, 0x1F)
    script.run_to(start)
    script.break_at(0x0004, retfie)
    script.run_stops(2 * ticks)
    try:
        res = script.execute(timeout_s=240)
    except GpsimError as exc:
        fail(f"could not time the image in gpsim: {exc}")
    isr = isr_durations(res.stops)
    if len(isr) < ticks - 1:
        fail(f"gpsim saw {len(isr)} complete interrupts for {ticks} fast ticks: the timer ISR does not run")
    # The common case for comparison: no encoder moves.
    quiet = GpsimScript(cod).run_to(50_000).break_at(0x0004, retfie).run_stops(40)
    try:
        isr_idle = isr_durations(quiet.execute(timeout_s=60).stops)
    except GpsimError as exc:
        fail(f"could not time the image in gpsim: {exc}")
    adcon = [w.cycle for w in res.writes_to(0x1F)]
    portc = [w.cycle for w in res.writes_to(0x07)]
    ticks_measured, busy = control_ticks(adcon, portc, isr_entries(res.stops), control_tcy)
    own = own_work(adcon, portc, isr_entries(res.stops), control_tcy)
    return {
        "control_tick_own_cycles_worst": max(own) if own else None,
        "isr_cycles_worst": max(isr),
        "isr_cycles_mean": round(sum(isr) / len(isr), 1),
        "isr_samples": len(isr),
        "isr_cycles_idle": max(isr_idle) if isr_idle else None,
        "control_tick_cycles_worst": max(ticks_measured) if ticks_measured else None,
        "control_ticks_measured": len(ticks_measured),
        "control_period_busy_cycles_worst": max(busy) if busy else None,
        "control_period_busy_cycles_mean": round(sum(busy) / len(busy), 1) if busy else None,
    }


# ---- the ISR over every input class that changes its path ---------------------------------

# What one encoder does at one fast tick, each a different path through its decoder
# (encoder.c): nothing; one edge forward or back, without and with a carry or borrow into the
# count's high byte; both channels at once (a missed edge, the error counter).
ENCODER_CLASSES = ("still", "fwd", "back", "fwd_carry", "back_borrow", "both")
_CLASS_NEEDS = {"fwd": 0, "back": 1, "fwd_carry": -1, "back_borrow": 0}   # count before it
_QUAD = [0, 1, 3, 2]


def class_waves(start: int, period: int, wrap_phase: int) -> tuple[dict[str, tuple[int, list]], list[tuple[int, tuple]]]:
    """PORTD levels that give every combination of ENCODER_CLASSES over the four encoders at
    a measured fast tick (6^4 = 1296 of them), each measured twice, once on the tenth fast
    tick (which makes a control tick due, a longer path) and once not. Every measured tick
    is preceded by set-up ticks that bring each encoder's count to -1, 0 or 1 as its class
    needs. `wrap_phase`: the index mod 10 of the fast ticks that make a control tick due.
    Returns the waves and (fast tick index, classes) of each measured tick."""
    import itertools
    combos = list(itertools.product(ENCODER_CLASSES, repeat=4))
    phase = [0, 0, 0, 0]        # quadrature phase index per encoder
    count = [0, 0, 0, 0]        # the firmware's count per encoder (stays in -1..1)
    levels: list[int] = []
    measured: list[tuple[int, tuple]] = []

    def level() -> int:
        return sum(_QUAD[phase[i] % 4] << (2 * i) for i in range(4))

    def move(i: int, how: str) -> None:
        step = {"still": 0, "fwd": 1, "back": -1, "fwd_carry": 1, "back_borrow": -1, "both": 2}[how]
        phase[i] += step
        if how != "both":
            count[i] += step

    # combinations spaced 5 ticks apart from a wrap tick on, the list twice with 5 filler
    # ticks between, so each combination meets the divider's wrap once and a plain tick once
    while (len(levels) + 2) % 10 != wrap_phase % 10:
        levels.append(level())
    for rep in range(2):
        if rep:
            levels.extend([level()] * 5)
        for combo in combos:
            for _setup in range(2):
                for i, how in enumerate(combo):
                    need = _CLASS_NEEDS.get(how, count[i])
                    if count[i] < need:
                        move(i, "fwd")
                    elif count[i] > need:
                        move(i, "back")
                levels.append(level())
            for i, how in enumerate(combo):
                move(i, how)
            measured.append((len(levels), combo))
            levels.append(level())
            for i in range(4):          # back to the middle of the range, never two edges
                if count[i] > 0:
                    move(i, "back")
                elif count[i] < 0:
                    move(i, "fwd")
            levels.append(level())
            levels.append(level())
    return pin_waves(levels, start, period), measured


def measure_isr_classes(cod: Path, info: MapInfo, fast_tick_tcy: int) -> dict:
    """Every ISR path (ENCODER_CLASSES on each encoder, with and without the control divider's
    wrap) in gpsim: the worst per count of encoders moving (still excluded)."""
    retfie = info.symbols["END_OF_INTERRUPT"][0]
    start = 20_000 + fast_tick_tcy // 2
    quiet = GpsimScript(cod).run_to(start).break_at(0x0004, retfie).run_stops(40)
    try:
        idle = isr_entries(quiet.execute(timeout_s=60).stops)
    except GpsimError as exc:
        fail(f"could not time the image in gpsim: {exc}")
    longest = max(idle, key=lambda e: e[1])          # the divider's wrap: the longer path
    wrap_phase = ((longest[0] - start) // fast_tick_tcy) % 10
    waves, measured = class_waves(start, fast_tick_tcy, wrap_phase)
    n_ticks = max(k for k, _ in measured) + 3
    script = GpsimScript(cod).analog("porta0", 2.5)
    for pin, (init, edges) in waves.items():
        script.wave(pin, init, edges)
    script.run_to(start)
    script.break_at(0x0004, retfie)
    script.run_stops(2 * n_ticks)
    try:
        res = script.execute(timeout_s=600)
    except GpsimError as exc:
        fail(f"could not time the image in gpsim: {exc}")
    entries = isr_entries(res.stops)
    # fast tick k samples the level set at start + k * period: the first interrupt after it
    by_tick: dict[int, int] = {}
    for e, n in entries:
        k = (e - start) // fast_tick_tcy
        by_tick.setdefault(k, n)
    worst_by_movers = [0] * 5
    worst_combo, worst = None, 0
    seen = 0
    for k, combo in measured:
        n = by_tick.get(k)
        if n is None:
            continue
        seen += 1
        movers = sum(1 for c in combo if c != "still")
        worst_by_movers[movers] = max(worst_by_movers[movers], n)
        if n > worst:
            worst, worst_combo = n, combo
    if seen < len(measured) and not REPORT_OVER_BUDGET:
        fail(f"the ISR class run timed {seen} of {len(measured)} classes: its script no longer "
             "lines up with the fast tick")
    return {"isr_classes_measured": seen, "isr_cycles_worst_classes": worst,
            "isr_cycles_worst_by_encoders_moving": worst_by_movers,
            "isr_worst_classes": list(worst_combo) if worst_combo else None,
            "isr_cycles_worst_any": max(n for _, n in entries)}


# ---- bounds by path analysis, and the control tick's response time ------------------------

REPORT_OVER_BUDGET = False   # --report-over-budget (a test image: its overrun may reset it)
VECTOR_TCY = 2      # the hardware's jump to 0x0004 after the interrupted instruction
# Encoder speeds the response time is given for: one edge per `every` fast ticks on each of
# the four encoders (1 = 10000 counts/s, the decoder's limit; 2 = 5000, its rating with real
# quadrature, docs/firmware.md "Timing"; 15 = the walk's joints).
SPEEDS_EVERY = (1, 2, 3, 4, 6, 8, 15, 1_000_000)
# The fastest of SPEEDS_EVERY whose response-time BOUND the present image meets (the build
# fails when it no longer does; docs/pic.md "Bounds"): one edge per 4 fast ticks on all four
# at once, 2500 counts/s (bound 4882 of 5000). At the decoder's rating, one per 2 (5000
# counts/s), the observed work fits (4686) but the path bound does not (5475): not claimed.
RATED_EDGES_EVERY = 4


def response_time(work: int, isr: int, period: int, limit: int = 100_000) -> int:
    """Worst response time of `work` cycles of the main loop preempted by an interrupt of at
    most `isr` cycles every `period` (the one at its release included): the least fixed point
    of R = work + ceil(R / period) * isr, iterated from R = work; `limit` if it diverges."""
    r = work
    while r < limit:
        nxt = work + -(-r // period) * isr
        if nxt == r:
            return r
        r = nxt
    return limit


def demand(ticks: int, by_movers: list[int], every: int) -> int:
    """Most interrupt cycles `ticks` consecutive fast ticks can take when each of the four
    encoders makes at most one edge per `every` fast ticks (so at most ceil(ticks / every)
    in the window), by_movers[k] the worst interrupt with k encoders moving."""
    events = 4 * -(-ticks // every)
    best = [0] + [-1] * events          # best[e]: most cycles over the ticks so far using e events
    for _ in range(ticks):
        nxt = [-1] * (events + 1)
        for e, v in enumerate(best):
            if v < 0:
                continue
            for k in range(0, 5):
                if e + k <= events:
                    nxt[e + k] = max(nxt[e + k], v + by_movers[k])
        best = nxt
    return max(best)


def response_time_at(work: int, by_movers: list[int], every: int, period: int,
                     limit: int = 100_000) -> int:
    """The least fixed point of R = work + demand(ceil(R / period)) (by_movers in the
    measured bracket, the vector's jump included); `limit` if it diverges."""
    r = work
    while r < limit:
        n = -(-r // period)
        nxt = work + demand(n, by_movers, every)
        if nxt == r:
            return r
        r = nxt
    return limit


def tick_marks(lst_path: Path) -> tuple[int, int]:
    """The control tick's first act (the ADC's GO) and its last (the PORTC write) in
    gplink's listing: binding/pic.py's TimingMarks, the one reader of them."""
    from maxloop.core.errors import UserError
    from maxloop.firmware.pic import TimingMarks
    try:
        marks = TimingMarks.of(lst_path.parent)
    except UserError as err:
        fail(f"{err}: cannot find the control tick")
    return marks.tick_go, marks.tick_portc


def path_bounds(code: dict, info: MapInfo, lst_path: Path, fast_tcy: int, control_tcy: int) -> dict:
    """Upper bounds from the image's code (tools/pic/wcet.py): the ISR; the control tick's own
    work from its release (the interrupt that makes it due) to the overrun check after it;
    its response time under the interrupt at its worst in every fast tick."""
    w = wcet.Wcet(code, wcet.functions_of(info.symbols))
    go, portc = tick_marks(lst_path)
    due = info.symbols["_app_control_due"][0]
    due_calls = tuple(a for a, (op, _) in code.items()
                      if op == "call" and wcet.branch_target(code, a) == due)
    try:
        isr = w.path(0x0004, stops=())
        due_body = w.function(due)
        # release -> GO: the rest of the app_control_due call that missed it, one more pass
        # of the main loop (the UART's byte, the watchdog) and the call that finds it due
        before = due_body + max(w.path(c + 1, stops=(go,), back_edges=1) for c in due_calls)
        tick = w.path(go, stops=(portc,))
        # PORTC -> the overrun check: to the next app_control_due call, and that call
        after = w.path(portc, stops=due_calls) + 2 + due_body
    except wcet.WcetError as exc:
        fail(f"cannot bound the image's timing: {exc}")
    work = before + tick + after
    # in the measured bracket (isr_durations): the vector's jump, and one cycle more when the
    # interrupted instruction took two (the bracket starts at that instruction's first)
    interference = isr + VECTOR_TCY + 1
    return {
        "isr_cycles_bound": interference,
        "isr_path_cycles_bound": isr,
        "control_tick_cycles_bound": tick,
        "control_work_cycles_bound": work,
        "control_work_parts_cycles": {"release_to_go": before, "go_to_portc": tick,
                                      "portc_to_overrun_check": after},
        "control_response_cycles_bound": response_time(work, interference, fast_tcy),
    }


# ---- report -------------------------------------------------------------------------------

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", type=Path, required=True, help="build/pic16f877")
    ap.add_argument("--no-timing", action="store_true", help="skip the gpsim measurements")
    ap.add_argument("--report-over-budget", action="store_true",
                    help="a test image built to overrun: print the budgets' failures, exit 0")
    args = ap.parse_args()
    global REPORT_OVER_BUDGET
    REPORT_OVER_BUDGET = args.report_over_budget
    out = args.build
    hex_path, map_path, cod = out / "maxloop.hex", out / "maxloop.map", out / "maxloop.cod"
    for p in (hex_path, map_path, cod):
        if not p.is_file():
            fail(f"{p} is missing: the link did not produce it")

    mem = hex_words(hex_path)
    words = sum(1 for a in mem if a < PROGRAM_WORDS)
    info = parse_map(map_path)
    ram, idata = ram_used(info)
    if idata:
        fail(f"initialised data {idata}: the board's startup (startup.c) does not copy it; "
             "set the value in the module's *_reset function instead")
    ee = BLOCK_BYTES
    fast_hz = header_int(ROOT / "firmware/src/fwconfig.h", "FAST_TICK_HZ")
    control_hz = header_int(ROOT / "firmware/src/fwconfig.h", "CONTROL_TICK_HZ")
    fast_tcy, control_tcy = TCY_HZ // fast_hz, TCY_HZ // control_hz

    code = disassemble(hex_path)
    graph = call_graph(code, info)
    depth_isr = graph.depth(0x0004)
    shared = (graph.reachable(0x0000) & graph.reachable(0x0004))
    if shared:
        fail("functions reachable from both main and the ISR (their static locals would be "
             f"corrupted): {sorted(graph.names.get(e, hex(e)) for e in shared)}")
    # Interrupts are enabled by timer_init (INTCON = GIE | PEIE), which main calls once after
    # its set-up: calls main makes before it run with interrupts off and need no ISR room.
    by_name = {n: e for e, n in graph.names.items()}
    main_entry = by_name.get("_main")
    ti = info.symbols.get("_timer_init", (None,))[0]
    if main_entry is None or ti is None:
        fail("cannot find _main and _timer_init in the image's symbols")
    sites = sorted(graph.sites.get(main_entry, []))
    if ti in graph.names:   # a function of its own: interrupts go on at the call to it
        on_at = next((a for a, callee in sites if callee == ti), None)
    else:                   # SDCC inlined it (a static function called once): its address
        on_at = ti
    if on_at is None:
        fail("main does not call timer_init: cannot tell when interrupts are enabled")
    before = [c for a, c in sites if a < on_at]
    after = [c for a, c in sites if a >= on_at]
    depth_init = max((1 + graph.depth(c) for c in before), default=0)
    depth_main = max((1 + graph.depth(c) for c in after), default=0)
    stack = max(depth_init, depth_main + 1 + depth_isr)

    def chain_of(callees: list[int]) -> list[str]:
        best = max(callees, key=lambda c: graph.depth(c), default=None)
        return ["_main"] + (graph.chain(best) if best is not None else [])

    report = {
        "program_words": words, "program_words_max": PROGRAM_WORDS,
        "ram_bytes": ram, "ram_bytes_max": RAM_BYTES,
        "eeprom_bytes": ee, "eeprom_bytes_max": EEPROM_BYTES,
        "stack_levels": stack, "stack_levels_max": STACK_LEVELS,
        "stack_init_depth": depth_init, "stack_main_depth": depth_main,
        "stack_isr_depth": depth_isr,
        "stack_init_chain": chain_of(before), "stack_main_chain": chain_of(after),
        "stack_isr_chain": graph.chain(0x0004),
        "fast_tick_hz": fast_hz, "fast_tick_cycles": fast_tcy,
        "control_tick_cycles": control_tcy,
    }
    report.update(path_bounds(code, info, out / "maxloop.lst", fast_tcy, control_tcy))
    if not args.no_timing:
        report.update(measure_timing(cod, info, fast_tcy, control_tcy))
        report.update(measure_walking(cod, info, fast_tcy, control_tcy))
        report.update(measure_isr_classes(cod, info, fast_tcy))
        by_movers = report["isr_cycles_worst_by_encoders_moving"]
        observed = max(report["control_tick_own_cycles_worst"] or 0,
                       report["walking_control_tick_own_cycles_worst"] or 0)
        parts = report["control_work_parts_cycles"]
        work_obs = observed + parts["release_to_go"] + parts["portc_to_overrun_check"]
        report["control_work_cycles_observed"] = work_obs
        report["control_response_cycles"] = {
            str(every): {"bound": response_time_at(report["control_work_cycles_bound"], by_movers,
                                                   every, fast_tcy),
                         "observed_work": response_time_at(work_obs, by_movers, every, fast_tcy)}
            for every in SPEEDS_EVERY}
        report["rated_edges_every_fast_ticks"] = RATED_EDGES_EVERY
    (out / "resources.json").write_text(json.dumps(report, indent=2) + "\n")

    rows = [
        ("program memory", f"{words} words", f"{PROGRAM_WORDS}", words <= PROGRAM_WORDS),
        ("RAM", f"{ram} bytes", f"{RAM_BYTES}", ram <= RAM_BYTES),
        ("EEPROM", f"{ee} bytes", f"{EEPROM_BYTES}", ee <= EEPROM_BYTES),
        ("call stack", f"{stack} levels (main loop {depth_main} + interrupt 1 + ISR {depth_isr}; "
                       f"set-up {depth_init})",
         f"{STACK_LEVELS}", stack <= STACK_LEVELS),
    ]
    if "isr_cycles_worst" in report:
        isr = report["isr_cycles_worst"]
        rows.append(("ISR observed, random mix", f"{isr} cycles ({100 * isr / fast_tcy:.0f} % of the tick; "
                                       f"{report['isr_cycles_idle']} with no encoder moving)",
                     f"{fast_tcy}", isr < fast_tcy))
        ct = report["control_tick_cycles_worst"]
        if ct is None:
            fail("gpsim saw no control tick: the main loop does not run")
        rows.append(("control tick worst case", f"{ct} cycles wall clock (its interrupts included)",
                     f"{control_tcy}", ct < control_tcy))
        bz = report["control_period_busy_cycles_worst"]
        if bz is None:
            fail("gpsim saw no whole control period under encoder load")
        rows.append(("busy per control period", f"{bz} cycles worst, {report['control_period_busy_cycles_mean']:.0f} mean "
                     f"(tick + every ISR; main loop keeps {control_tcy - bz} for the UART)",
                     f"{control_tcy}", bz < control_tcy))
    if "control_response_cycles" in report:
        ib, io = report["isr_cycles_bound"], report["isr_cycles_worst_classes"]
        rows.append(("ISR bound (path analysis)",
                     f"{ib} cycles; observed {io} over all {report['isr_classes_measured']} input classes",
                     f"{fast_tcy}", ib <= fast_tcy and io <= ib))
        if io > ib:
            print(f"maxloop: the ISR took {io} cycles, over its path bound {ib}: "
                  "tools/pic/wcet.py undercounts", file=sys.stderr)
        resp = report["control_response_cycles"]
        rated = resp[str(RATED_EDGES_EVERY)]
        full = resp["1"]
        rows.append(("control tick response",
                     f"bound {rated['bound']} cycles (observed {rated['observed_work']}) at one edge per "
                     f"{RATED_EDGES_EVERY} fast ticks on all four (work: path bound "
                     f"{report['control_work_cycles_bound']}, observed {report['control_work_cycles_observed']}; "
                     f"at one edge per tick bound {full['bound']}, observed {full['observed_work']})",
                     f"{control_tcy}", rated["bound"] <= control_tcy and rated["observed_work"] <= rated["bound"]))
    if "walking_control_tick_cycles_worst" in report:
        wt = report["walking_control_tick_cycles_worst"]
        wb = report["walking_control_period_busy_cycles_worst"]
        if wt is None or wb is None:
            fail("gpsim saw no whole control period in the walking run")
        used = (f"tick {wt}, busy {wb} cycles worst "
                f"({report['walking_strikes']} heel strikes on frame ticks)")
        rows.append(("  walking, strike on frame", used, f"{control_tcy}",
                     wt < control_tcy and wb < control_tcy))
    print_report(hex_path, out, rows, report)
    over = [r[0] for r in rows if not r[3]]
    if over and args.report_over_budget:
        print("maxloop: over budget (a test image, --report-over-budget): " + ", ".join(over))
    elif over:
        fail("the PIC image exceeds its budget: " + ", ".join(over))


REPORT_WIDTH = 80      # the report reads in an 80-column terminal (docs/pic.md)


def print_report(hex_path, out: Path, rows: list, report: dict) -> None:
    """The resource report, every line within REPORT_WIDTH: a budget per line (name, verdict,
    budget), what was used on the lines below it, the call chains wrapped at their `>`."""
    import textwrap

    def wrapped(text: str, indent: str, first: str = "") -> None:
        print(textwrap.fill(text, REPORT_WIDTH, initial_indent=first or indent,
                            subsequent_indent=indent, break_long_words=False, break_on_hyphens=False))

    print(f"PIC16F877 image {hex_path}")
    print(f"  details: {out / 'resources.json'}")
    for name, used, budget, ok in rows:
        verdict = "ok" if ok else "OVER BUDGET"
        print(f"  {name.strip() + ':':<40} budget {budget:<8} {verdict}")
        wrapped(used, "      ")
    wrapped(f"deepest chains: {' > '.join(report['stack_main_chain'])}, interrupted by "
            f"{' > '.join(report['stack_isr_chain'])}", "      ", "  ")
    wrapped(f"set-up (interrupts off): {' > '.join(report['stack_init_chain'])}", "      ", "  ")


if __name__ == "__main__":
    main()
