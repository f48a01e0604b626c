"""Worst-case execution time of the linked PIC16F877 image, by path analysis of its code.

The image is disassembled (gpdasm) and every path through it followed with the mid-range
core's instruction timing (data sheet, "Instruction set summary"): one cycle per instruction,
two for CALL, GOTO, RETURN, RETLW, RETFIE and for a skip (BTFSC, BTFSS, DECFSZ, INCFSZ) that
skips. A CALL costs its two cycles plus the callee's own worst case (computed once per
callee); a GOTO into another function runs on there. The longest path is an upper bound of
every run of that code whatever its data, provided

- no path writes PCL (a computed jump: its targets are data) -- such a path fails the
  analysis, naming the address -- but for SDCC's `switch` jump table (MOVWF PCL after a
  range check, then one GOTO per case), each of whose GOTOs is a way on;
- every loop is bounded: a back edge of the depth-first search of a function's code may be
  taken at most LOOP_BOUNDS[function] times per call, and a loop in a function without a
  bound fails the analysis. A way that could go on only over a back edge already taken as
  often as its bound allows ends no path, so it is not counted (it would be one pass more
  than the bound). The one loop the tick paths meet is encoder_count's torn-read
  retry (docs/firmware.md "The entry points"): it retries only when an interrupt moved the
  high byte between its reads; an attempt is a few dozen cycles and interrupts start 500
  cycles apart, so one call retries at most once. The other is gyro_take_mean_x16's
  doubling of k from the sample count (at least 1) up to 16: at most four passes.

Standard library only; used by tools/pic/resources.py (`make firmware`).
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass, field

PCL, STATUS, PCLATH = 0x02, 0x03, 0x0A
_SKIPS = {"btfsc", "btfss", "decfsz", "incfsz"}
_TWO = {"call", "goto", "return", "retlw", "retfie"}
_ENDS = {"return", "retlw", "retfie"}
# instructions with an f,d operand pair: they write the register when d = 1
_FD = {"addwf", "andwf", "comf", "decf", "decfsz", "incf", "incfsz", "iorwf", "movf", "rlf",
       "rrf", "subwf", "swapf", "xorwf"}

# Back edges a call of the function may take, with why (the module text above).
LOOP_BOUNDS = {"_encoder_count": 1, "_gyro_take_mean_x16": 4,
               "_test_burn": 160}   # board.c's test image only: its 160 passes


class WcetError(Exception):
    """The code cannot be bounded (a computed jump, an unbounded loop, a hole)."""


_DASM = re.compile(r"^([0-9a-f]+):\s+[0-9a-f]{4}\s+(\w+)\s*(.*)$")


def disassemble(hex_path, program_words: int = 8192) -> dict[int, tuple[str, str]]:
    out = subprocess.run(["gpdasm", "-p16f877", str(hex_path)], capture_output=True, text=True)
    if out.returncode != 0:
        raise WcetError(f"gpdasm could not disassemble {hex_path}: {out.stderr.strip()}")
    code = {}
    for line in out.stdout.splitlines():
        m = _DASM.match(line.strip())
        if m and int(m.group(1), 16) < program_words:
            code[int(m.group(1), 16)] = (m.group(2).lower(), m.group(3).strip())
    return code


def branch_target(code: dict[int, tuple[str, str]], addr: int) -> int:
    """A CALL's or GOTO's target: 11 address bits, the page from PCLATH<4:3> as set by the
    bcf/bsf PCLATH (SDCC's PAGESEL) right before it, else the current page (SDCC restores the
    page after each CALL to another one)."""
    op, args = code[addr]
    page = addr & 0x1800
    settled: set[int] = set()
    for back in (1, 2, 3):
        prev = code.get(addr - back)
        if prev is None or prev[0] not in ("bcf", "bsf"):
            break
        reg, bit = [int(x, 16) for x in prev[1].split(",")]
        if reg == PCLATH and bit in (3, 4) and bit not in settled:
            settled.add(bit)
            mask = 1 << (bit + 8)
            page = (page | mask) if prev[0] == "bsf" else (page & ~mask)
    return page | (int(args.split(",")[0], 16) & 0x07FF)


def writes_pcl(op: str, args: str) -> bool:
    parts = [p.strip() for p in args.split(",")] if args else []
    if not parts or op in ("movlw", "addlw", "andlw", "iorlw", "sublw", "xorlw", "retlw",
                           "call", "goto"):
        return False
    reg = int(parts[0], 16) & 0x7F
    if reg != PCL:
        return False
    if op in ("movwf", "clrf", "bcf", "bsf"):
        return True
    return op in _FD and len(parts) > 1 and int(parts[1], 16) == 1


@dataclass
class Wcet:
    code: dict[int, tuple[str, str]]
    names: dict[int, str]                 # program address -> function name (entries)
    _fn: dict[int, int] = field(default_factory=dict)

    def name_of(self, addr: int) -> str:
        best = max((a for a in self.names if a <= addr), default=None)
        return self.names[best] if best is not None else f"0x{addr:04x}"

    def _succ(self, a: int) -> list[tuple[int, int]]:
        """(successor address, cycles of this instruction on that way); [] ends the frame."""
        if a not in self.code:
            raise WcetError(f"a path runs into 0x{a:04x}, which holds no code")
        op, args = self.code[a]
        if writes_pcl(op, args):
            table = self._jump_table(a)
            if table:
                return [(t, 2) for t in table]     # a write to PCL takes two cycles
            raise WcetError(f"a computed jump (PCL written) at 0x{a:04x} in {self.name_of(a)}: "
                            "its targets are data")
        if op in _ENDS:
            return []
        if op == "goto":
            return [(branch_target(self.code, a), 2)]
        if op in _SKIPS:
            return [(a + 1, 1), (a + 2, 2)]
        return [(a + 1, 2 if op == "call" else 1)]

    def _jump_table(self, a: int) -> list[int]:
        """SDCC's `switch` jump table: MOVWF PCL right after a range check, followed by one
        GOTO per case. Every GOTO of the run is taken as a possible way (a superset of the
        cases the range check lets through)."""
        if self.code[a][0] != "movwf":
            return []
        out, t = [], a + 1
        while self.code.get(t, ("",))[0] == "goto":
            out.append(t)
            t += 1
        return out

    def function(self, entry: int) -> int:
        """Worst-case cycles of a call's body: from its entry to its RETURN (RETURN included),
        callees included."""
        if entry not in self._fn:
            self._fn[entry] = -1                       # in progress: recursion
            try:
                self._fn[entry] = self.path(entry, stops=())
            except WcetError:
                del self._fn[entry]
                raise
        if self._fn[entry] < 0:
            raise WcetError(f"recursion through {self.name_of(entry)}")
        return self._fn[entry]

    def _cost(self, a: int) -> int:
        """Cycles of instruction a beyond its successor's edge: a CALL's callee."""
        op, _ = self.code[a]
        return self.function(branch_target(self.code, a)) if op == "call" else 0

    def path(self, start: int, stops: tuple[int, ...], back_edges: int | None = None) -> int:
        """Longest cycles from `start` until a RETURN or one of `stops` (its cycles included),
        each back edge of the search counted against the bound of the function that holds it
        (or `back_edges`, when given)."""
        back = self._back_edges(start, stops)
        bound = {}
        for (a, _s) in back:
            name = self.name_of(a)
            if back_edges is not None:
                bound[a] = back_edges
            elif name in LOOP_BOUNDS:
                bound[a] = LOOP_BOUNDS[name]
            else:
                raise WcetError(f"a loop at 0x{a:04x} in {name} with no bound (tools/pic/wcet.py "
                                "LOOP_BOUNDS): its worst case cannot be had")
        memo: dict[tuple[int, int], int] = {}
        sys.setrecursionlimit(max(sys.getrecursionlimit(), 20000))

        def longest(a: int, used: int, first: bool = False) -> int | None:
            """None: no way on from here ends (every one needs a back edge past its bound),
            so no run takes it; such a prefix is not a path (it would count a pass of a loop
            more than its bound allows, e.g. a second main-loop pass before the tick)."""
            key = (a, used)
            if not first and key in memo:
                return memo[key]
            own = self._cost(a)
            if a in stops and not first:
                memo[key] = own + (2 if self.code[a][0] in _TWO else 1)
                return memo[key]
            succ = self._succ(a)
            best = 2 if not succ else None    # RETURN, RETLW, RETFIE: two cycles
            for s, c in succ:
                if (a, s) in back:
                    if used + 1 > bound[a]:
                        continue
                    rest = longest(s, used + 1)
                else:
                    rest = longest(s, used)
                if rest is not None and (best is None or c + rest > best):
                    best = c + rest
            total = None if best is None else own + best
            if not first:
                memo[key] = total
            return total

        total = longest(start, 0, first=True)
        if total is None:
            raise WcetError(f"no path from 0x{start:04x} in {self.name_of(start)} ends within "
                            "its loop bounds")
        return total

    def _back_edges(self, start: int, stops: tuple[int, ...]) -> set[tuple[int, int]]:
        back: set[tuple[int, int]] = set()
        state: dict[int, int] = {}           # 1 on the stack, 2 done
        stack = [(start, iter(self._succ(start)))]
        state[start] = 1
        while stack:
            a, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[a] = 2
                stack.pop()
                continue
            s = nxt[0]
            if s in stops:
                continue
            if state.get(s) == 1:
                back.add((a, s))
            elif s not in state:
                state[s] = 1
                stack.append((s, iter(self._succ(s))))
        return back


def functions_of(symbols: dict[str, tuple[int, str]]) -> dict[int, str]:
    """Program addresses of the map's function symbols (SDCC's section labels left out)."""
    by_addr: dict[int, list[str]] = {}
    for name, (addr, loc) in symbols.items():
        if loc == "program" and not re.match(r"^_?S_|^_\d+_DS_$|^END_OF|^STARTUP|^__sdcc", name):
            by_addr.setdefault(addr, []).append(name)
    return {a: sorted(ns, key=len)[0] for a, ns in by_addr.items()}
