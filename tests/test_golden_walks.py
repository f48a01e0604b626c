"""The stored golden walks: every kind of walk (the seven kinds of tests/test_loop_native.py,
the gas and dissipation accounts, each fault kind) walked by the engine, and `make sim`'s
telemetry.bin and truth trace, give the fingerprints
recorded in tests/golden/walk_hashes.txt (`tools/walk_hashes.py`: the SHA-256 of every truth
column and of the UART stream; the faults' report). They were recorded before the engine took
over the walks (issue 22) and have stayed the same bits since; `make sim`'s truth trace is
fingerprinted by its columns since it became a directory of column files (its truth.npz's
bytes were the same up to then).

The fingerprints are of IEEE doubles from this machine's libm and compiler: a change that
moves them is a change of behaviour (or of the platform), to be looked at, never re-recorded
to make this pass. Rewrite the file only for a change meant to alter the walks, and say so.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "tests" / "golden" / "walk_hashes.txt"


def test_every_kind_of_walk_gives_its_stored_fingerprints():
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "walk_hashes.py"), "--sim"], cwd=REPO,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    walked = proc.stdout.splitlines()
    stored = GOLDEN.read_text().splitlines()
    assert [line.split()[0:2] for line in walked] == [line.split()[0:2] for line in stored]
    for got, want in zip(walked, stored):
        assert got == want
    walks = [line.split() for line in walked if not line.startswith("make sim")]
    assert all(w[2 if w[0] == "fault" else 1] == "native" for w in walks) and len(walks) == 27
