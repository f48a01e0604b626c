#!/usr/bin/env bash
# Headless Chromium for the report page's test (Debian's chromium-headless-shell).
# Installs it with apt-get as root; otherwise prints the command and stops (exit 1).
set -euo pipefail
BIN=chromium-headless-shell
command -v "$BIN" >/dev/null 2>&1 && exit 0
if [ "$(id -u)" != 0 ]; then
  echo "maxloop: the tests need $BIN (headless Chromium) to check report.html." >&2
  echo "  fix: sudo apt-get install -y $BIN" >&2
  exit 1
fi
LOG=${MAXLOOP_CACHE:-$HOME/.cache/maxloop}/logs/browser.log
mkdir -p "$(dirname "$LOG")"
echo "maxloop: installing $BIN (log: $LOG)" >&2
{ apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$BIN"; } >>"$LOG" 2>&1 || {
  echo "maxloop: apt-get could not install $BIN (see $LOG)" >&2; exit 1; }
