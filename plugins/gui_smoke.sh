#!/usr/bin/env bash
# GUI smoke test: the skingim workflow from MeshLab's menus, in the stock float MeshLab 2025.07 and in
# the double MeshLab 2025.07d, each with its own plugin file copied into its plugins folder and started
# as plain `meshlab` with only SKINGIM_VENV set (no launcher, no pymeshlab in the process):
#   1. 12 horse_gallop frames opened as layers (binary PLY files on MeshLab's command line)
#   2. Filters > Other > Skingim: Encode Animation from Visible Layers -> horse.sgim
#   3. Filters > Create New Mesh Layer > Skingim: Decode Animation into Layers -> 12 new layers
#   4. Filters > Quality Measure and Computations > Skingim: Reconstruction Error -> Hausdorff errors
#   5. Filters > Remeshing, ... > Skingim: Multi-chart Geometry Image on the current layer
#   6. bad input, in a second MeshLab: a frame with one vertex less among the layers (encode), and a
#      text file named .sgim (decode); each must end in MeshLab's "Filter Failure" box with the one
#      sentence skingim gives, and MeshLab must keep running.
# MeshLab's window title must name the flavour (2025.07 or 2025.07d). Each step checks MeshLab's log
# file: "Applied filter" and the filter's numbers (bpvf, errors), the decoded layers' vertex count
# (the input's), the failures' sentences; never the .sgim file's members or size. Screenshots of
# every dialog and result go to docs/gui_<flavour>_<step>.png (and docs/gui_menu.png) when a flavour
# passes; a failing run keeps its work folder (screenshots, gui_failure.png, logs) and says where.
#
#   plugins/gui_smoke.sh            # both flavours; SKINGIM_SMOKE_FLAVOURS="float" for one,
#                                   # SKINGIM_SMOKE_PARTS="bad" for only the bad-input part
#
# Needs xvfb-run (xvfb), xauth, xdotool, xwininfo (x11-utils), xwd (x11-apps), unshare; as root on
# Debian it installs the missing ones with apt, otherwise it names them and stops, in both cases
# before it builds MeshLab (build_meshlab_gui.sh: about 10 min per flavour once, cached).
# MeshLab runs offline (unshare -n: it otherwise calls home for statistics and updates) under
# xvfb-run with a throw-away, pre-seeded settings folder (no first-run dialog). There is no window
# manager: menus open with a click on their title and are walked with the keyboard, dialog buttons are
# clicked at their place. Menus and dialogs read back black from the root window under Xvfb, so each
# screenshot is the root window with every other mapped window captured alone on top (xwd2png.py).
# SKINGIM_SMOKE_KEEP=1 keeps the work folder.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(dirname "$HERE")"
PY="$ROOT/.venv/bin/python"
DATASETS="${SKINGIM_DATASETS:-$ROOT/../shared/datasets}"
FLAVOURS="${SKINGIM_SMOKE_FLAVOURS:-float double}"
FRAMES=12

# ---- what the test needs, before anything long starts
declare -A PACKAGE=([xvfb-run]=xvfb [xauth]=xauth [xdotool]=xdotool [xwininfo]=x11-utils [xwd]=x11-apps
  [unshare]=util-linux [cmake]=cmake [ninja]=ninja-build [g++]=g++)
