#!/usr/bin/env bash
# Create .venv and install maxloop (editable) with its test tools and the Dask extra
# (`cluster`: --scheduler local|tcp://..., tested by make test).
# Idempotent: re-running only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; assert sys.version_info >= (3, 11)' 2>/dev/null; then
  echo "maxloop: needs Python 3.11 or newer as '$PY' (set PYTHON=/path/to/python3.11)." >&2
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv || {
    echo "maxloop: could not create .venv. On Debian: apt-get install python3-venv" >&2; exit 1; }
fi
# constraints.txt pins every package to the versions the stored figures were made with, so a
# new release of numpy or pymunk does not move them (regenerate: tools/freeze_constraints.sh).
.venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e '.[dev,mcap,cluster,foxglove]' || {
  echo "maxloop: pip could not install the Python packages (see above). Check the package index is reachable." >&2; exit 1; }
