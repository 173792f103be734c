#!/bin/bash
# Issue 14 at the paper's largest hopper size on the GPU, in one call of the device tool: the
# 3 723 875-particle fill settled (10 g for 0.2 s, then at g until the rms speed is below
# 0.01 m/s, at most MAX_RELAX s) and its discharge flowing, made by the new code, then timed by
# the baseline binary and the new one on those states (IGM Morton S5 and UGM; the new one in f32
# too, from the f64 states built afresh: springs reset), and the plan's largest systems
# (`bench memory`).
#
# Prepare as for gpu-states.sh (.device/bin/bench: the baseline, .device/bin/bench-new: this
# commit, or the binary named by $NEW); the baseline needs the bench's --min-particles, so it is built from 4c68848 with
# only that option added to examples/bench (main.rs, and the size loops of states.rs and of
# scaling in search.rs). Then call the device tool with carry [".device"] and command
# `bash examples/bench/gpu-paper.sh [MAX_RELAX] [STATE_SECONDS]`.
# Results come back as $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
MAX_RELAX=${1:-0.3}
STATE_SECONDS=${2:-420}
R=/tmp/results; mkdir -p "$R"; OLD=.device/bin/bench; NEW=${NEW:-.device/bin/bench-new}; T0=$(date +%s)
SIZE="--scale paper --min-particles 3000000 --max-particles 4000000"
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
timeout "$STATE_SECONDS" $NEW --out "$R" $SIZE states --problems fill,discharge --max-relax "$MAX_RELAX" 2>&1 | tee "$R/states.log" | grep -v "^ "; pack
TIMING="scaling --states --problems fill,discharge --methods morton-s5,ugm --warmup 20 --steps 100 --profiled 10"
for who in old new new-f32; do
  case $who in old) B=$OLD; X="";; new) B=$NEW; X="";; new-f32) B=$NEW; X="--precision f32";; esac
  mkdir -p "$R/$who"; ln -sfn "$R/states" "$R/$who/states"
  timeout 60 $B --out "$R/$who" $SIZE $TIMING $X 2>&1 | tee "$R/scaling-$who.log" | grep -v "^ "; pack
done
timeout 30 $NEW --out "$R/memory" --scale paper memory 2>&1 | grep "at most"; pack
