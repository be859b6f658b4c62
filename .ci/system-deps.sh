#!/bin/sh
# System libraries for offscreen rendering (EGL, or OSMesa as the fallback), from Debian's
# packages. Needed only for `--video`; everything else runs without them. Installs when run as
# root on a Debian-like system (as CI is), otherwise says what to install.
set -e
pkgs="$(grep -v '^#' "$(dirname "$0")/apt-packages.txt" | tr '\n' ' ')"
missing=""
for p in $pkgs; do
  dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
else
  echo "note: offscreen rendering needs:$missing (sudo apt-get install$missing)" >&2
fi
