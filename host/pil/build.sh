#!/usr/bin/env bash
# Build the processor-in-the-loop shim, build/pil/libmaxloop_pil.so, from host/pil/pil_shim.cc.
# Called by `make pil` (and so by `make test`). On a fresh machine the toolchain set-up
# (tools/pic/setup_toolchain.sh) installs gpsim, its headers and libgpsim (gpsim-dev) and glib's
# headers first. The shim uses gpsim's internal classes, which are no stable API: it is written
# against gpsim 0.31 and refuses to build against another version.
set -euo pipefail
cd "$(dirname "$0")/../.."

OUT=build/pil
PINNED=0.31

die() {
  echo "maxloop: $1" >&2
  [ $# -gt 1 ] && echo "         $2" >&2
  exit 1
}

tools/pic/setup_toolchain.sh >/dev/null || exit 1

VERSION=$(dpkg-query -W -f='${Version}' gpsim-dev 2>/dev/null || true)
[ -n "$VERSION" ] && [ -d /usr/include/gpsim ] || \
  die "gpsim's headers (the gpsim-dev package) are not installed" \
      "run as root: apt-get install -y gpsim-dev libglib2.0-dev   (make pil does it when run as root)"
case $VERSION in
  $PINNED.*) ;;
  *) die "gpsim-dev $VERSION is installed; the shim (host/pil/pil_shim.cc) is written against gpsim $PINNED's internal classes" \
         "install gpsim and gpsim-dev $PINNED (Debian 12), or port host/pil/pil_shim.cc and change PINNED in host/pil/build.sh" ;;
esac
GLIB_CFLAGS=$(pkg-config --cflags glib-2.0 2>/dev/null) || \
  die "glib's headers (libglib2.0-dev) are not installed" "run as root: apt-get install -y libglib2.0-dev pkg-config"
GLIB_LIBS=$(pkg-config --libs glib-2.0)

mkdir -p "$OUT"
# -Wno-unused-parameter: gpsim's own headers trip it.
if ! g++ -std=c++17 -O2 -fPIC -shared -Wall -Wextra -Werror -Wno-unused-parameter \
      -I/usr/include/gpsim $GLIB_CFLAGS -DPIL_GPSIM_VERSION="\"$VERSION\"" \
      -o "$OUT/libmaxloop_pil.so.tmp" host/pil/pil_shim.cc -lgpsim $GLIB_LIBS 2>"$OUT/build.log"; then
  cat "$OUT/build.log" >&2
  die "the processor-in-the-loop shim did not compile (messages above)"
fi
mv "$OUT/libmaxloop_pil.so.tmp" "$OUT/libmaxloop_pil.so"
echo "maxloop: built $OUT/libmaxloop_pil.so against gpsim $VERSION" >&2
