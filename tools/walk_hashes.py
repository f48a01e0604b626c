"""The walks' fingerprints, to show a change to the loop left behaviour alone (issue 22, item 6).

    .venv/bin/python tools/walk_hashes.py [--sim] [--match TEXT]

prints one line per walk: its name, the loop that walked it ("native": the engine, the one
loop since issue 22; the column stays, as the fingerprints were recorded with it), and the SHA-256 of its truth
columns (every column, in name order: name, dtype and bytes) and of its UART stream. The walks
are the seven kinds tests/test_loop_native.py walks both ways (the spread on and off, a
standing launch, a step target, a fall, a rough floor, observers of the UART and heel strikes),
a gas-metered walk, a walk with each kind of fault (sim/loop/faults.py) and a `--dissipation`
walk. `--sim` also runs `maxloop sim` (the `make sim` walk, into a temporary directory) and
prints the SHA-256 of its telemetry.bin and of its truth trace's columns (as `load_truth`
reads them, whatever the trace's file format). Run it before and after a change and
compare the outputs with `diff`.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.faults import FAULT_KINDS, parse_fault
from maxloop.sim.loop.spread import SOURCES
from maxloop.sim.loop.trace import load_truth
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.floor import Floor
from maxloop.sim.plant.params import load_params
from maxloop.sim.studies.dissipation import DissipationObserver

REPO = Path(__file__).resolve().parents[1]
# one fault of each kind, with the names its keys need, at 1 s of a 4 s walk
FAULT_ARGS = {"foot": "foot=outer", "encoder": "encoder=hip", "valve": "valve=front"}


class _Seen:
    """Observer of UART reads and heel strikes (tests/test_loop_native.py's)."""

    def __init__(self) -> None:
        self.uart: list[tuple[bytes, float]] = []

    def on_uart(self, data: bytes, t_s: float) -> None:
        self.uart.append((data, t_s))

    def on_heel_strike(self, cosim, strike) -> None:
        pass


def walks(params, loop) -> dict[str, tuple[dict, list[tuple[float, int | None]]]]:
    """name -> (Cosim keywords, runs as (max_time_s, max_steps))."""
    no_spread = dataclasses.replace(loop, spread=loop.spread.without(SOURCES))
    kinds = {
        "spread": (dict(seed=0), [(8.0, None)]),
        "no_spread": (dict(seed=1, loop=no_spread), [(8.0, None)]),
        "standing": (dict(seed=2, launch="standing"), [(8.0, None)]),
        "step_target": (dict(seed=3), [(30.0, 5)]),
        "fall": (dict(seed=4, valve_mask=0x0B), [(10.0, None)]),
        "rough_floor": (dict(seed=5, floor=Floor.random(7, amplitude_m=0.0015)), [(8.0, None)]),
        "observer": (dict(seed=6, observers=[_Seen()]), [(8.0, None)]),
        "gas": (dict(seed=9, observers=[GasObserver(None)]), [(6.0, None)]),
        "dissipation": (dict(seed=0, observers=[DissipationObserver()]), [(4.0, None)]),
    }
    for kind, keys in FAULT_KINDS.items():
        text = ",".join(FAULT_ARGS[k] for k in keys if k in FAULT_ARGS)
        spec = parse_fault(f"{kind}:{text + ',' if text else ''}at=1")
        kinds[f"fault {kind}"] = (dict(seed=0, faults=(spec,)), [(4.0, None)])
    return kinds


def digest_truth(truth: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(truth):
        column = np.ascontiguousarray(truth[name])
        h.update(name.encode() + b"\0" + str(column.dtype).encode() + b"\0" + column.tobytes())
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", action="store_true", help="also the `make sim` walk's files")
    ap.add_argument("--match", default="", metavar="TEXT", help="only the walks whose name has TEXT")
    args = ap.parse_args(argv)
    params, loop = load_params(), load_loop_config()
    for name, (kw, runs) in walks(params, loop).items():
        if args.match not in name:
            continue
        kw = dict(kw)
        cosim = Cosim(params, kw.pop("loop", loop), **kw)
        results = [cosim.run(max_time_s=s, max_steps=n) for s, n in runs]
        truth = "+".join(digest_truth(r.truth)[:16] for r in results)
        uart = hashlib.sha256(b"".join(r.uart for r in results)).hexdigest()[:16]
        extra = ""
        for o in cosim.observers:
            if isinstance(o, DissipationObserver):
                extra = " dissipation " + hashlib.sha256(repr(sorted(o.totals.items())).encode()).hexdigest()[:16]
        if cosim.faults is not None:
            extra = " report " + hashlib.sha256(repr(cosim.faults.report()).encode()).hexdigest()[:16]
        print(f"{name:28s} {'/'.join('native' for _ in results):8s} truth {truth} uart {uart}{extra}",
              flush=True)
    if args.sim:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            subprocess.run([str(Path(sys.executable).parent / "maxloop"), "sim", "--out", str(out)],
                           check=True, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            print(f"make sim {'telemetry.bin':19s} {hashlib.sha256((out / 'telemetry.bin').read_bytes()).hexdigest()}")
            # the truth trace's columns as load_truth reads them (whatever its file format)
            print(f"make sim {'truth columns':19s} {digest_truth(dict(load_truth(out)))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
