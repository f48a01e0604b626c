"""`make bench`: how fast the closed loop runs, beside bare pymunk stepping the same bodies.

Figures in simulated seconds per wall-clock second, measured in one run on one core, from the
same initial state:

- closed loop: `Cosim.run` (plant with its force elements, sensors, firmware, valves, truth
  recording and the online step tracker) at the configured physics step, in the engine
  (sim/native/, sim/loop/native.py: every walk); with gas accounting (as `make sim`); with
  faults (BENCH_FAULTS, sim/native/faults.c) and with the dissipation account
  (`--dissipation`, sim/native/dissipation.c); target for those two: 150x real time;
- plant only: `Robot.step` (the engine's plant step, one Python call a step) with muscles,
  chains and pneumatics, no sensors or firmware;
- bare pymunk: the robot's pymunk space (same bodies, joints, feet, floor) stepped with no
  firmware, sensors or force elements (without its chains and muscles the robot collapses
  onto the floor, so this is pymunk with the same bodies, not with the same motion);
- pymunk inside the walk: the time Chipmunk's own step (`cpSpaceStep`, the post-solve of the
  feet's contact impulses included) takes in a walking native closed loop, timed in C around
  each call, i.e. pymunk with the same bodies *and* the same motion;
- the closed loop on the PIC image in gpsim (`--target pic`, docs/pic.md; in the engine, the
  shim's functions behind its firmware pointers), each run in a process of its own (shown as
  not built without `make firmware pil`), gpsim's own run alone (timed inside the shim: the
  ceiling), and what its coupling costs per 1 ms step: the shim's work outside gpsim's run,
  against the whole step (wall clock). Targets: at least 12x real time, coupling at most 5 %
  of the step.

- cost against walk length: `maxloop sim`'s own path (gas accounting, the truth streamed to
  the run directory, the run written) for walks of 30 s to a canister's worth, each in a
  fresh process: CPU speed of the loop, peak resident memory, the time to write the run.

The ratio bare / closed loop says how much the loop costs on top of pymunk itself, the ratio
closed loop / pymunk inside the walk what the loop adds to pymunk's own work. Times are the
CPU time of the benchmarking thread ("on one core": other processes on a shared machine do not
count), each figure the best of `--repeat` runs taken in turn; the closed loop's wall-clock
figure is printed beside it.
"""
from __future__ import annotations

import argparse
import time

from rich.console import Console
from rich.table import Table

from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.faults import parse_fault
from maxloop.sim.plant.floor import Floor
from maxloop.sim.loop.launch import initial_state
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.plant.params import load_params
from maxloop.sim.plant.robot import Robot

REAL_TIME_TARGET = 20.0   # closed loop at least 20x faster than real time
RATIO_TARGET = 3.0        # and within 3x of bare pymunk
# The lean-loop targets (docs/architecture.md, "The hot loop"): at least 90x real time, and at
# most 1.5x pymunk's own step inside the walk (the engine's).
LEAN_REAL_TIME_TARGET = 90.0
LEAN_RATIO_TARGET = 1.5
PIC_TARGET = 12.0         # the PIC image in gpsim at least 12x real time, in the engine (issue 22)
# every walk in the engine (issue 22): a fault walk and a --dissipation walk at least 150x
ENGINE_WALK_TARGET = 150.0
# the bench's fault walk: a biased gyro and a corrupting link from 2 s on (it keeps walking)
BENCH_FAULTS = ("gyro-bias:rad_s=0.2,at=2", "uart-corrupt:p=0.001,at=2")
COUPLING_TARGET = 0.05    # and the coupling under 5 % of its step


