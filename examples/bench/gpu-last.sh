#!/bin/bash
# A short call for little device time (about 5 minutes): the fill settled and the discharge
# flowing at about 10^6 particles (made by bench-prev, whose checkpoints every binary reads),
# timed with the IGM Morton S5 by the session-8 build (bench-prev), by this code as the run left
# the ids (its rebuild kernels over at most 2^18 work items: against bench-prev, what that
# gains), renumbered on the device, renumbered with NVIDIA's register cap at 128 and 96
# (-cl-nv-maxrregcount), and in f32 renumbered.
# Prepare as for gpu-fill.sh; call the device tool with carry [".device"] and command
# `bash examples/bench/gpu-last.sh` (PROBLEMS and RUNS override the problems and the runs, e.g.
# `PROBLEMS=fill RUNS="prev main main-renumbered regs96"`). Results come back as
# $OUT/results.tgz.
. .device/opencl-env.sh
export DEM_DEVICE=nvidia
R=/tmp/results; mkdir -p "$R"; B=.device/bin; T0=$(date +%s)
pack() { echo "-- $(( $(date +%s) - T0 )) s"; tar czf "$OUT/results.tgz" -C "$R" --exclude='*.ckpt' . ; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
SIZE="--scale paper --min-particles 900000 --max-particles 1000000"
PROBLEMS=${PROBLEMS:-fill,discharge}
timeout 150 $B/bench-prev --out "$R" $SIZE states --problems $PROBLEMS --max-relax 0.3 2>&1 \
  | tee "$R/states.log" | grep -v "^ "; pack
TIMING="scaling --states --problems $PROBLEMS --methods morton-s5 --warmup 20 --steps 100 --profiled 10"
for run in ${RUNS:-prev main main-renumbered regs128 regs96 main-f32-renumbered}; do
  O=""
  case $run in
    prev) X=bench-prev; A="";;
    main) X=bench-main; A="";;
    main-renumbered) X=bench-main; A="--renumber";;
    regs128) X=bench-main; A="--renumber"; O="-cl-nv-maxrregcount=128";;
    regs96) X=bench-main; A="--renumber"; O="-cl-nv-maxrregcount=96";;
    main-f32-renumbered) X=bench-main; A="--precision f32 --renumber";;
  esac
  mkdir -p "$R/$run"; ln -sfn "$R/states" "$R/$run/states"
  DEM_BUILD_OPTIONS="$O" timeout 40 $B/$X --out "$R/$run" $SIZE $TIMING $A 2>&1 | tee "$R/scaling-$run.log" | grep -v "^ "; pack
done
