#!/bin/bash
# Issue 16 (mixed precision) on the GPU in one call of the device tool, at the paper's sizes: the
# three states a user's run has (the 3 723 875-particle fill settled, its discharge flowing, the
# 4 241 517-particle avalanche running), made in mixed precision by this code, then timed with
# the IGM Morton S5 in mixed, f64 and f32 (each renumbered into cell order on the device first;
# f64 and f32 start afresh from the mixed states, springs reset; f32 refuses the avalanche, whose
# chute is 40 m long), and the test binaries of the physics on the card. (The plan's bytes per
# particle do not depend on the device: `bench --scale paper memory --precision P` on any.)
# Prepare: .device/bin/bench-main (`cargo build --release --examples`, target/release/examples/
# bench), .device/bin/{physics,sliding-incline,contact-lists}-tests (`cargo test --release
# --no-run`, from target/release/deps), the OpenCL files of ../shared/device in .device. Then call
# the device tool with carry [".device"] and command `bash examples/bench/gpu-mixed.sh`.
# A second call on the same warm machine reuses the states. SIZE, PROBLEMS, STATE_SECONDS and
# RUN_SECONDS override the defaults; TESTS=0 skips the test binaries. Results come back as
# $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
R=/tmp/results16; mkdir -p "$R"; B=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
SIZE=${SIZE:-"--scale paper --min-particles 3000000 --max-particles 4300000"}
PROBLEMS=${PROBLEMS:-fill discharge avalanche}
TIMING="scaling --states --methods morton-s5 --warmup 20 --steps 100 --profiled 10 --renumber"
# Each problem's state, then its timings, so that a call cut short brings whole problems back.
for problem in $PROBLEMS; do
  if ! grep -qi "^${problem:0:3}" "$R/states-$problem.csv" 2>/dev/null; then
    timeout "${STATE_SECONDS:-240}" $B/bench-main --out "$R" $SIZE states --precision mixed \
      --problems "$problem" --max-relax 0.3 2>&1 | tee -a "$R/states.log" | grep -v "^ "
    cp "$R/states.csv" "$R/states-$problem.csv" 2>/dev/null; pack
  fi
  for p in mixed f64 f32; do
    O="$R/$p-$problem"; mkdir -p "$O"; ln -sfn "$R/states" "$O/states"
    timeout "${RUN_SECONDS:-60}" $B/bench-main --out "$O" $SIZE $TIMING --problems "$problem" \
      --precision $p 2>&1 | tee "$R/scaling-$p-$problem.log" | grep -v "^ "; pack
  done
done
[ "${TESTS:-1}" = 0 ] && exit 0
for t in physics sliding-incline; do
  timeout 90 $B/$t-tests --test-threads 1 2>&1 | grep -E "^test |test result|panicked" > "$R/tests-$t.log"
  tail -1 "$R/tests-$t.log"
done; pack
