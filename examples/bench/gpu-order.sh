#!/bin/bash
# What limits the forces kernel on the GPU, in one call of the device tool (prepare as for
# gpu-states.sh; .device/bin/bench-new: the code before fma contraction, c1bc628, and
# .device/bin/bench-fma: this commit's, which makes the states; .device/bin/physics-tests and
# contact-lists-tests: this commit's test binaries, `cargo test --release --test physics
# --no-run` and the same for contact_lists, copied from target/release/deps):
#  0. The physics and contact-list tests on the GPU (a pair's forces cancel to the last bit with
#     NVIDIA's fma contraction too; contacts equal brute force; run equals single steps).
#  1. NVIDIA's build report of every solver kernel (registers, stack, spills): the fill's program
#     in f64 and f32, built with DEM_BUILD_OPTIONS=-cl-nv-verbose and printed by DEM_BUILD_LOG.
#  2. The states at about 10^6 particles (settled fill, flowing discharge, running avalanche).
#  3. Those states timed by both binaries with the particle ids as the run left them, and by this
#     commit's renumbered along the Morton curve and shuffled (`scaling --order`), in f64 and
#     f32: what the contraction gains and what the particle order costs.
# Call the device tool with carry [".device"] and command `bash examples/bench/gpu-order.sh`.
# Results come back as $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
R=/tmp/results; mkdir -p "$R"; OLD=.device/bin/bench-new; NEW=.device/bin/bench-fma; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
for t in physics contact-lists; do
  timeout 120 .device/bin/$t-tests --test-threads 4 > "$R/tests-$t.log" 2>&1; echo "$t tests: rc $?"
  grep "test result" "$R/tests-$t.log"
done; pack
for p in f64 f32; do
  DEM_BUILD_LOG=1 DEM_BUILD_OPTIONS=-cl-nv-verbose timeout 60 $NEW --out "$R/build-$p" --scale paper \
    --max-particles 120000 scaling --problems fill --methods morton-s5 --precision $p \
    --warmup 1 --steps 1 --profiled 1 > "$R/build-$p.log" 2>&1
  grep -c "ptxas" "$R/build-$p.log"
done; pack
SIZE="--scale paper --min-particles 900000 --max-particles 1000000"
timeout 200 $NEW --out "$R" $SIZE states 2>&1 | tee "$R/states.log" | grep -v "^ "; pack
for p in f64 f32; do
  for run in old-as-run as-run morton shuffled; do
    case $run in old-*) B=$OLD; o=as-run;; *) B=$NEW; o=$run;; esac
    mkdir -p "$R/$p-$run"; ln -sfn "$R/states" "$R/$p-$run/states"
    timeout 80 $B --out "$R/$p-$run" $SIZE scaling --states --methods morton-s5 --precision $p \
      --order $o --warmup 20 --steps 100 --profiled 10 2>&1 | tee "$R/scaling-$p-$run.log" | grep -v "^ "
    pack
  done
done
