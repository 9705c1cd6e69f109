#!/usr/bin/env bash
# Build MeshLab 2025.07 from the same source as the plugin, in one of its two release flavours:
#   float    the stock MeshLab 2025.07 most users download (MeshLab's default scalar)
#   double   MeshLab 2025.07d, the flavour pymeshlab is built with
# with only the plugins the smoke test needs (io_base: OBJ/PLY), no optional external libraries and
# the log written to ~/MeshLab<version> <date>.log. Output: $SKINGIM_CACHE/meshlab-gui-<flavour>/src/distrib
# with `meshlab` (linked against the system Qt 5.15) and `libmeshlab-common.so`.
#
#   plugins/build_meshlab_gui.sh FLAVOUR             # the whole GUI; prints the distrib folder last
#   plugins/build_meshlab_gui.sh FLAVOUR --common    # only libmeshlab-common.so (what the plugin links)
#
# The first full build takes minutes (2 cores: about 10); later calls return at once. Runs the
# compiler under `nice` so that it does not starve an interactive session.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
FLAVOUR="${1:?usage: build_meshlab_gui.sh float|double [--common]}"
WHAT="${2:-}"
case "$FLAVOUR" in
  float) DOUBLE=OFF ;;
  double) DOUBLE=ON ;;
  *) echo "build_meshlab_gui.sh: flavour must be float or double, not '$FLAVOUR'" >&2; exit 2 ;;
esac
for tool in cmake ninja g++; do
  command -v "$tool" >/dev/null 2>&1 || { echo "build_meshlab_gui.sh: '$tool' is missing (make setup installs it)" >&2; exit 2; }
done
CACHE="${SKINGIM_CACHE:-$HOME/.cache/skingim}"
SRC="$("$HERE/fetch_meshlab_source.sh" | tail -n1)"
BUILD="$CACHE/meshlab-gui-$FLAVOUR"
DIST="$BUILD/src/distrib"
TARGET=(); [ "$WHAT" = --common ] && TARGET=(--target meshlab-common)
DONE="$DIST/meshlab"; [ "$WHAT" = --common ] && DONE="$DIST/libmeshlab-common.so"
if [ ! -e "$DONE" ]; then
  if [ ! -f "$BUILD/build.ninja" ]; then
    cmake -S "$SRC" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DMESHLAB_BUILD_WITH_DOUBLE_SCALAR=$DOUBLE \
      -DMESHLAB_ALLOW_OPTIONAL_EXTERNAL_LIBRARIES=OFF -DMESHLAB_ENABLE_DEBUG_LOG_FILE=ON \
      "-DMESHLAB_PLUGINS=meshlabplugins/io_base" \
      -DCMAKE_CXX_COMPILER_LAUNCHER=nice >/dev/null
  fi
  echo "building MeshLab 2025.07 ($FLAVOUR) in $BUILD ..." >&2
  cmake --build "$BUILD" --parallel "$(nproc)" "${TARGET[@]}" >&2
fi
echo "$DIST"
