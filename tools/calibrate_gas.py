"""Calibrate the one free figure of the gas model, the dead volume, to 208 mg of CO2 per step.

Run: .venv/bin/python tools/calibrate_gas.py [--time S] [--write]

Walks the default robot once in the closed loop (firmware + plant, sim.loop.cosim) and meters the
same walk twice, with dead volumes of 0 and 10 cm3 per muscle valve. While the regulators
hold, the gas account does not act on the plant, and the gas per step is affine in the dead
volume (the dead volume is filled from the relief to the muscle pressure with each fill),
so the two readings give the dead volume for the reference figure exactly. `--write` puts
the result into `dead_volume_cm3` of sim/config/max.toml. Nothing else is fitted: exergy,
muscle work, cost of transport and canister life are predictions (docs/gas.md).
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from maxloop.sim.loop.cosim import Cosim  # noqa: E402
from maxloop.sim.plant.energy import GasObserver  # noqa: E402
from maxloop.sim.plant.gas import gas_params_of  # noqa: E402
from maxloop.sim.loop.config import load_loop_config  # noqa: E402
from maxloop.sim.loop.spread import SOURCES  # noqa: E402
from maxloop.sim.plant.params import DEFAULT_PARAMS_PATH, load_params  # noqa: E402

PROBE_CM3 = (0.0, 10.0)


def calibrate(time_s: float) -> tuple[float, dict]:
    params, loop = load_params(), load_loop_config().without_spread(SOURCES)   # the limit cycle's gas
    base = gas_params_of(params)
    target_mg = float(params.raw["energy"]["co2_per_step_mg"])
    # one account a walk (the engine keeps one): the same deterministic walk once per probe
    observers = [GasObserver(gas_params=base.with_dead_volume_cm3(v)) for v in PROBE_CM3]
    results = [Cosim(params, loop, observers=[o]).run(max_time_s=time_s) for o in observers]
    result = results[0]
    if result.gait.fell or len(result.gait.steady) < 4:
        raise SystemExit(f"the default walk did not give steady steps (fell={result.gait.fell}, "
                         f"steady steps={len(result.gait.steady)}): calibrate on a walking robot")
    per_step = [o.report(r.gait).co2_per_step_mg for o, r in zip(observers, results)]
    slope = (per_step[1] - per_step[0]) / (PROBE_CM3[1] - PROBE_CM3[0])
    dead_cm3 = PROBE_CM3[0] + (target_mg - per_step[0]) / slope
    info = {"target_mg": target_mg, "mg_per_step_at": dict(zip(PROBE_CM3, per_step)),
            "mg_per_cm3": slope, "steady_steps": len(result.gait.steady),
            "step_frequency_hz": result.gait.summary()["step_frequency_hz"]}
    return dead_cm3, info


def write_dead_volume(dead_cm3: float, path: Path = DEFAULT_PARAMS_PATH) -> None:
    text = path.read_text(encoding="utf-8")
    new, n = re.subn(r"(?m)^dead_volume_cm3 = [0-9.eE+-]+", f"dead_volume_cm3 = {dead_cm3:.2f}",
                     text)
    if n != 1:
        raise SystemExit(f"{path}: expected one `dead_volume_cm3 = ` line in [gas], found {n}")
    path.write_text(new, encoding="utf-8")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", type=float, default=40.0, help="simulated seconds (default 40)")
    ap.add_argument("--write", action="store_true", help="write the result into max.toml")
    args = ap.parse_args()
    dead_cm3, info = calibrate(args.time)
    print(f"gas per step: {info['mg_per_step_at']} mg at dead volumes {PROBE_CM3} cm3 "
          f"({info['mg_per_cm3']:.2f} mg per cm3, {info['steady_steps']} steady steps at "
          f"{info['step_frequency_hz']:.3f} Hz)")
    print(f"dead volume for {info['target_mg']:.0f} mg/step: {dead_cm3:.2f} cm3")
    if dead_cm3 < 0:
        print("negative: the muscles alone draw more than the reference; the muscle size in "
              "[gas] is too large for this gait", file=sys.stderr)
        return 1
    if args.write:
        write_dead_volume(dead_cm3)
        print(f"wrote dead_volume_cm3 = {dead_cm3:.2f} into {DEFAULT_PARAMS_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
