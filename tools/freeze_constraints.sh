#!/usr/bin/env bash
# Write constraints.txt from the packages installed in .venv now (maxloop itself left out).
# Run after deliberately upgrading a package, then re-check the stored figures (make test).
set -euo pipefail
cd "$(dirname "$0")/.."
{
  echo "# Pins for every Python package 'make test' installs (tools/bootstrap_venv.sh -c constraints.txt)."
  echo "# Regenerate with tools/freeze_constraints.sh; see docs/provenance.md."
  .venv/bin/python -m pip freeze --exclude-editable --disable-pip-version-check | grep -v '^maxloop' | grep -v '^#'
} > constraints.txt
