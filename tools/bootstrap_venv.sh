#!/usr/bin/env bash
# Create .venv and install maxloop (editable) with its test tools and the Dask extra
# (`cluster`: --scheduler local|tcp://..., tested by make test).
# The editable install is meson-python's (meson.build): its build lives in .venv/meson and is
# brought up to date whenever a process imports maxloop, so the package's C libraries follow
# the sources. Its build tools (meson-python, meson, ninja) are installed into .venv first:
# an editable install rebuilds with them, so it is made without pip's build isolation.
# Idempotent: re-running only installs what is missing (and reconfigures the build).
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
PIP=(.venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt)
"${PIP[@]}" meson-python meson ninja || {
  echo "maxloop: pip could not install the build tools meson-python, meson, ninja (see above). Check the package index is reachable." >&2; exit 1; }
command -v cc >/dev/null || command -v gcc >/dev/null || {
  echo "maxloop: no C compiler: the package compiles the firmware's host library. On Debian: apt-get install gcc" >&2; exit 1; }
export PATH="$PWD/.venv/bin:$PATH"     # meson-python finds meson and ninja there
"${PIP[@]}" --no-build-isolation -Cbuild-dir=.venv/meson -e '.[dev,mcap,cluster,foxglove]' || {
  echo "maxloop: pip could not build or install maxloop (see above: a compile error is in .venv/meson/meson-logs/)." >&2
  echo "         If it is a package that could not be fetched, check the package index is reachable." >&2; exit 1; }
