#!/bin/bash
# Issue 16's anomaly and issue 17's exchange on one GPU, in one call of the device tool:
# 1. `bench diverge`: the paper's largest avalanche (4 241 517 grains of 0.011 m) run in mixed
#    precision and in f64 side by side from the same block for 1 s, compared every 0.25 s
#    (contacts per particle as the forces count them, firm and grazing, positions apart);
# 2. `bench states` makes the 970 299-particle fill settled in f64, then `bench exchange` times a
#    step against a step plus either ghost exchange (whole arrays, particle sets) on it.
# Prepare: .device/bin/bench-main (`cargo build --release --example bench`), the OpenCL files of
# ../shared/device in .device; call the device tool with carry [".device"] and command
# `bash examples/bench/gpu-diverge.sh` (EXCHANGE=0: only the first; DIVERGE=0: only the
# second, which also checks the split step against the step on the GPU). Results come back as
# $OUT/results.tgz.
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
R=/tmp/results-diverge; mkdir -p "$R"; B=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
[ "${DIVERGE:-1}" = 0 ] || { timeout "${DIVERGE_SECONDS:-300}" $B/bench-main --out "$R/diverge" \
  --scale paper --min-particles 4000000 --max-particles 4300000 diverge --until 1.0 \
  --every ${EVERY:-0.25} 2>&1 | tee "$R/diverge.log" | grep "^diverge"; pack; }
[ "${EXCHANGE:-1}" = 0 ] && exit 0
FILL="--scale paper --min-particles 900000 --max-particles 1000000"
timeout 120 $B/bench-main --out "$R/exchange" $FILL states --problems fill --max-relax 0.3 \
  2>&1 | tee "$R/states.log" | grep -v "^ "; pack
timeout 60 $B/bench-main --out "$R/exchange" $FILL exchange \
  --from "$R/exchange/states/fil-970299.ckpt" --steps 30 2>&1 | tee "$R/exchange.log"; pack
