#!/usr/bin/env bash
# Obtain the PIC16F877 toolchain on this machine, once:
#   - gputils (gpasm/gplink) and gpsim from the distribution's packages, with gpsim's headers
#     and library (gpsim-dev, libglib2.0-dev) for the processor-in-the-loop shim (host/pil/);
#   - SDCC with the pic14 port, built from the distribution's sdcc *source* package
#     (the binary package ships without the PIC ports) and cached under
#     ${MAXLOOP_CACHE:-~/.cache/maxloop}/sdcc-<version>/, plus its pic14 runtime libsdcc.lib.
# Idempotent: a second run finds the cache and returns at once.
# Prints the SDCC prefix on stdout as its last line; everything else goes to stderr or the log.
set -euo pipefail

CACHE=${MAXLOOP_CACHE:-$HOME/.cache/maxloop}
LOG_DIR=$CACHE/logs
mkdir -p "$LOG_DIR"
LOG=$LOG_DIR/toolchain.log

die() {
  echo "maxloop: $1" >&2
  [ $# -gt 1 ] && echo "         $2" >&2
  exit 1
}

APT_PKGS=(gputils gpsim gpsim-dev libglib2.0-dev pkg-config build-essential bison flex
          libboost-dev texinfo zlib1g-dev autoconf automake dpkg-dev)

missing_pkgs() {
  local p out=()
  for p in "${APT_PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || out+=("$p")
  done
  echo "${out[@]:-}"
}

# ---- 1. packages ------------------------------------------------------------------------------
MISSING=$(missing_pkgs)
if [ -n "$MISSING" ]; then
  if [ "$(id -u)" != 0 ]; then
    die "the PIC toolchain needs packages that are not installed: $MISSING" \
        "run as root:  apt-get update && apt-get install -y $MISSING   then run 'make firmware' again."
  fi
  echo "maxloop: installing packages: $MISSING (log: $LOG)" >&2
  { apt-get update -q -o DPkg::Lock::Timeout=600 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q -o DPkg::Lock::Timeout=600 $MISSING; } \
      >>"$LOG" 2>&1 || die "apt-get could not install: $MISSING" "see $LOG"
fi

# ---- 2. SDCC with the pic14 port (cached) -----------------------------------------------------
have_sdcc() {  # $1 = prefix
  [ -x "$1/bin/sdcc" ] && [ -f "$1/.maxloop-complete" ] && [ -f "$1/lib/pic14/libsdcc.lib" ]
}

for d in "$CACHE"/sdcc-*/; do
  [ -d "$d" ] || continue
  d=${d%/}
  case $d in *-src) continue ;; esac
  if have_sdcc "$d"; then echo "$d"; exit 0; fi
done

# apt-get source needs deb-src entries; derive them from the machine's own deb entries.
SRC_LIST=/etc/apt/sources.list.d/maxloop-deb-src.sources
if ! grep -rqs '^Types:.*deb-src' /etc/apt/sources.list.d/ && \
   ! grep -qs '^deb-src' /etc/apt/sources.list; then
  [ "$(id -u)" = 0 ] || die "no deb-src entry for apt-get source" \
    "as root, copy each stanza of /etc/apt/sources.list.d/debian.sources with 'Types: deb-src', then 'apt-get update'."
  shopt -s nullglob
  srcs=(/etc/apt/sources.list.d/*.sources)
  shopt -u nullglob
  [ ${#srcs[@]} -gt 0 ] || die "no /etc/apt/sources.list.d/*.sources to derive a deb-src entry from" \
    "add a deb-src line for the sdcc source package to the apt sources, then run 'make firmware' again."
  sed -e 's/^Types:.*/Types: deb-src/' "${srcs[@]}" >"$SRC_LIST"
  echo "maxloop: added deb-src entries ($SRC_LIST), updating package lists" >&2
  apt-get update -q >>"$LOG" 2>&1 || die "apt-get update failed after adding deb-src" "see $LOG"
fi

# One build at a time per cache (two `make firmware` at once would share the tree).
exec 9>"$CACHE/.toolchain.lock"
flock 9

for d in "$CACHE"/sdcc-*/; do   # another process may have finished it while we waited
  d=${d%/}
  case $d in *-src) continue ;; esac
  if have_sdcc "$d"; then echo "$d"; exit 0; fi