missing() { for t in "${!PACKAGE[@]}"; do command -v "$t" >/dev/null 2>&1 || echo "${PACKAGE[$t]}"; done | sort -u; }
MISSING="$(missing | tr '\n' ' ')"
if [ -n "${MISSING// /}" ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "gui-smoke: installing $MISSING" >&2
  apt-get -o DPkg::Lock::Timeout=600 update -qq >&2 || true
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y -qq $MISSING >/dev/null
  MISSING="$(missing | tr '\n' ' ')"
fi
if [ -n "${MISSING// /}" ]; then
  for t in "${!PACKAGE[@]}"; do
    command -v "$t" >/dev/null 2>&1 || echo "gui-smoke: '$t' is missing (Debian package ${PACKAGE[$t]})" >&2
  done
  echo "gui-smoke: install them (make setup does, as root) and run again" >&2
  exit 2
fi
[ -x "$PY" ] || { echo "gui-smoke: $PY is missing: run make setup first" >&2; exit 2; }
[ -f "$DATASETS/horse_gallop/anim.npz" ] ||
  { echo "gui-smoke: $DATASETS/horse_gallop/anim.npz is missing (set SKINGIM_DATASETS)" >&2; exit 2; }
UNSHARE=(unshare -n); [ "$(id -u)" = 0 ] || UNSHARE=(unshare -rn)
"${UNSHARE[@]}" true 2>/dev/null || { echo "gui-smoke: '${UNSHARE[*]}' is not permitted here" >&2; exit 2; }

WORK="$(mktemp -d)"
[ -n "${SKINGIM_SMOKE_KEEP:-}" ] || trap 'rm -rf "$WORK"' EXIT
mkdir -p "$WORK/data"
"$PY" - "$DATASETS/horse_gallop/anim.npz" "$WORK/data" "$FRAMES" > "$WORK/data/sizes" <<'PYEOF'
# the test's inputs: horse_gallop frames as binary PLY, a frame with one vertex less, a non-sgim file
import sys
from pathlib import Path

import numpy as np
from skingim.metrics import ply_frame_header

src, out, k = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
d = np.load(src)
P, F = d["vertices"].astype("<f4"), d["faces"].astype("<i4")


def write(path, V, T):
    face = np.zeros(len(T), dtype=[("n", "u1"), ("v", "<i4", 3)])
    face["n"], face["v"] = 3, T
    path.write_bytes(ply_frame_header(len(V), len(T)) + np.ascontiguousarray(V).tobytes() + face.tobytes())


for f in range(k):
    write(out / f"horse_{f:02d}.ply", P[f], F)
keep = F.max(axis=1) < len(P[0]) - 1
write(out / "horse_short.ply", P[0][:-1], F[keep])
(out / "notes.sgim").write_text("these are notes, not an animation\n")
print(len(P[0]), len(F))
PYEOF
read -r NV NF < "$WORK/data/sizes"

# ---- the session inside Xvfb (one per flavour)
cat > "$WORK/session.sh" <<'SESSION'
#!/usr/bin/env bash
set -euo pipefail
cd "$WORK/data"
L_ENCODE="Skingim: Encode Animation from Visible Layers"
L_DECODE="Skingim: Decode Animation into Layers"
L_ERROR="Skingim: Reconstruction Error between Layer Sequences"
L_GIM="Skingim: Multi-chart Geometry Image"
# position of the submenus in MeshLab 2025.07's Filters menu, counted in Down presses from the top
# (Show current filter script = 1; "Apply filter" above it counts once a filter has been applied)
M_CREATE=4 M_REMESHING=5 M_QUALITY=9 M_OTHER=18

SESSION_HOME="$HOME"  # each MeshLab started here gets its own home (its log file is written there)
log() { cat "$SESSION_HOME"/MeshLab*.log 2>/dev/null || true; }
count() { log | grep -c -F -- "$1" || true; }
ML=""
fail() { echo "gui-smoke ($FLAVOUR): $*" >&2; shot failure; [ -z "$ML" ] || kill "$ML" 2>/dev/null || true; exit 1; }
# wait_for SECONDS COMMAND...: poll COMMAND every half second, for SECONDS of wall time
wait_for() {
  local end=$(( SECONDS + $1 )); shift
  while [ "$SECONDS" -lt "$end" ]; do "$@" && return 0; sleep 0.5; done
  "$@"
}
# mapped top-level windows, bottom-most first: "id x y width height override-redirect"
mapped() {
  xwininfo -root -children | awk '/^ +0x/{print $1}' | tac | while read -r w; do
    xwininfo -id "$w" 2>/dev/null | awk -v id="$w" '
      /Absolute upper-left X/ {x=$NF} /Absolute upper-left Y/ {y=$NF} /Width:/ {w=$NF} /Height:/ {h=$NF}
      /Map State: IsViewable/ {v=1} /Override Redirect State/ {o=$NF}
      END {if (v) print id, x, y, w, h, o}'
  done
}
# visible windows of MeshLab other than the main window (menus, dialogs, message boxes)
popups() { xdotool search --onlyvisible --classname meshlab 2>/dev/null | grep -v -x "$WIN" | wc -l; }
popups_at_least() { [ "$(popups)" -ge "$1" ]; }
# shot NAME: root window plus every other mapped window, composed later by xwd2png.py
shot() {
  xwd -root -silent > "$WORK/$FLAVOUR/$1.xwd"
  : > "$WORK/$FLAVOUR/$1.args"
  local k=0
  while read -r id x y _ _ _; do
    [ "$(( id ))" = "$(( WIN ))" ] && continue
    k=$((k + 1))
    xwd -id "$id" -silent > "$WORK/$FLAVOUR/$1_$k.xwd" 2>/dev/null || continue
    echo "$WORK/$FLAVOUR/$1_$k.xwd $x $y" >> "$WORK/$FLAVOUR/$1.args"
  done < <(mapped)
}
window() { xdotool search --onlyvisible --name "$1" 2>/dev/null | head -n1; }
has_window() { [ -n "$(window "$1")" ]; }
APPLIED=0  # 1 once a filter succeeded in this MeshLab (the Filters menu then starts with "Apply filter")

start_meshlab() {
  SESSION_HOME="$HOME/$1"
  mkdir -p "$SESSION_HOME"
  shift
  # plain MeshLab: only the Python environment is named
  HOME="$SESSION_HOME" SKINGIM_VENV="$VENV" "$DIST/meshlab" "$@" >> "$WORK/$FLAVOUR/meshlab.out" 2>&1 &
  ML=$!
  APPLIED=0
  WIN=0
  main_window() { WIN="$(window '^MeshLab [0-9]')"; [ -n "$WIN" ]; }
  wait_for 120 main_window || { cat "$WORK/$FLAVOUR/meshlab.out" >&2; fail "MeshLab's window did not appear"; }
  # the flavour really running: its title is "MeshLab 2025.07" (float) or "MeshLab 2025.07d" (double)
  local title; title="$(xdotool getwindowname "$WIN")"
  case "$title" in "MeshLab $VERSION" | "MeshLab $VERSION "*) ;; *) fail "MeshLab's window is '$title', not MeshLab $VERSION";; esac
  # MeshLab opens the files of its command line one by one, each ending in "All files opened"
  NFILES=$#
  wait_for 300 eval '[ "$(count "All files opened")" -ge "$NFILES" ]' || fail "the $NFILES layers were not loaded"
  xdotool windowsize "$WIN" 1280 1000 windowmove "$WIN" 0 0
  sleep 3
}
stop_meshlab() { kill "$ML" 2>/dev/null || true; wait "$ML" 2>/dev/null || true; ML=""; }

