#!/bin/sh
# Dependencies point one way: scenes ← planner ← sim ← driver ← workflows ← console ←
# honeycut; render draws scenes and plans. Only driver links serial ports,
# cameras, OpenCV and Rerun (the crates above it reach them through driver, never
# directly); only the console's crate may link a GUI toolkit.
# Fails when a crate pulls in something it must not.
set -eu
cargo=${CARGO:-cargo}
hardware='^(serialport|opencv|rerun|re_sdk|re_sdk_types|nokhwa|v4l) '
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
check scenes "^(planner|sim|driver|render|workflows|honeycut|console) |$hardware|$gui"
check planner "^(sim|driver|render|workflows|honeycut|console) |$hardware|$gui"
check sim "^(driver|render|workflows|honeycut|console) |$hardware|$gui"
check render "^(sim|driver|workflows|honeycut|console) |$hardware|$gui"
check driver "^(render|workflows|honeycut|console) |$gui"
check workflows "^(honeycut|console) |$gui"
check workflows "$hardware" 1
check console "^(honeycut) |$hardware" 1
check honeycut "$hardware|$gui" 1
[ $fail = 0 ] && echo "check-deps: dependency directions hold"
exit $fail
