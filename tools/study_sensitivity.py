"""The study's sensitivities, measured on the model: one sweep per parameter, one table.

SPEC "Sensitivity the study reports": the fore-aft CoM position and the foot radius and
offset matter; extra body mass or a higher body CoM barely do; a stronger or faster hip action
makes the robot walk faster. Each row here sweeps one of those parameters around the default
(`maxloop sweep`, sim/studies/sweep.py: 30 s walks of the real firmware with the plant) and prints
the speed and step frequency it gives, as a Markdown table (docs/plant.md, "Why the default
is slow", has the table of the default file and what it says).

Run: .venv/bin/python tools/study_sensitivity.py [--params FILE] [--seconds S]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from core.config import DEFAULT_PARAMS_PATH, read_toml  # noqa: E402
from core.errors import UserError  # noqa: E402
from sim.studies.sweep import parse_axis, run_sweep  # noqa: E402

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


def _cell(row: dict, key: str) -> str:
    if row["fell"] or row[key] is None:
        return f"fell ({row['fall_kind']})"
    return f"{row[key]:.3f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH)
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args()
    try:
        doc = read_toml(args.params)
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
