#!/bin/bash
# The benchmark states of issue 14 on the GPU in one call of the device tool: the settled fill,
# the flowing discharge and the running avalanche produced on the device (`bench states`), then
# timed with the IGM (Morton S5) and the UGM on those states and on the initial lattices
# (`bench scaling --states`, `bench scaling`).
#
# Prepare here (git-ignored folder .device, see ../shared/device/README.md):
#   mkdir -p .device/bin && cp ../shared/device/* .device/
#   cargo build --release --example bench && cp target/release/examples/bench .device/bin/ && strip .device/bin/bench
# Then call the device tool with carry [".device"] and command `bash examples/bench/gpu-states.sh [MAX_PARTICLES]`.
# Results come back as $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
MAX=${1:-1000000}
R=/tmp/results; mkdir -p "$R"; B=.device/bin/bench; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
timeout 330 $B --out "$R" --scale paper --max-particles "$MAX" states 2>&1 | tee "$R/states.log" | grep -v "^ "; pack
timeout 150 $B --out "$R" --scale paper --max-particles "$MAX" scaling --states --methods morton-s5,ugm --warmup 20 --steps 100 --profiled 10 2>&1 | tee "$R/scaling-states.log" | grep -v "^ "; pack
timeout 60 $B --out "$R/lattice" --scale paper --max-particles "$MAX" scaling --methods morton-s5,ugm --warmup 20 --steps 100 --profiled 10 2>&1 | tee "$R/scaling-lattice.log" | grep -v "^ "; pack
