#!/bin/bash
# Issue 14 in one call of the device tool, when device time allows only one: NVIDIA's build
# report of the solver kernels, the paper's largest settled fill (3 723 875 particles, made by
# bench-prev as in gpu-paper.sh) timed by the baseline and the new code in f64, then the new
# code renumbered on the device into cell order (`--renumber`, springs kept), the test binaries
# on the GPU, the new code in f32, the state shuffled (as-is and renumbered on the device) and
# the code before a change in f64 (`prev`). IGM Morton S5 throughout.
#
# Prepare (git-ignored .device, see gpu-states.sh for the OpenCL files):
#   .device/bin/bench: the baseline (4c68848 with the bench's --min-particles, see gpu-paper.sh)
#   .device/bin/bench-main: this commit's `cargo build --release --example bench`
#   .device/bin/bench-prev: the code before the change to measure (session 9: 6606aec, the
#     owner springs without spatial order; its bench has --order but not --renumber)
#   .device/bin/physics-tests, contact-lists-tests, spatial-order-tests: `cargo test --release
#     --test physics --no-run` (and contact_lists, spatial_order) from this commit, copied from
#     target/release/deps
# Then call the device tool with carry [".device"] and command
# `bash examples/bench/gpu-fill.sh [MAX_RELAX] [STATE_SECONDS]`. SIZE (the bench's size options)
# and RUNS (the runs after the states, in order; `tests` runs the test binaries) override the
# defaults, e.g. for little device time:
# `SIZE="--scale paper --min-particles 900000 --max-particles 1000000" RUNS="old main ..."`.
# Results come back as $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
MAX_RELAX=${1:-0.3}
STATE_SECONDS=${2:-300}
R=/tmp/results; mkdir -p "$R"; B=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
for p in f64 f32; do
  DEM_BUILD_LOG=1 DEM_BUILD_OPTIONS=-cl-nv-verbose timeout 40 $B/bench-main --out "$R/build-$p" \
    --scale paper --max-particles 120000 scaling --problems fill --methods morton-s5 \
    --precision $p --warmup 1 --steps 1 --profiled 1 > "$R/build-$p.log" 2>&1
  grep -E "ptxas|Compiling entry|Function properties|registers|spill" "$R/build-$p.log" > "$R/build-$p.txt"
  rm -f "$R/build-$p.log"
done; pack
SIZE=${SIZE:-"--scale paper --min-particles 3000000 --max-particles 4000000"}
# The states by bench-prev: its checkpoints (format 2, slots in id order) are read by all three
# binaries (the baseline reads no format 3), and "as-run" is then the order the run left.
timeout "$STATE_SECONDS" $B/bench-prev --out "$R" $SIZE states --problems fill --max-relax "$MAX_RELAX" 2>&1 \
  | tee "$R/states.log" | grep -v "^ "; pack
TIMING="scaling --states --problems fill --methods morton-s5 --warmup 20 --steps 100 --profiled 10"
for run in ${RUNS:-old main main-renumbered tests main-f32 main-shuffled main-shuffled-renumbered prev}; do
  if [ $run = tests ]; then
    for t in physics contact-lists spatial-order; do
      timeout 60 $B/$t-tests --test-threads 4 > "$R/tests-$t.log" 2>&1; echo "$t tests: rc $?"
      grep "test result" "$R/tests-$t.log"
    done; pack; continue
  fi
  case $run in
    old) X=bench; A="";;
    main) X=bench-main; A="";;
    prev) X=bench-prev; A="";;
    main-f32) X=bench-main; A="--precision f32";;
    main-renumbered) X=bench-main; A="--renumber";;
    main-shuffled) X=bench-main; A="--order shuffled";;
    main-shuffled-renumbered) X=bench-main; A="--order shuffled --renumber";;
  esac
  mkdir -p "$R/$run"; ln -sfn "$R/states" "$R/$run/states"
  timeout 45 $B/$X --out "$R/$run" $SIZE $TIMING $A 2>&1 | tee "$R/scaling-$run.log" | grep -v "^ "; pack
done
