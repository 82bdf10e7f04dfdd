#!/bin/sh
# Dependencies point one way, floor by floor (ARCHITECTURE.md):
#   1. scenes (the world);
#   2. planner, physics, twin, vision beside each other over scenes, none over another;
#      render over scenes and planner (it draws plans);
#   3. driver over scenes, twin and vision;
#   4. workflows (the application layer) over all of those;
#   5. console, and the honeycut binary over it.
# Only driver links serial ports, camera devices (OpenCV's videoio) and Rerun; OpenCV's
# image processing only vision and driver; the crates above reach them through those
# two, never directly; only the console's crate may link a GUI toolkit.
# Fails when a crate pulls in something it must not.
set -eu
cargo=${CARGO:-cargo}
hardware='^(serialport|rerun|re_sdk|re_sdk_types|nokhwa|v4l) '
opencv='^opencv '
gui='^(wgpu|winit|eframe|egui|egui-wgpu|egui-winit|egui_kittest) '
fail=0
# check CRATE PATTERN [DEPTH]: no dependency of CRATE (all of them, or only its direct
# ones with DEPTH 1) matches PATTERN.
check() {
    crate=$1
    pattern=$2
    depth=${3:-}
    found=$($cargo tree -q -p "$crate" -e normal --prefix none --format '{p}' ${depth:+--depth "$depth"} 2>/dev/null | sed 1d | sort -u | grep -E "$pattern" || true)
    if [ -n "$found" ]; then
        echo "check-deps: $crate must not depend on:" >&2
        echo "$found" | sed 's/^/  /' >&2
        fail=1
    fi
}
# no_feature CRATE DEP FEATURE: CRATE, built alone, does not turn on DEP's FEATURE.
no_feature() {
    if $cargo tree -q -p "$1" -e normal,features --prefix none 2>/dev/null | grep -q "^$2 feature \"$3\""; then
        echo "check-deps: $1 must not turn on $2's $3 (a device: the driver's)" >&2
        fail=1
    fi
}
ours='scenes|planner|physics|twin|vision|render|driver|workflows|console|honeycut'
others() { echo "$ours" | tr '|' '\n' | grep -v -x -E "$1" | paste -sd '|' -; }
check scenes "^($(others scenes)) |$hardware|$opencv|$gui"
for sibling in planner physics twin vision; do
    check $sibling "^($(others "scenes|$sibling")) |$gui"
done
check planner "$hardware|$opencv"
check physics "$hardware|$opencv"
check twin "$hardware|$opencv"
check vision "$hardware"
no_feature vision opencv videoio
check render "^($(others 'scenes|planner|render')) |$hardware|$opencv|$gui"
check driver "^($(others 'scenes|twin|vision|driver')) |$gui"
check workflows "^(workflows|console|honeycut) |$gui"
check workflows "$hardware|$opencv" 1
check console "^(console|honeycut) |$hardware|$opencv" 1
check honeycut "$hardware|$opencv|$gui" 1
[ $fail = 0 ] && echo "check-deps: dependency directions hold"
exit $fail
