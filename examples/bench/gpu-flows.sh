#!/bin/bash
# Issue 14 on the GPU in one call of the device tool, at about 10^6 particles: the three states a
# user's run has (settled fill, flowing discharge, running avalanche; made by bench-prev, whose
# checkpoints every binary reads), timed with the IGM Morton S5 by the baseline, by this code as
# the run left the ids and renumbered on the device, by this code renumbered with NVIDIA's
# register cap (-cl-nv-maxrregcount: the f64 forces kernel uses 168 registers, which limits the
# warps per multiprocessor), and in f32 and mixed precision renumbered (the mixed and f32 runs
# start from the f64 states, springs reset). `tests` runs the test binaries on the card
# (.device/bin/{physics,sliding-incline,contact-lists}-tests from `cargo test --release --no-run`)
# and `build` NVIDIA's register report of the solver kernels (f64, mixed, f32) into build-*.txt.
# At the paper's sizes (two calls: the fill and discharge, then the avalanche):
#   SIZE="--scale paper --min-particles 3000000 --max-particles 3800000" PROBLEMS=fill,discharge
#   SIZE="--scale paper --min-particles 4000000 --max-particles 4300000" PROBLEMS=avalanche
# Prepare as for gpu-fill.sh (.device/bin/bench, bench-main, bench-prev); call the device tool
# with carry [".device"] and command `bash examples/bench/gpu-flows.sh [STATE_SECONDS]`.
# PROBLEMS, RUNS and RUN_SECONDS (per timed run, default 60) override the defaults; `prev` times
# bench-prev (gpu-last.sh is this script with a short selection), `prev-renumbered` and
# `prev-mixed-renumbered` as `main-renumbered` and `main-mixed-renumbered` do: the A/B of one
# change, e.g. session 18's packed forces (bench-prev built at 30a05a1, bench-main after b8ca90d):
#   RUNS="prev-renumbered main-renumbered prev-mixed-renumbered main-mixed-renumbered build"
# Results come back as $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
STATE_SECONDS=${1:-200}
R=/tmp/results; mkdir -p "$R"; B=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
SIZE=${SIZE:-"--scale paper --min-particles 900000 --max-particles 1000000"}
PROBLEMS=${PROBLEMS:-fill,discharge,avalanche}
# SKIP_STATES=1 reuses the states of an earlier call on the same (still warm) machine.
if [ -z "$SKIP_STATES" ]; then
  timeout "$STATE_SECONDS" $B/bench-prev --out "$R" $SIZE states --problems $PROBLEMS \
    --max-relax 0.3 2>&1 | tee -a "$R/states.log" | grep -v "^ "; pack
fi
TIMING="scaling --states --problems $PROBLEMS --methods morton-s5 --warmup 20 --steps 100 --profiled 10"
for run in ${RUNS:-old main main-renumbered regs128 regs96 regs64 main-f32-renumbered}; do
  O=""
  if [ $run = tests ]; then
    for t in physics sliding-incline contact-lists; do
      timeout 90 $B/$t-tests --test-threads 4 > "$R/tests-$t.log" 2>&1; echo "$t tests: rc $?"
      grep "test result" "$R/tests-$t.log"
    done; pack; continue
  fi
  if [ $run = build ]; then
    for p in f64 mixed f32; do
      DEM_BUILD_LOG=1 DEM_BUILD_OPTIONS=-cl-nv-verbose timeout 40 $B/bench-main --out "$R/build-$p" \
        --scale paper --max-particles 120000 scaling --problems fill --methods morton-s5 \
        --precision $p --warmup 1 --steps 1 --profiled 1 > "$R/build-$p.log" 2>&1
      grep -E "ptxas|Compiling entry|Function properties|registers|spill" "$R/build-$p.log" > "$R/build-$p.txt"
      rm -f "$R/build-$p.log"
    done; pack; continue
  fi
  case $run in
    old) X=bench; A="";;
    prev) X=bench-prev; A="";;
    prev-renumbered) X=bench-prev; A="--renumber";;
    prev-mixed-renumbered) X=bench-prev; A="--precision mixed --renumber";;
    main) X=bench-main; A="";;
    main-renumbered) X=bench-main; A="--renumber";;
    regs128) X=bench-main; A="--renumber"; O="-cl-nv-maxrregcount=128";;
    regs96) X=bench-main; A="--renumber"; O="-cl-nv-maxrregcount=96";;
    regs64) X=bench-main; A="--renumber"; O="-cl-nv-maxrregcount=64";;
    main-f32-renumbered) X=bench-main; A="--precision f32 --renumber";;
    main-mixed-renumbered) X=bench-main; A="--precision mixed --renumber";;
  esac
  mkdir -p "$R/$run"; ln -sfn "$R/states" "$R/$run/states"
  DEM_BUILD_OPTIONS="$O" timeout "${RUN_SECONDS:-60}" $B/$X --out "$R/$run" $SIZE $TIMING $A 2>&1 | tee "$R/scaling-$run.log" | grep -v "^ "; pack
done