done

SRC_ROOT=$CACHE/sdcc-src
JOBS=$(nproc 2>/dev/null || echo 2)

fetch_source() {  # a complete, freshly unpacked source tree in $SRC_ROOT
  rm -rf "$SRC_ROOT"
  mkdir -p "$SRC_ROOT"
  echo "maxloop: fetching the sdcc source package (log: $LOG)" >&2
  (cd "$SRC_ROOT" && apt-get source -q sdcc) >>"$LOG" 2>&1 || return 1
  SRC_DIR=$(find "$SRC_ROOT" -maxdepth 1 -mindepth 1 -type d -name 'sdcc-*' | head -n1)
  [ -n "$SRC_DIR" ] || return 1
  touch "$SRC_ROOT/.unpacked"
}

build_sdcc() {  # configure, build and install SDCC (pic14 only) and its pic14 libsdcc
  VERSION=${SRC_DIR##*/sdcc-}
  PREFIX=$CACHE/sdcc-$VERSION
  echo "maxloop: building SDCC $VERSION with the pic14 port into $PREFIX (a few minutes; log: $LOG)" >&2
  (
    set -e
    cd "$SRC_DIR"
    # Every port except pic14 off, and the parts we do not need.
    DISABLE=$(./configure --help | grep -o -- '--disable-[a-z0-9_]*-port' | grep -v -- '--disable-pic14-port' | sort -u)
    ./configure --prefix="$PREFIX" $DISABLE --disable-ucsim --disable-sdcdb --disable-non-free
    make -j"$JOBS"
    make install
    # The pic14 runtime library (multiply, divide, generic pointers...), built by the
    # tree's own makefiles for the 16F877's core; installed as lib/pic14/libsdcc.lib.
    export PATH=$PREFIX/bin:$PATH
    cd device/lib/pic14
    [ -f Makefile ] || ./configure --prefix="$PREFIX" CC="$PREFIX/bin/sdcc" ARCH=16f877
    make -C libsdcc/regular
    lib=$(find libsdcc/regular -name 'libsdcc.a' -o -name 'libsdcc.lib' | head -n1)
    [ -n "$lib" ]
    mkdir -p "$PREFIX/lib/pic14"
    cp "$lib" "$PREFIX/lib/pic14/libsdcc.lib"
    "$PREFIX/bin/sdcc" -mpic14 -p16f877 --version
  ) >>"$LOG" 2>&1
}

T0=$(date +%s)
SRC_DIR=$(find "$SRC_ROOT" -maxdepth 1 -mindepth 1 -type d -name 'sdcc-*' 2>/dev/null | head -n1 || true)
if [ -z "$SRC_DIR" ] || [ ! -f "$SRC_ROOT/.unpacked" ]; then
  fetch_source || die "apt-get source sdcc failed" "see $LOG"
fi
if ! build_sdcc; then
  # A tree left half-built by an interrupted run can fail where a fresh one works: once more
  # from a clean unpack before giving up.
  echo "maxloop: the SDCC build failed; retrying once from a fresh source tree" >&2
  fetch_source || die "apt-get source sdcc failed" "see $LOG"
  build_sdcc || die "the SDCC build failed (pic14 port)" "see the end of $LOG"
fi
echo "built in $(( $(date +%s) - T0 )) s" >"$PREFIX/.maxloop-complete"
echo "maxloop: SDCC $VERSION ready in $(( $(date +%s) - T0 )) s" >&2
echo "$PREFIX"
