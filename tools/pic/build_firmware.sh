#!/usr/bin/env bash
# Build the PIC16F877 image from firmware/src + firmware/bsp/pic16f877 and check it against the
# chip's budgets. Called by `make firmware`. Output in build/pic16f877/:
#   maxloop.hex (for a programmer), maxloop.cod (for gpsim), maxloop.map, resources.json.
# Fails (exit 1, one message) when the toolchain cannot be had, a file does not compile, or a
# budget is exceeded.
set -euo pipefail
cd "$(dirname "$0")/../.."

# MAXLOOP_PIC_OUT and MAXLOOP_PIC_DEFINES (e.g. -DML_TEST_OVERRUN_AT_MS=500) build a test image
# elsewhere; `make firmware` sets neither.
OUT=${MAXLOOP_PIC_OUT:-build/pic16f877}
DEFINES=${MAXLOOP_PIC_DEFINES:-}
OBJ=$OUT/obj
LKR=/usr/share/gputils/lkr/16f877_g.lkr

SDCC_PREFIX=$(tools/pic/setup_toolchain.sh | tail -n1) || exit 1
SDCC=$SDCC_PREFIX/bin/sdcc
LIBSDCC=$SDCC_PREFIX/lib/pic14/libsdcc.lib
# The SDCC release the build expects (tools/pic/sdcc.version): another release may place code
# and data differently and change the resource figures, so it is refused, not used.
SDCC_EXPECTED=$(tr -d '[:space:]' < tools/pic/sdcc.version)
SDCC_GOT=$("$SDCC" --version 2>/dev/null | sed -n 's/^SDCC : [^ ]* \([0-9][0-9.]*\).*/\1/p' | head -n1)
if [ "$SDCC_GOT" != "$SDCC_EXPECTED" ]; then
  echo "maxloop: $SDCC is SDCC ${SDCC_GOT:-of unknown version}, the build expects $SDCC_EXPECTED (tools/pic/sdcc.version)" >&2
  echo "  fix: remove ${SDCC_PREFIX} and run 'make firmware' to build $SDCC_EXPECTED, or, having checked the new release, write its version into tools/pic/sdcc.version" >&2
  exit 1
fi
[ -f "$LKR" ] || { echo "maxloop: gputils' linker script $LKR is missing (apt-get install gputils)" >&2; exit 1; }

rm -rf "$OBJ"
mkdir -p "$OBJ"
SOURCES=(firmware/src/*.c firmware/bsp/pic16f877/*.c)
# MAXLOOP_PIC_HARNESS=1: the differential harness image (tools/pic/harness/harness.c in the
# board's place: the application driven call by call through RAM; tests/test_pic_differential.py)
if [ "${MAXLOOP_PIC_HARNESS:-}" = 1 ]; then
  SOURCES=(firmware/src/*.c firmware/bsp/pic16f877/{eeprom,sfr,startup}.c tools/pic/harness/harness.c)
  # the harness runs a fast tick inside an encoder read where the board's interrupt could
  DEFINES="$DEFINES -DENCODER_TEAR_HOOK=hx_tear"
fi
# MAXLOOP_PIC_SRC_OVERRIDE=DIR (test images only): a file of DIR compiles in place of the
# firmware/src file of its name (tests/test_pic_differential.py: a change only SDCC sees)
if [ -n "${MAXLOOP_PIC_SRC_OVERRIDE:-}" ]; then
  for i in "${!SOURCES[@]}"; do
    alt="$MAXLOOP_PIC_SRC_OVERRIDE/$(basename "${SOURCES[$i]}")"
    case ${SOURCES[$i]} in firmware/src/*) [ -f "$alt" ] && SOURCES[$i]=$alt ;; esac
  done
fi
OBJECTS=()
for src in "${SOURCES[@]}"; do
  name=$(basename "$src" .c)
  case $src in firmware/bsp/*) name=bsp_$name ;; tools/*) name=hx_$name ;; esac
  # shellcheck disable=SC2086  # DEFINES is a list of -D options
  # Each module's temporaries in one section (SDCC_PIC14_SPLIT_LOCALS unset, whatever the
  # caller's environment says): SDCC then knows they share a bank and drops the BANKSEL between
  # them; split into a section each, every temporary access paid a 2-cycle BANKSEL (docs/pic.md
  # "Bounds": 1405 words and 596 cycles of the worst tick's work).
  if ! env -u SDCC_PIC14_SPLIT_LOCALS "$SDCC" -mpic14 -p16f877 --std-c99 --no-warn-non-free $DEFINES \
        -Ifirmware/src -Ifirmware/bsp/pic16f877 -Itools/pic/harness -c "$src" -o "$OBJ/$name.o" >"$OBJ/$name.log" 2>&1; then
    cat "$OBJ/$name.log" >&2
    echo "maxloop: SDCC (pic14) could not compile $src (messages above)" >&2
    exit 1
  fi
  # SDCC warnings are errors here too: the same source must stay clean on both compilers.
  if grep -qi 'warning' "$OBJ/$name.log"; then
    cat "$OBJ/$name.log" >&2
    echo "maxloop: SDCC (pic14) warns on $src (messages above); fix it as gcc -Werror would" >&2
    exit 1
  fi
  OBJECTS+=("$OBJ/$name.o")
done

if ! gplink -q -m -c -s "$LKR" -o "$OUT/maxloop.hex" "${OBJECTS[@]}" "$LIBSDCC" >"$OBJ/link.log" 2>&1; then
  cat "$OBJ/link.log" >&2
  echo "maxloop: gplink could not link the PIC image (messages above)" >&2
  exit 1
fi

if [ "${MAXLOOP_PIC_HARNESS:-}" = 1 ]; then
  exit 0      # no board, no budgets: the harness is not an image for the chip
fi
# the resource report imports the maxloop package (host/gpsim.py, the EEPROM layout), which the
# venv has installed (make venv): its python unless MAXLOOP_PYTHON names another
PY=${MAXLOOP_PYTHON:-}
if [ -z "$PY" ]; then
  if [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi
fi
# MAXLOOP_PIC_OVER_BUDGET=report: a test image built to overrun (ML_TEST_OVERRUN_AT_MS) is
# reported over its budget but built; `make firmware` never sets it.
if [ "${MAXLOOP_PIC_OVER_BUDGET:-}" = report ]; then
  "$PY" tools/pic/resources.py --build "$OUT" --report-over-budget
else
  "$PY" tools/pic/resources.py --build "$OUT"
fi