# open_filter DOWNS LABEL [MENUSHOT]: Filters > the submenu DOWNS entries down > its first entry
open_filter() {
  local downs=$(( $1 + APPLIED )) label="$2" base
  base="$(popups)"
  for _ in 1 2 3; do
    xdotool mousemove "${SKINGIM_SMOKE_FILTERS_X:-120}" 10 click 1
    wait_for 10 popups_at_least $(( base + 1 )) && break
    xdotool key Escape
  done
  popups_at_least $(( base + 1 )) || fail "the Filters menu did not open"
  # on a loaded machine the popup takes key events only once it is drawn: settle, then type slowly
  sleep 1
  xdotool key --delay 300 $(printf 'Down %.0s' $(seq "$downs"))
  xdotool key --delay 400 Right
  wait_for 20 popups_at_least $(( base + 2 )) || fail "the submenu for '$label' did not open"
  sleep 1
  [ -z "${3:-}" ] || shot "$3"
  xdotool key Return
  wait_for 30 has_window "^$label\$" || fail "the menu entry did not open the '$label' dialog"
  sleep 2
}
# set_field ROW TEXT: replace the text of the dialog's ROW-th text box (0 = first), found in its image
set_field() {
  local dlg fx fy; dlg="$(window "$CURRENT")"
  eval "$(xdotool getwindowgeometry --shell "$dlg")"
  xwd -id "$dlg" -silent > "$WORK/$FLAVOUR/field.xwd"
  read -r fx fy < <("$PY" "$HERE/xwd2png.py" --field "$1" "$WORK/$FLAVOUR/field.xwd") ||
    fail "no text box $1 in the '$CURRENT' dialog"
  xdotool mousemove $(( X + fx )) $(( Y + fy )) click --repeat 3 1
  sleep 0.5
  xdotool key ctrl+a
  xdotool type --delay 20 "$2"
  xdotool key Tab
  sleep 0.5
}
# apply LABEL SHOT TIMEOUT: click Apply and wait for MeshLab's verdict (applied / failed)
apply() {
  local label="$1" before_ok before_fail dlg
  before_ok="$(count "Applied filter: $label")"
  before_fail="$(count "$label failed")"
  dlg="$(window "^$label\$")"
  eval "$(xdotool getwindowgeometry --shell "$dlg")"
  xdotool mousemove $(( X + WIDTH * 3 / 4 )) $(( Y + HEIGHT - 22 )) click 1
  # MeshLab logs a failure only once its "Filter Failure" box is closed
  finished() { [ "$(count "Applied filter: $label")" -gt "$before_ok" ] || has_window "^Filter Failure\$"; }
  if [ -n "${4:-}" ]; then sleep "${SKINGIM_SMOKE_PROGRESS_AT:-4}"; shot "$4"; fi
  wait_for "$3" finished || fail "no result for '$label' after $3 s"
  # "Apply filter" at the top of the Filters menu is enabled once a filter has succeeded
  [ "$(count "Applied filter: $label")" -le "$before_ok" ] || APPLIED=1
  sleep 2
  shot "$2"
}
close_dialog() { local d; d="$(window "^$1\$")"; [ -z "$d" ] || xdotool windowclose "$d" 2>/dev/null || true; sleep 1; }
expect_applied() { [ "$(count "Applied filter: $1")" -ge 1 ] || fail "'$1' failed: $(log | grep -F "$1 failed" | tail -n1)"; }
# expect_failure LABEL SENTENCE SHOT: the Filter Failure box is up, the log has the sentence
expect_failure() {
  wait_for 30 has_window "^Filter Failure\$" || fail "no 'Filter Failure' box for '$1'"
  shot "$3"
  xdotool key Return
  if ! wait_for 5 eval '! has_window "^Filter Failure\$"'; then  # no focus: click its OK button
    eval "$(xdotool getwindowgeometry --shell "$(window '^Filter Failure$')")"
    xdotool mousemove $(( X + WIDTH - 50 )) $(( Y + HEIGHT - 22 )) click 1
  fi
  wait_for 10 eval '! has_window "^Filter Failure\$"' || fail "the 'Filter Failure' box did not close"
  F_LABEL="$1" F_SENTENCE="$2"
  failed_with() { log | grep -F "$F_LABEL failed" | grep -q -F -- "$F_SENTENCE"; }
  wait_for 10 failed_with || fail "'$1' did not fail with '$2': $(log | grep -F "$1 failed" | tail -n1)"
  sleep 1
  kill -0 "$ML" 2>/dev/null || fail "MeshLab ended after the failure of '$1'"
}

