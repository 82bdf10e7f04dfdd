#!/bin/bash
# How far the default placement search reaches against a reference search about twenty
# times longer, over the seven bundled shapes × typical + harsh × the seeds given, on
# 1 m × 0.8 m generated blocks. Prints one line per run and the totals (reached, problem
# points, the default search's median and worst seconds).
#
#   scripts/search-reach.sh [SEEDS] [REFERENCE_BINARY]
#
# SEEDS: 1..SEEDS (default 2). REFERENCE_BINARY: the honeycut that runs the reference
# (default: the same binary as the default search; pass an older build to hold the
# yardstick fixed while the search changes). HONEYCUT: the binary under test (default
# target/…/debug/honeycut). The reference's settings are those of the integration test
# `planning::the_default_search_against_a_reference_twenty_times_longer`.
set -euo pipefail
seeds=${1:-2}
B=${HONEYCUT:-${CARGO_TARGET_DIR:-target}/debug/honeycut}
R=${2:-$B}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# The reference's settings: those of the test (override with REFERENCE_ARGS, e.g. for a
# build before the screened search, 450caf4's: --set search.rotations=72 --set
# search.shifts=16 --set search.refine_rounds=6 --set search.block_placements=25000
# --set search.block_rotations=72 --set search.time_budget_s=600).
read -r -a reference <<< "${REFERENCE_ARGS:---set search.rotations=72 --set search.shifts=16 --set search.refine_starts=48 --set search.block_placements=80000 --set search.block_rotations=72 --set search.check_placements=96 --set search.time_budget_s=600}"
count() { python3 -c "import json,sys;p=json.load(open(sys.argv[1]));o=p['objective'];print(o['problem_points']+o['double_walls_cut'], round(p['search']['seconds'],2))" "$1"; }
rows=()
for seed in $(seq 1 "$seeds"); do
  for preset in typical harsh; do
    "$B" generate --preset "$preset" --seed "$seed" --size 1000x800 -o "$work/block.json" >/dev/null
    for shape in panel_rounded wing_rib l_bracket ring_sector flange s_panel window_frame; do
      "$B" plan --block "$work/block.json" --pattern "builtin:$shape" --allow-problems -o "$work/d.json" >/dev/null
      "$R" plan --block "$work/block.json" --pattern "builtin:$shape" --allow-problems -o "$work/r.json" "${reference[@]}" >/dev/null
      read -r d secs < <(count "$work/d.json")
      read -r r _ < <(count "$work/r.json")
      echo "$preset seed $seed $shape: default $d (${secs} s), reference $r"
      rows+=("$d $r $secs")
    done
  done
done
printf '%s\n' "${rows[@]}" | python3 -c '
import sys
rows=[l.split() for l in sys.stdin if l.strip()]
d=[int(r[0]) for r in rows]; r=[int(x[1]) for x in rows]; t=sorted(float(x[2]) for x in rows)
print(f"{len(rows)} runs: the default reaches the reference in {sum(a<=b for a,b in zip(d,r))}; "
      f"problem points {sum(d)} against {sum(r)}; clean {sum(a==0 for a in d)} default, {sum(b==0 for b in r)} reference; "
      f"default search median {t[len(t)//2]:.2f} s, worst {t[-1]:.2f} s")'
