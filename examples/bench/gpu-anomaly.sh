#!/bin/bash
# Issue 16's anomaly, narrowed down in one call of the device tool: `bench diverge` runs the
# avalanche's block of grains of 0.011 m (the radius of the paper's 4.24 M avalanche) in mixed
# precision and in f64 side by side from the same scene for 0.25 s, at COUNTS particles (default
# 110 000, 1 000 000 and 4 241 517). On PoCL the 102 375-grain block agrees (session 16); on the
# H200 the 4.24 M one parted within 0.25 s. Prepare as examples/bench/gpu-diverge.sh says; call
# with carry [".device"] and `bash examples/bench/gpu-anomaly.sh`. Results: $OUT/results.tgz.
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
R=/tmp/results-anomaly; mkdir -p "$R"; B=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
for n in ${COUNTS:-110000 1000000 4241517}; do
  timeout "${SECONDS_EACH:-120}" $B/bench-main --out "$R/$n" diverge --count "$n" --radius 0.011 \
    --until ${UNTIL:-0.25} --every 0.125 $EXTRA 2>&1 | tee "$R/diverge-$n.log" | grep "^diverge"; pack
done
