"""Small helpers for the files of a run directory written after `write_run`."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

from maxloop.host.output import to_json
from maxloop.sim.loop.trace import write_atomic


def add_to_json(path: Path, sections: Mapping[str, Any]) -> Path:
    """Add top-level keys to a JSON object file (run.json, sweep.json, ...), keeping the rest."""
    doc = json.loads(path.read_text()) if path.is_file() else {}
    doc.update(sections)
    write_atomic(path, to_json(doc))        # never half a file, whatever stops the write
    return path
