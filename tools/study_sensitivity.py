"""The study's sensitivities, measured on the model: one sweep per parameter, one table.

SPEC "Sensitivity the study reports": the fore-aft CoM position and the foot radius and
offset matter; extra body mass or a higher body CoM barely do; a stronger or faster hip action
makes the robot walk faster. Each row here sweeps one of those parameters around the default
(`maxloop sweep`, sim/studies/sweep.py: 30 s walks of the real firmware with the plant) and prints
the speed and step frequency it gives, as a Markdown table (docs/plant.md, "Why the default
is slow", has the table of the default file and what it says).

`--robustness` prints the second table of docs/plant.md ("The upper body and the foot"): per
value, the level gait (speed, step frequency, step length, largest body pitch, least
clearance) and how many walks survive floors over floor seeds and gait phases: random floors
of +-1.5 and +-2 mm (heights every 0.1 m) on `--floor-seeds` seeds, and a 2 mm step up met at
five phases across one step (its edge at 3.00..3.28 m). A walk survives when it neither falls
nor stops in its `--seconds` (the floor starts at 3 m, about 7 s in: 30 s walks are about 26
steps on it). Values are the file's own plus the study's changes (+1 kg of body mass, the
body CoM 4 cm lower and higher, the fore-aft CoM 1 and 2 mm either way, the foot offset 2.5 mm
either way) and foot radii 0.20..0.30 m; `--only NAME` keeps the rows of one parameter.

The walks have the robot's spread of the parameter file (docs/sim.md, "The robot's spread")
unless `--no-spread`; the tables of docs/plant.md were measured before it existed
(`--no-spread` repeats them).

Run: .venv/bin/python tools/study_sensitivity.py [--params FILE] [--seconds S] [--no-spread]
     .venv/bin/python tools/study_sensitivity.py --robustness [--only NAME] [--floor-seeds N] [--jobs N]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml  # noqa: E402
from maxloop.core.errors import UserError  # noqa: E402
from maxloop.sim.loop.spread import without_spread  # noqa: E402
from maxloop.sim.studies.sweep import Axis, parse_axis, run_sweep  # noqa: E402

# (what the study says, sweep setting)
CLAIMS = (
    ("fore-aft body CoM matters", "body.com_forward_m=-0.002,-0.001,0,0.001,0.002"),
    ("foot offset matters", "foot.forward_offset_m=0.005,0.0075,0.01,0.0125,0.015"),
    ("foot radius matters", "foot.radius_m=0.2,0.225,0.25,0.275,0.3"),
    ("extra body mass barely matters", "body.mass_kg=8,8.8,9.6"),
    ("a higher body CoM barely matters", "body.com_above_hip_m=0.18,0.2,0.22"),
    ("a stronger hip action walks faster", "pneumatics.stage2_mpa=0.5,0.55,0.6,0.65,0.7"),
    ("a faster hip action walks faster", "muscle_fit.fill_time_constant_s=0.2,0.1625,0.12,0.08"),
    ("(a stiffer hip spring)", "muscle_fit.stiffness_per_mpa_n_m=7000,7876,9000,10000"),
)

# (parameter, changes added to the file's value, or None: absolute values) for --robustness
ROBUSTNESS = (
    ("body.mass_kg", (0.0, 1.0), None),
    ("body.com_above_hip_m", (-0.04, 0.0, 0.04), None),
    ("body.com_forward_m", (-0.002, -0.001, 0.0, 0.001, 0.002), None),
    ("foot.forward_offset_m", (-0.0025, 0.0, 0.0025), None),
    ("foot.radius_m", None, (0.2, 0.225, 0.25, 0.275, 0.3)),
)
RANDOM_FLOORS_M = (0.0015, 0.002)
STEP_UP_M = 0.002
STEP_PHASES = "floor.start_m=3:3.28:5"      # the edge moved across one step length (0.35 m)


def _cell(row: dict, key: str) -> str:
    if row["fell"] or row[key] is None:
        return f"fell ({row['fall_kind']})"
    return f"{row[key]:.3f}"


def file_value(doc: dict, name: str) -> float:
    section, key = name.split(".")
    return float(doc[section][key])


def survived(row: dict) -> bool:
    return not row["fell"] and row["stopped_time_s"] is None


def robustness_table(doc: dict, source: str, names: list[str], seconds: float,
                     floor_seeds: int, jobs: int | None) -> None:
    """Print the --robustness table: one row per value, the level gait and survival counts."""
    print("| parameter | value | speed m/s | step Hz | step m | largest pitch rad | least clearance mm"
          f" | random +-1.5 mm ({floor_seeds} floors) | random +-2 mm ({floor_seeds} floors)"
          " | 2 mm step up (5 phases) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    seeds = parse_axis(f"floor.seed=0:{floor_seeds - 1}:{floor_seeds}")
    for name, changes, absolute in ROBUSTNESS:
        if names and name not in names:
            continue
        base = file_value(doc, name)
        values = absolute or tuple(round(base + c, 9) for c in changes)
        axis = Axis(name, values)

        def sweep(*axes: Axis) -> tuple[dict, ...]:
            return run_sweep(doc, source, list(axes), seconds=seconds, jobs=jobs).rows

        level = sweep(axis)
        rough = [sweep(axis, parse_axis(f"floor.random_m={a}"), seeds) for a in RANDOM_FLOORS_M]
        step = sweep(axis, parse_axis(f"floor.step_m={STEP_UP_M}"), parse_axis(STEP_PHASES))
        for v, row in zip(values, level):
            def count(rows: tuple[dict, ...], name: str = name, v: float = v) -> str:
                mine = [r for r in rows if r[name] == v]
                return f"{sum(survived(r) for r in mine)}/{len(mine)}"
            mark = " (file)" if v == base else ""
            if not survived(row):
                gait = f"fell at {row['fall_time_s']:.1f} s | - | - | - | -" if row["fell"] else \
                    f"stopped at {row['stopped_time_s']:.1f} s | - | - | - | -"
            else:
                gait = (f"{row['speed_m_s']:.3f} | {row['step_frequency_hz']:.3f} | "
                        f"{row['step_length_m']:.3f} | {row['body_pitch_max_rad']:.3f} | "
                        f"{row['min_clearance_m'] * 1e3:.1f}")
            print(f"| `{name}` | {v:g}{mark} | {gait} | {count(rough[0])} | {count(rough[1])} | "
                  f"{count(step)} |", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--robustness", action="store_true",
                    help="the upper-body and foot table: level gait and survival on floors")
    ap.add_argument("--only", action="append", default=[], metavar="NAME",
                    help=f"with --robustness: only this parameter ({', '.join(r[0] for r in ROBUSTNESS)})")
    ap.add_argument("--floor-seeds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--no-spread", action="store_true", help="walk without the robot's spread")
    args = ap.parse_args()
    try:
        doc = read_toml(args.params)
        if args.no_spread:
            doc = without_spread(doc)
        if args.robustness:
            unknown = [n for n in args.only if n not in [r[0] for r in ROBUSTNESS]]
            if unknown:
                raise UserError(f"--only {unknown[0]}: not a row of the table",
                                f"choose from {', '.join(r[0] for r in ROBUSTNESS)}")
            if args.floor_seeds < 1:
                raise UserError(f"--floor-seeds {args.floor_seeds}: need at least one", "give 1 or more")
            robustness_table(doc, str(args.params), args.only, args.seconds, args.floor_seeds, args.jobs)
            return 0
        print("| study | parameter | values | speed m/s | step frequency Hz |")
        print("|---|---|---|---|---|")
        for claim, setting in CLAIMS:
            axis = parse_axis(setting)
            result = run_sweep(doc, str(args.params), [axis], seconds=args.seconds)
            values = " / ".join(f"{v:g}" for v in axis.values)
            speeds = " / ".join(_cell(r, "speed_m_s") for r in result.rows)
            freqs = " / ".join(_cell(r, "step_frequency_hz") for r in result.rows)
            print(f"| {claim} | `{axis.name}` | {values} | {speeds} | {freqs} |", flush=True)
    except UserError as err:
        print(f"study_sensitivity: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
