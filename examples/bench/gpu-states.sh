#!/bin/bash
# Issue 14 on the GPU in one call of the device tool: the states a user's run has (settled fill,
# flowing discharge, running avalanche) produced on the device (`bench states`, by $MAKER:
# bench-prev by default, whose checkpoints, format 2, every binary reads), then timed on those
# same states by the baseline binary (the code before skin lists) and by the new one (`bench
# scaling --states`, IGM Morton S5 and UGM), the new one renumbered into cell order on the device
# (`--renumber`), and the new one with a skin of 0 (a search every step) beside them. Last, the
# plan's bytes per particle (`bench memory`).
#
# Prepare here (git-ignored folder .device, see ../shared/device/README.md):
#   mkdir -p .device/bin && cp ../shared/device/* .device/
#   .device/bin/bench: the baseline, built at the commit before issue 14's solver change
#     (git worktree add /tmp/base 4c68848 && cd /tmp/base && cargo build --release --example bench)
#   .device/bin/bench-main: this commit's (cargo build --release --example bench), or $NEW
#   .device/bin/bench-prev: the code before the change (see gpu-fill.sh), or $MAKER
#   strip .device/bin/*
# Then call the device tool with carry [".device"] and command
# `bash examples/bench/gpu-states.sh [MAX_PARTICLES] [STATE_SECONDS]`.
# Results come back as $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
MAX=${1:-1000000}
STATE_SECONDS=${2:-300}
R=/tmp/results; mkdir -p "$R"; OLD=.device/bin/bench; NEW=${NEW:-.device/bin/bench-main}
MAKER=${MAKER:-.device/bin/bench-prev}; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
timeout "$STATE_SECONDS" $MAKER --out "$R" --scale paper --max-particles "$MAX" states 2>&1 | tee "$R/states.log" | grep -v "^ "; pack
TIMING="scaling --states --methods morton-s5,ugm --warmup 20 --steps 100 --profiled 10"
for who in old new new-renumbered new-skin0; do
  case $who in
    old) B=$OLD; X="";;
    new) B=$NEW; X="";;
    new-renumbered) B=$NEW; X="--renumber";;
    new-skin0) B=$NEW; X="--skin-over-radius 0";;
  esac
  mkdir -p "$R/$who"; ln -sfn "$R/states" "$R/$who/states"
  timeout 100 $B --out "$R/$who" --scale paper --max-particles "$MAX" $TIMING $X 2>&1 | tee "$R/scaling-$who.log" | grep -v "^ "; pack
done
timeout 30 $NEW --out "$R/memory" --scale paper memory 2>&1 | tail -2; pack
