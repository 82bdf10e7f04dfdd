#!/bin/sh
# Dependencies point one way: scenes ← planner ← sim ← driver ← honeycut (render draws
# scenes and plans). Only driver may link serial ports, cameras, OpenCV and Rerun.
# Fails when a crate pulls in something it must not.
set -eu
cargo=${CARGO:-cargo}
hardware='^(serialport|opencv|rerun|re_sdk|re_sdk_types|nokhwa|v4l|wgpu|winit|eframe) '
fail=0
check() {
    crate=$1
    pattern=$2
    found=$($cargo tree -q -p "$crate" -e normal --prefix none --format '{p}' 2>/dev/null | sort -u | grep -E "$pattern" || true)
    if [ -n "$found" ]; then
        echo "check-deps: $crate must not depend on:" >&2
        echo "$found" | sed 's/^/  /' >&2
        fail=1
    fi
}
check scenes "^(planner|sim|driver|render|honeycut) |$hardware"
check planner "^(sim|driver|render|honeycut) |$hardware"
check sim "^(driver|render|honeycut) |$hardware"
check render "^(sim|driver|honeycut) |$hardware"
[ $fail = 0 ] && echo "check-deps: dependency directions hold"
exit $fail