if [[ " $PARTS " == *" workflow "* ]]; then
# 1-5: the workflow
start_meshlab main horse_??.ply
CURRENT="^$L_ENCODE\$"
open_filter "$M_OTHER" "$L_ENCODE" menu
set_field 0 "$WORK/data/horse.sgim"
shot encode_dialog
apply "$L_ENCODE" encode_result 600 encode_progress
expect_applied "$L_ENCODE"
close_dialog "$L_ENCODE"
log | grep -q -E "apply_skingim_encode: .*bpvf_total [0-9.]+" || fail "no bpvf in the log after encoding"
[ -s "$WORK/data/horse.sgim" ] || fail "the encoder wrote no $WORK/data/horse.sgim"

CURRENT="^$L_DECODE\$"
open_filter "$M_CREATE" "$L_DECODE"
set_field 0 "$WORK/data/horse.sgim"
shot decode_dialog
apply "$L_DECODE" decode_result 300
expect_applied "$L_DECODE"
close_dialog "$L_DECODE"
log | grep -q -F "skingim: added $FRAMES layer(s) of $NV vertices" ||
  fail "the decoder did not add $FRAMES layers of $NV vertices: $(log | grep -F 'skingim: added' | tail -n1)"

open_filter "$M_QUALITY" "$L_ERROR"
shot error_dialog
apply "$L_ERROR" error_result 600
expect_applied "$L_ERROR"
close_dialog "$L_ERROR"
log | grep -q -E "Hausdorff over $FRAMES frames: mean [0-9.]+ %, max [0-9.]+ %" ||
  fail "no Hausdorff errors over $FRAMES frames in the log"

open_filter "$M_REMESHING" "$L_GIM"
shot gim_dialog
apply "$L_GIM" gim_result 600
expect_applied "$L_GIM"
close_dialog "$L_GIM"
log | grep -q -E "generate_skingim_geometry_image: .*hausdorff_max_pct [0-9.]+" || fail "no geometry-image errors in the log"
stop_meshlab
fi

if [[ " $PARTS " == *" bad "* ]]; then
# 6: bad input; MeshLab shows the sentence and keeps running
start_meshlab bad horse_00.ply horse_01.ply horse_short.ply
CURRENT="^$L_ENCODE\$"
open_filter "$M_OTHER" "$L_ENCODE"
set_field 0 "$WORK/data/bad.sgim"
apply "$L_ENCODE" bad_layers_dialog 300
expect_failure "$L_ENCODE" "has $(( NV - 1 )) vertices but layer" bad_layers
close_dialog "$L_ENCODE"
[ ! -e "$WORK/data/bad.sgim" ] || fail "the failed encode left $WORK/data/bad.sgim behind"
CURRENT="^$L_DECODE\$"
open_filter "$M_CREATE" "$L_DECODE"
set_field 0 "$WORK/data/notes.sgim"
apply "$L_DECODE" bad_file_dialog 300
expect_failure "$L_DECODE" "not an .sgim file" bad_file
stop_meshlab
fi
SESSION
chmod +x "$WORK/session.sh"

