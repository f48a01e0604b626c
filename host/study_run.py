"""What the resumable study commands (basin, survival) share around their walks: the run
directory named by the settings' digest, so the same command finds its walks again, and the
lines they print about the executor, a resume and an interruption (docs/basin.md)."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Mapping

RUNS_DIR = Path("runs")
STORE_NAME = "walks.jsonl"       # sim.studies.executor.ResultStore's file in the run directory


def resumable_dir(out: Path | None, study: str, settings: Mapping[str, Any]) -> Path:
    """`out`, or runs/<study>-<first 10 hex digits of the settings' sha256>."""
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]
    return out or RUNS_DIR / f"{study}-{digest}"


def executor_line(ex: Any, resumed: int, out_dir: Path) -> str:
    """Where the walks run (and the Dask dashboard), and how many a resume found done."""
    return (ex.kind + (f"; Dask dashboard: {ex.dashboard_link}" if ex.dashboard_link else "")
            + (f"; resuming: {resumed} walks already in {out_dir / STORE_NAME}" if resumed else ""))


def interrupted_line(kept: int, out_dir: Path) -> str:
    return (f"[yellow]interrupted[/yellow]: {kept} walks kept in {out_dir / STORE_NAME}; "
            "run the same command again to resume")
