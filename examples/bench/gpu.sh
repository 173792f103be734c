#!/bin/bash
# The benchmark suite in one call of the device tool (an NVIDIA GPU machine without Rust).
#
# Prepare here (git-ignored folder .device, see ../shared/device/README.md):
#   mkdir -p .device/bin && cp ../shared/device/* .device/ && cp ../shared/peers/warp_contact_search.py .device/
#   cargo build --release --example bench && cp target/release/examples/bench .device/bin/
#   cargo test --release --no-run --test contact_search   # copy the printed binary to .device/bin/t_contact_search
#   strip .device/bin/*
#   # Warp 1.0.2 without its CPU compiler (warp-clang.so), about 31 MB: pip download the wheel
#   # (see the peer script's docstring), unpack it, delete warp/bin/warp-clang.so, warp/examples
#   # and warp/tests, and tar the warp folder as .device/warp-slim.tgz.
# Then call the device tool with carry [".device"] and command `bash examples/bench/gpu.sh`.
# Results come back as $OUT/results.tgz (packed after every step, so a cut-off run keeps them).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia INSTA_WORKSPACE_ROOT=$PWD PYTHONUNBUFFERED=1 PYTHONIOENCODING=utf-8
R=/tmp/results; mkdir -p "$R"; B=.device/bin/bench; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
# The contact sets against brute force first: timings of a wrong search are worthless.
timeout 30 .device/bin/t_contact_search --test-threads 8 2>&1 | grep -E "test result|panicked|FAILED" | tee "$R/tests.txt"; pack
timeout 60 $B --out "$R/scaling" --scale paper scaling --problems fill --methods morton-s5,ugm --warmup 20 --steps 60 --profiled 10 2>&1 | tee "$R/scaling.log" | grep -v "^ "; pack
timeout 40 $B --out "$R" --scale paper peer --points /tmp/points --repeat 5 2>&1 | tee "$R/peer.log" | tail -2
mkdir -p /tmp/wp && tar xzf .device/warp-slim.tgz -C /tmp/wp
PYTHONPATH=/tmp/wp timeout 60 python3 examples/bench/warp_peer.py .device /tmp/points "$R/peer_ours.csv" "$R" 2>&1 | tee "$R/warp.log" | tail -3; pack
timeout 100 $B --out "$R" --scale paper search --warmup 60 --samples 2 --every 40 --repeat 2 2>&1 | tee "$R/search.log" | grep -v "^ "; pack
timeout 30 $B --out "$R" --scale paper memory 2>&1 | tee "$R/memory.log" | tail -2; pack
timeout 120 $B --out "$R/scaling2" --scale paper scaling --problems discharge,avalanche --methods morton-s5,ugm --warmup 20 --steps 60 --profiled 10 2>&1 | tee "$R/scaling2.log" | grep -v "^ "; pack
timeout 200 $B --out "$R" --scale paper accuracy --twins 2 2>&1 | tee "$R/accuracy.log" | tail -14; pack
