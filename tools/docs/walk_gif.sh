#!/usr/bin/env bash
# Makes docs/img/walk.gif, the README's animation: 20 s of the default walker, its last 4 s.
# Run from the repository root after make venv lib: tools/docs/walk_gif.sh
set -euo pipefail
OUT=$(mktemp -d)
.venv/bin/maxloop sim --seconds 20 --no-plots --out "$OUT/run" >/dev/null
.venv/bin/python - "$OUT/run" <<'PY'
import sys
from pathlib import Path
from maxloop.host.animate import write_walk_gif
from maxloop.sim.plant.params import load_params
run = Path(sys.argv[1])
write_walk_gif(Path("docs/img/walk.gif"), run / "truth.npz", load_params(run / "params.toml"), seconds=4.0, fps=12)
PY
rm -rf "$OUT"
