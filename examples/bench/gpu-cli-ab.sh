#!/bin/bash
# What a command-line run spends beside the bench's steady state (issue 14), in one call of the
# device tool: the same hopper discharge run by two builds of the `hopper` program, alternating.
# Session 20 found the command-line discharge at 3.8 ms per step on an H100, where the bench
# timed its state at 1.64 ms. The builds to compare:
#   .device/bin/hopper       the build before (bae301f: each output collects and sorts every
#                            listed pair to count the contacts; single steps, no fused kicks)
#   .device/bin/hopper-next  the build after (4f1f0cd and on: contacts counted in one pass, the
#                            loop in strides of `run`; its end line gives the seconds of the
#                            outputs and checkpoints)
# First the fill of SIZE (default 2: 970 299 particles) runs to rest with hopper-next (the two
# builds' fills are equal bit for bit), then each build runs the discharge from it for DURATION
# s (default 0.2) with a CSV row every 0.01 s and no checkpoint but the last, REPEATS times
# (default 2) alternating; RUNS (default "hopper hopper-next hopper-next+malloc") names the
# runs, +malloc setting GLIBC_TUNABLES as below. PRECISION: default mixed; FILL_ARGS replaces `--size SIZE` (e.g.
# `--radius 0.0175`, the demo's, to try the script on PoCL with DEM_DEVICE=0:0).
# Prepare .device/bin/{hopper,hopper-next} and ../shared/device/* in .device; call the device
# tool with carry [".device"] and `bash examples/bench/gpu-cli-ab.sh`.
# Results: $OUT/cli-ab.tgz (logs and CSV) and $OUT/summary.txt (each run's end line).
. .device/opencl-env.sh
export DEM_DEVICE=${DEM_DEVICE:-nvidia}
B=.device/bin; W=/tmp/cli-ab; R=$OUT/cli-ab; mkdir -p "$W" "$R"
P=${PRECISION:-mixed}; SIZE=${SIZE:-2}; DURATION=${DURATION:-0.2}
T0=$(date +%s)
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader > "$R/gpu.txt"
pack() { tar czf "$OUT/cli-ab.tgz" -C "$OUT" --exclude=cli-ab.tgz cli-ab; }
if [ ! -e "$W/fill/fill.ckpt" ]; then
  $B/hopper-next fill ${FILL_ARGS:---size $SIZE} --precision "$P" --until-rest 0.01 --end-time 3 \
    --max-skin-over-radius 1 --output-interval 0.02 --checkpoint-interval 0 --no-vtk --quiet \
    --out "$W/fill" --overwrite > "$R/fill.log" 2>&1
  echo "fill: rc $? at $(( $(date +%s) - T0 )) s; $(grep 'steps in' "$R/fill.log")" | tee -a "$R/summary.txt"
fi
# hopper-next+malloc: hopper-next with glibc's malloc keeping freed memory (the outputs' page
# faults, see the README's run options).
MALLOC="glibc.malloc.mmap_threshold=1073741824:glibc.malloc.trim_threshold=4294967296"
for k in $(seq "${REPEATS:-2}"); do
  for run in ${RUNS:-hopper hopper-next hopper-next+malloc}; do
    x=${run%+malloc}; tunables=""; [ "$run" != "$x" ] && tunables=$MALLOC
    GLIBC_TUNABLES=$tunables $B/$x discharge --from "$W/fill/fill.ckpt" --duration "$DURATION" --max-skin-over-radius 1 \
      --output-interval 0.01 --checkpoint-interval 0 --no-vtk --quiet --out "$W/$run-$k" \
      --overwrite > "$R/$run-$k.log" 2>&1; rc=$?
    cp "$W/$run-$k/discharge.csv" "$R/$run-$k.csv" 2>/dev/null
    echo "$run run $k: rc $rc at $(( $(date +%s) - T0 )) s; $(grep 'steps in' "$R/$run-$k.log")" | tee -a "$R/summary.txt"
    pack
  done
done
# The builds must agree: the same rows (the contacts counted both ways included).
cmp "$R/hopper-1.csv" "$R/hopper-next-1.csv" && echo "CSV equal" | tee -a "$R/summary.txt"
cp "$R/summary.txt" "$OUT/summary.txt"; pack
# Only the packed results come back (the tool returns a few files): drop the loose ones.
rm -rf "$R"
