"""The plant's ground truth of a simulation run, for replay's overlay and comparison.

Filled in once the run directory's truth trace format (docs/sim.md) is fixed; until then no
directory is recognised as a simulation run.
"""
from __future__ import annotations

from pathlib import Path


def load_truth(directory: Path):  # noqa: ANN201 - typed when the trace format lands
    return None
