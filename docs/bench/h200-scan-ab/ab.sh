#!/bin/bash
# A/B call: bench1 = commit e61a192 (counting sort as in call 3), bench2 = unrolled 27-cell loop +
# fma own-cell test + staged scan + uint4 clear, bench3 = bench2 with `#pragma unroll 1`.
. .device/opencl-env.sh
export DEM_DEVICE=nvidia INSTA_WORKSPACE_ROOT=$PWD PYTHONUNBUFFERED=1 PYTHONIOENCODING=utf-8
R=/tmp/results; mkdir -p "$R"; D=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
for v in 2 3; do
  timeout 40 $D/t_cs$v --test-threads 8 2>&1 | grep -E "test result|panicked|FAILED" | tee "$R/tests$v.txt"
done; pack
NEW=3; grep -q "test result: ok" "$R/tests2.txt" && NEW=2; echo "NEW=bench$NEW" | tee "$R/new.txt"
for v in 1 $NEW; do
  timeout 60 $D/bench$v --out "$R/scaling_b$v" --scale paper scaling --problems fill --methods morton-s5,ugm --warmup 20 --steps 60 --profiled 10 2>&1 | tee "$R/scaling_b$v.log" | grep -v "^ "; pack
done
timeout 40 $D/bench1 --out "$R/search_b1" --scale paper search --problems fill --warmup 60 --samples 2 --every 40 --repeat 2 2>&1 | tee "$R/search_b1.log" | grep -iE "morton S5|UGM|error"; pack
timeout 60 $D/bench$NEW --out "$R" --scale paper search --warmup 60 --samples 2 --every 40 --repeat 2 2>&1 | tee "$R/search.log" | grep -iE "morton S5|UGM|error"; pack
timeout 40 $D/bench$NEW --out "$R" --scale paper peer --points /tmp/points --repeat 5 2>&1 | tee "$R/peer.log" | tail -2
mkdir -p /tmp/wp && tar xzf .device/warp-slim.tgz -C /tmp/wp
PYTHONPATH=/tmp/wp timeout 60 python3 examples/bench/warp_peer.py .device /tmp/points "$R/peer_ours.csv" "$R" 2>&1 | tee "$R/warp.log" | tail -1; pack
timeout 100 $D/bench$NEW --out "$R/scaling2" --scale paper scaling --problems discharge,avalanche --methods morton-s5,ugm --warmup 20 --steps 60 --profiled 10 2>&1 | tee "$R/scaling2.log" | grep -v "^ " | grep -v "not run"; pack
timeout 30 $D/bench$NEW --out "$R" --scale paper memory 2>&1 | tee "$R/memory.log" | tail -1; pack
