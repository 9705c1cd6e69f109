#!/usr/bin/env bash
# Build the skingim MeshLab plugin in MeshLab's two flavours:
#   plugins/build/libfilter_skingim_double.so   MeshLab 2025.07d and pymeshlab (double scalar),
#                                               linked against pymeshlab's libmeshlab-common.so
#   plugins/build/libfilter_skingim_float.so    the stock MeshLab 2025.07 (float scalar), linked
#                                               against the libmeshlab-common.so of a float MeshLab
#                                               build (build_meshlab_gui.sh float --common, cached)
#
#   plugins/build.sh [PYTHON] [double|float|both]   # default: .venv/bin/python, both
#
# Prints the built plugin files, one a line. PYTHON is the interpreter whose pymeshlab the double
# flavour is built against. Needs: cmake, ninja-build, g++, qtbase5-dev libqt5opengl5-dev
# libeigen3-dev libglew-dev libgl-dev libglu1-mesa-dev; fetches the MeshLab source into
# ~/.cache/skingim (SKINGIM_CACHE) on first use. The first float build compiles MeshLab's
# libmeshlab-common (minutes on 2 cores); later builds take seconds.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(dirname "$HERE")"
PY="${1:-$ROOT/.venv/bin/python}"
WHICH="${2:-both}"
OUT="${SKINGIM_PLUGIN_BUILD:-$HERE/build}"
case "$WHICH" in
  both) FLAVOURS=(double float) ;;
  double | float) FLAVOURS=("$WHICH") ;;
  *) echo "build.sh: flavour must be double, float or both, not '$WHICH'" >&2; exit 2 ;;
esac
for tool in cmake g++; do
  command -v "$tool" >/dev/null 2>&1 || { echo "build.sh: '$tool' is missing (make setup installs it)" >&2; exit 2; }
done

SRC="$("$HERE/fetch_meshlab_source.sh" | tail -n1)"
# the environment of PYTHON: the plugin's default SKINGIM_VENV in MeshLab
VENV="$(cd "$(dirname "$PY")/.." && pwd)"; [ -f "$VENV/pyvenv.cfg" ] || VENV=""
GEN=(); command -v ninja >/dev/null 2>&1 && GEN=(-G Ninja)
for flavour in "${FLAVOURS[@]}"; do
  if [ "$flavour" = double ]; then
    COMMON="$("$PY" -c 'import importlib.util as u, os; print(os.path.join(list(u.find_spec("pymeshlab").submodule_search_locations)[0], "lib", "libmeshlab-common.so"))')"
  else
    COMMON="$("$HERE/build_meshlab_gui.sh" float --common | tail -n1)/libmeshlab-common.so"
  fi
  cmake -S "$HERE" -B "$OUT/$flavour" "${GEN[@]}" -DCMAKE_BUILD_TYPE=Release \
    -DMESHLAB_SOURCE_DIR="$SRC" -DMESHLAB_COMMON_LIB="$COMMON" -DMESHLAB_SCALAR="$flavour" -DSKINGIM_DEFAULT_VENV="$VENV" \
    -DCMAKE_LIBRARY_OUTPUT_DIRECTORY="$OUT" >/dev/null
  cmake --build "$OUT/$flavour" --parallel "$(nproc)" >&2
  echo "$OUT/libfilter_skingim_$flavour.so"
done
