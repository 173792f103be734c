#!/bin/bash
# The adaptive skin on the GPU in one call of the device tool: the paper's two largest avalanches
# (3 237 300 and 4 241 517 grains) made running in mixed precision (`bench states`, 1 s after the
# release), then timed with the IGM Morton S5 in f64 and mixed, each with the fixed default skin
# (0.2 of the smallest radius) and with an adaptive skin of at most MAX_SKIN (default 2) smallest
# radii (`scaling --max-skin-over-radius`: the warm-up runs in windows of 40 steps until the skin
# settles; the timed steps keep it), side by side in the same call. Every state is renumbered
# into cell order on the device first; f64 starts afresh from the mixed states, springs reset.
# With FILL=1 also the 970 299-particle fill settled (made in f64), timed the same way: a bed at
# rest should keep its skin and its speed.
# Prepare: .device/bin/bench-main (`cargo build --release --example bench`), the OpenCL files of
# ../shared/device in .device; call the device tool with carry [".device"] and command
# `bash examples/bench/gpu-skin.sh`. A second call on the same warm machine reuses the states.
# Results come back as $OUT/results.tgz (packed after every step; the checkpoints stay behind).
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
R=/tmp/results-skin; mkdir -p "$R"; B=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
TIMING="scaling --states --methods morton-s5 --warmup 160 --steps 100 --profiled 10 --renumber"
run_problem() { # problem, size options, state precision
  local problem=$1 size=$2 made=$3
  if ! grep -qi "^${problem:0:3}" "$R/states-$problem.csv" 2>/dev/null; then
    timeout "${STATE_SECONDS:-200}" $B/bench-main --out "$R" $size states --precision "$made" \
      --problems "$problem" --max-relax 0.3 2>&1 | tee -a "$R/states.log" | grep -v "^ "
    cp "$R/states.csv" "$R/states-$problem.csv" 2>/dev/null; pack
  fi
  for p in f64 mixed; do
    for skin in fixed adaptive; do
      O="$R/$p-$problem-$skin"; mkdir -p "$O"; ln -sfn "$R/states" "$O/states"
      extra=""; [ $skin = adaptive ] && extra="--max-skin-over-radius ${MAX_SKIN:-2}"
      timeout "${RUN_SECONDS:-60}" $B/bench-main --out "$O" $size $TIMING --problems "$problem" \
        --precision $p $extra 2>&1 | tee "$R/scaling-$p-$problem-$skin.log" | grep -v "^ "; pack
    done
  done
}
run_problem avalanche "--scale paper --min-particles 3000000 --max-particles 4300000" mixed
[ "${FILL:-0}" = 1 ] && run_problem fill "--scale paper --min-particles 900000 --max-particles 1000000" f64
exit 0