# ---- per flavour: build (cached), install the plugin, run the session, check, keep the screenshots
# shellcheck disable=SC2046
png() { "$PY" "$HERE/xwd2png.py" "$1/$2.xwd" "$3" $(cat "$1/$2.args"); }
SHOTS="encode_dialog encode_progress encode_result decode_dialog decode_result error_dialog error_result
gim_dialog gim_result bad_layers bad_file"
FAILED=""
for FLAVOUR in $FLAVOURS; do
  DIST="$("$HERE/build_meshlab_gui.sh" "$FLAVOUR" | tail -n1)"
  PLUGIN="$("$HERE/build.sh" "$PY" "$FLAVOUR" | tail -n1)"
  rm -f "$DIST"/plugins/libfilter_skingim*.so
  cp "$PLUGIN" "$DIST/plugins/"
  H="$WORK/$FLAVOUR/home"
  mkdir -p "$H" "$WORK/$FLAVOUR/config/VCG"
  for p in fp dp; do
    cat > "$WORK/$FLAVOUR/config/VCG/MeshLab_64bit_$p.conf" <<CONF
[General]
informativeShown=true
dontRemindMeToSendEmail=true
lastTimeMeshLabVersionCheckedOnStart=$(LC_ALL=C date +"%a %b %-d %Y")
CONF
  done
  rm -f "$WORK/data/"*.sgim.tmp "$WORK/data/horse.sgim" "$WORK/data/bad.sgim"
  VERSION=2025.07; [ "$FLAVOUR" = float ] || VERSION=2025.07d
  echo "gui-smoke: MeshLab $VERSION ($FLAVOUR) with $(basename "$PLUGIN")" >&2
  STATUS=0
  env WORK="$WORK" DIST="$DIST" FLAVOUR="$FLAVOUR" VERSION="$VERSION" VENV="$ROOT/.venv" FRAMES="$FRAMES" NV="$NV" \
    PY="$PY" HERE="$HERE" PARTS="${SKINGIM_SMOKE_PARTS:-workflow bad}" \
    HOME="$H" XDG_CONFIG_HOME="$WORK/$FLAVOUR/config" QT_QPA_PLATFORM=xcb LIBGL_ALWAYS_SOFTWARE=1 \
    "${UNSHARE[@]}" xvfb-run -a -s "-screen 0 1280x1024x24" "$WORK/session.sh" || STATUS=$?
  LOG="$WORK/$FLAVOUR/all.log"
  cat "$H"/*/MeshLab*.log "$WORK/$FLAVOUR/meshlab.out" > "$LOG" 2>/dev/null || true
  if [ "$STATUS" = 0 ]; then
    for s in $SHOTS; do [ -f "$WORK/$FLAVOUR/$s.xwd" ] || continue; png "$WORK/$FLAVOUR" "$s" "$ROOT/docs/gui_${FLAVOUR}_$s.png"; done
    [ "$FLAVOUR" != float ] || [ ! -f "$WORK/$FLAVOUR/menu.xwd" ] || png "$WORK/$FLAVOUR" menu "$ROOT/docs/gui_menu.png"
    grep -E "^LOG: \[[0-9]+\] (skingim|apply_skingim|get_skingim|generate_skingim|Skingim.*failed)" "$LOG" |
      grep -v "Applied filter" | sed "s/^/  /" | sort -u >&2 || true
    echo "gui-smoke: $FLAVOUR OK (screenshots docs/gui_${FLAVOUR}_*.png)" >&2
  else
    for s in menu $SHOTS failure; do
      if [ -f "$WORK/$FLAVOUR/$s.xwd" ]; then png "$WORK/$FLAVOUR" "$s" "$WORK/$FLAVOUR/gui_$s.png" || true; fi
    done
    trap - EXIT
    echo "gui-smoke: $FLAVOUR FAILED; screenshots and logs in $WORK/$FLAVOUR" >&2
    grep -v -E "^\[[0-9]+\] (Vertex|Face) Loading" "$LOG" | tail -n 30 >&2
    FAILED="$FAILED $FLAVOUR"
  fi
done
[ -z "$FAILED" ] || { echo "gui-smoke: FAILED:$FAILED" >&2; exit 1; }
echo "gui-smoke: OK ($FLAVOURS)"