def bench_pic(sim_s: float) -> dict | None:
    """bench_pic_coupling's figures of one walk on the PIC image, in a process of its own
    (gpsim holds one processor per process); None if the image or the shim is not built."""
    import json
    import subprocess
    import sys
    from maxloop.firmware.pic import PIC_BUILD_DIR, PIL_LIBRARY_PATH
    if not (PIC_BUILD_DIR / "maxloop.cod").is_file() or not PIL_LIBRARY_PATH.is_file():
        return None
    proc = subprocess.run([sys.executable, "-m", "maxloop.sim.bench", "--pic-once", "--sim-s", str(sim_s)],
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def bench_pic_coupling(sim_s: float) -> dict:
    """One closed-loop walk on the PIC image (in the engine: the shim's functions behind its
    firmware pointers): its speed, gpsim's own run alone (the ceiling), and what the coupling
    costs per 1 ms step (the shim's work outside gpsim's run) against the whole step."""
    from maxloop.firmware.pic import PicFirmware
    params, loop = load_params(), load_loop_config()
    fw = PicFirmware()
    cosim = Cosim(params, loop, seed=0, firmware=fw)
    fw.clock(True)
    result = cosim.run(max_time_s=sim_s)
    calls, in_call_s, in_run_s = fw.clock_read()
    fw.clock(False)
    step_s = result.wall_s / calls
    coupling_s = (in_call_s - in_run_s) / calls
    return {"x_cpu": result.speed_x_real_time_cpu, "x_wall": result.speed_x_real_time,
            "gpsim_x": calls * params.physics.step_s / in_run_s,
            "steps": len(result.gait.steps), "step_us": step_s * 1e6,
            "gpsim_us": in_run_s / calls * 1e6, "coupling_us": coupling_s * 1e6,
            "coupling_fraction": coupling_s / step_s}


def bench_closed_loop(sim_s: float, seed: int = 0, gas: bool = False,
                      target: str = "host", faults: tuple[str, ...] = (),
                      dissipation: bool = False) -> tuple[float, float, int]:
    """(simulated s per CPU s, simulated s per wall s, steps walked) of the full loop, on the
    host library or (target "pic") on the PIC image in gpsim; with the gas account, `faults`
    (sim/loop/faults.py specs) or the dissipation account (`maxloop sim --dissipation`)."""
    params, loop = load_params(), load_loop_config()
    observers: list = []
    if gas:
        from maxloop.sim.plant.energy import GasObserver
        observers.append(GasObserver(None))
    if dissipation:
        from maxloop.sim.studies.dissipation import DissipationObserver
        observers.append(DissipationObserver())
    firmware = None
    if target == "pic":
        from maxloop.firmware.pic import PicFirmware
        firmware = PicFirmware()
    cosim = Cosim(params, loop, seed=seed, observers=observers, firmware=firmware,
                  faults=tuple(parse_fault(f) for f in faults))
    result = cosim.run(max_time_s=sim_s)
    return result.speed_x_real_time_cpu, result.speed_x_real_time, len(result.gait.steps)


def bench_pymunk_in_loop(sim_s: float) -> tuple[float, float]:
    """(simulated s per second of pymunk's step alone inside a walking closed loop, the walk's
    time over that step's in the same walk): Chipmunk's `cpSpaceStep` timed in C around each
    call by the monotonic clock, against the walk's wall clock."""
    params, loop = load_params(), load_loop_config()
    cosim = Cosim(params, loop, seed=0)
    cosim.native_loop().time_space_step = True
    result = cosim.run(max_time_s=sim_s)
    inside_s, whole_s = cosim.native_loop().space_step_s, result.wall_s
    return result.sim_s / inside_s, whole_s / inside_s


def bench_plant(sim_s: float, bare: bool) -> float:
    params = load_params()
    dt = params.physics.step_s
    robot = Robot(params, Floor.level(), initial_state(params, "push"),
                  muscles_on=not bare, chain_on=not bare)
    n = int(round(sim_s / dt))
    if bare:
        step = robot.space.step
        t0 = time.thread_time()
        for _ in range(n):
            step(dt)
    else:
        step = robot.step
        t0 = time.thread_time()
        for _ in range(n):
            step(dt)
    return n * dt / (time.thread_time() - t0)


# walk lengths for the cost-against-length table: 30 s, 5 min, and a full canister (~34 min)
LENGTHS_S = (30.0, 300.0, 2100.0)
MEMORY_TARGET_MB = 200.0
WRITE_TARGET_S = 1.0        # the run's last write at any length (issue: the trace streams)

_LENGTH_PROBE = """
import json, resource, sys, tempfile, time
from pathlib import Path
from maxloop.sim.loop.cosim import Cosim
from maxloop.sim.loop.config import load_loop_config
from maxloop.sim.loop.report import build_summary, write_run
from maxloop.sim.plant.energy import GasObserver
from maxloop.sim.plant.params import load_params
def peak_mb():
    # this process's own peak (VmHWM): getrusage's ru_maxrss keeps the forking parent's
    # peak across the exec, so it would show the benchmark's size instead
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
params, loop = load_params(), load_loop_config()
with tempfile.TemporaryDirectory() as out:
    cosim = Cosim(params, loop, observers=[GasObserver(None)], truth_dir=Path(out))
    result = cosim.run(max_time_s=float(sys.argv[1]))
    t0 = time.perf_counter()
    write_run(Path(out), result, build_summary(result), params, plots=False)
    write_s = time.perf_counter() - t0
print(json.dumps({"x_cpu": result.speed_x_real_time_cpu, "sim_s": result.sim_s, "write_s": write_s,
                  "rss_mb": peak_mb(),
                  "fell": result.gait.fell}))
"""


def bench_length(sim_s: float) -> dict:
    """One walk of `sim_s` in a fresh process: its loop speed, peak memory, time to write."""
    import json
    import subprocess
    import sys
    from maxloop.core.paths import checkout
    out = subprocess.run([sys.executable, "-c", _LENGTH_PROBE, str(sim_s)], cwd=checkout(),
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def length_table(lengths: tuple[float, ...]) -> Table:
    table = Table(title="cost against walk length (maxloop sim's path: gas accounting, truth "
                        "streamed to disk, run written; one fresh process each)")
    for col in ("walk", "x real time (CPU)", "peak memory",
                f"writing the run (target <= {WRITE_TARGET_S:g} s)", "walked to the end"):
        table.add_column(col, justify="right")
    for sim_s in lengths:
        r = bench_length(sim_s)
        mem = f"{r['rss_mb']:.0f} MB"
        table.add_row(f"{sim_s:g} s", f"{r['x_cpu']:.1f}",
                      mem if r["rss_mb"] <= MEMORY_TARGET_MB else f"[red]{mem}[/red]",
                      f"{r['write_s']:.2f} s" if r["write_s"] <= WRITE_TARGET_S
                      else f"[red]{r['write_s']:.2f} s[/red]", "no (fell)" if r["fell"] else "yes")
    return table


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=20.0, help="simulated seconds per figure")
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure; the best counts")
    ap.add_argument("--lengths", default=",".join(f"{x:g}" for x in LENGTHS_S),
                    help="walk lengths in s for the cost-against-length table ('' to skip)")
    ap.add_argument("--pic-once", action="store_true",
                    help="one closed-loop walk on the PIC image, its figures as JSON (the PIC in "
                         "gpsim walks once per process)")
    args = ap.parse_args(argv)
    if args.pic_once:
        import json
        print(json.dumps(bench_pic_coupling(args.sim_s)))
        return 0
    console = Console()
    pic_x = pic_wall_x = None
    pic_best: dict = {}
    loop_x = loop_wall_x = gas_x = plant_x = bare_x = inloop_x = 0.0
    fault_x = dissipation_x = 0.0
    ratio_in_walk = float("inf")
    steps = 0
    with console.status("benchmarking (one core)...") as status:
        for rep in range(args.repeat):
            status.update(f"benchmarking (one core), run {rep + 1} of {args.repeat}...")
            x, x_wall, steps = bench_closed_loop(args.sim_s)
            loop_x, loop_wall_x = max(loop_x, x), max(loop_wall_x, x_wall)
            gas_x = max(gas_x, bench_closed_loop(args.sim_s, gas=True)[0])
            fault_x = max(fault_x, bench_closed_loop(args.sim_s, faults=BENCH_FAULTS)[0])
            dissipation_x = max(dissipation_x, bench_closed_loop(args.sim_s, dissipation=True)[0])
            plant_x = max(plant_x, bench_plant(args.sim_s, bare=False))
            bare_x = max(bare_x, bench_plant(args.sim_s, bare=True))
            x, walk_ratio = bench_pymunk_in_loop(args.sim_s)
            inloop_x, ratio_in_walk = max(inloop_x, x), min(ratio_in_walk, walk_ratio)
            pic = bench_pic(args.sim_s)
            if pic is not None:
                if pic_x is None or pic["x_cpu"] > pic_x:
                    pic_best = pic
                pic_x, pic_wall_x = max(pic_x or 0.0, pic["x_cpu"]), max(pic_wall_x or 0.0, pic["x_wall"])
    dt_ms = load_params().physics.step_s * 1e3
    table = Table(title=f"maxloop bench: {args.sim_s:g} s simulated at {dt_ms:g} ms steps, "
                        f"CPU time of one core, best of {args.repeat}")
    table.add_column("what")
    table.add_column("x real time", justify="right")
    table.add_column("us per step", justify="right")
    table.add_column("target", justify="right")
    for name, x, target in (
            ("closed loop (firmware + sensors + plant + truth), the engine", loop_x,
             f">= {REAL_TIME_TARGET:g}; lean >= {LEAN_REAL_TIME_TARGET:g}"),
            ("  the same + gas accounting (as make sim)", gas_x, ""),
            ("  the same with faults (" + ", ".join(BENCH_FAULTS) + ")", fault_x,
             f">= {ENGINE_WALK_TARGET:g}"),
            ("  the same with the dissipation account (--dissipation)", dissipation_x,
             f">= {ENGINE_WALK_TARGET:g}"),
            ("plant only (Robot.step: the engine's plant step)", plant_x, ""),
            ("bare pymunk, same bodies", bare_x, ""),
            ("pymunk's own step inside the walk (cpSpaceStep)", inloop_x, ""),
            ("closed loop on the PIC image in gpsim (--target pic), in the engine", pic_x, f">= {PIC_TARGET:g}"),
            ("  gpsim's own run alone (the ceiling; wall clock)", pic_best.get("gpsim_x") if pic_x else None, "")):
        if x is None:
            table.add_row(name, "not built", "", "make firmware pil")
            continue
        table.add_row(name, f"{x:.1f}", f"{dt_ms * 1e3 / x:.1f}", target)
    ratio = bare_x / loop_x
    table.add_row("ratio bare / closed loop", f"{ratio:.2f}", "", f"<= {RATIO_TARGET:g}")
    table.add_row("ratio closed loop / pymunk's step, in one walk", f"{ratio_in_walk:.2f}", "",
                  f"lean <= {LEAN_RATIO_TARGET:g}")
    table.add_row("  the same, across the walks above", f"{inloop_x / loop_x:.2f}", "", "")
    console.print(table)
    console.print(f"closed loop by the wall clock: {loop_wall_x:.1f}x real time "
                  f"(machine load counts here); {steps} steps walked")
    lengths = tuple(float(x) for x in args.lengths.split(",") if x.strip())
    if lengths:
        with console.status("walking each length in a fresh process..."):
            console.print(length_table(lengths))
        console.print(f"memory target: at most {MEMORY_TARGET_MB:g} MB at any length")
    if pic_wall_x is not None:
        ok_c = pic_best["coupling_fraction"] <= COUPLING_TARGET
        console.print(f"closed loop on the PIC image by the wall clock: {pic_wall_x:.1f}x real time; "
                      f"per 1 ms step {pic_best['step_us']:.0f} us, gpsim's run {pic_best['gpsim_us']:.0f} us, "
                      f"the coupling (the shim outside gpsim) {pic_best['coupling_us']:.1f} us = "
                      + ("[green]" if ok_c else "[red]")
                      + f"{100 * pic_best['coupling_fraction']:.1f} % of the step (target <= "
                      f"{100 * COUPLING_TARGET:g} %)" + ("[/green]" if ok_c else "[/red]"))
    lean = loop_x >= LEAN_REAL_TIME_TARGET and ratio_in_walk <= LEAN_RATIO_TARGET
    console.print(("[green]lean-loop targets met[/green]" if lean else
                   f"[red]lean-loop targets missed[/red]: {loop_x:.0f}x real time (>= {LEAN_REAL_TIME_TARGET:g}), "
                   f"{ratio_in_walk:.2f}x pymunk's step inside the walk (<= {LEAN_RATIO_TARGET:g}); "
                   "docs/architecture.md, \"The hot loop\""))
    ok_rt, ok_ratio = loop_x >= REAL_TIME_TARGET, ratio <= RATIO_TARGET
    console.print(("[green]" if ok_rt else "[red]") + f"real-time target {'met' if ok_rt else 'missed'}"
                  + ("[/green]" if ok_rt else "[/red]") + ", "
                  + ("[green]" if ok_ratio else "[red]") + f"ratio target {'met' if ok_ratio else 'missed'}"
                  + ("[/green]" if ok_ratio else "[/red]"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
