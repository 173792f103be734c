#!/bin/bash
# Where the forces kernel's time goes (issue 14), in one short call of the device tool: the fill
# settled at about 10^6 particles (made by bench-main),
# timed with the IGM Morton S5, renumbered on the device, each run with NVIDIA's build report
# (-cl-nv-verbose: registers, stack frame and spills of every kernel) beside its timing:
#   prev, main      the A/B of one change (session 19: bench-prev at 30a05a1, the forces with a
#                   padding lane, built with docs/bench/gpu-session19-diag/prev-checkpoint.patch
#                   to read today's checkpoints; bench-main at dba016e, three packed reals)
#   regs128/96/64   bench-main with -cl-nv-maxrregcount=N (does the driver apply it; does the
#                   forces kernel's occupancy bind)
#   nowalls         bench-diag with -DDEM_NO_WALL_FORCES: the forces kernel without its wall
#                   contacts (wrong physics; the registers and time the wall code costs)
#   owned           bench-diag with -DDEM_OWNED_ONLY: each particle computes only the pairs it
#                   owns (wrong physics; what computing each pair once would save before its
#                   reduction)
# in f64, and prev, main, nowalls and owned in mixed precision. bench-diag is bench-main built
# with the patch docs/bench/gpu-session19-diag/diag.patch (two #ifdef in templates/solver.cl).
# The -DDEM_OWNED_ONLY runs are stopped by the stability guards (half the pair forces): a repeat
# needs the guards off. NVIDIA's build logs came back cut at about 8 KB after the first program,
# so build-<run>.txt may lack the forces kernel's report.
# Prepare .device/bin/{bench-prev,bench-main,bench-diag} and ../shared/device/* in .device; call
# the device tool with carry [".device"] and `bash examples/bench/gpu-forces-diag.sh`. Results:
# $OUT/diag/ (logs, CSV, build-<run>.txt with each run's report for dem_forces); more files than
# the tool brings back, so pack /tmp/diag in the next call (session 19 did).
. .device/opencl-env.sh
export DEM_DEVICE=${DEM_DEVICE:-nvidia}
R=$OUT/diag; mkdir -p "$R"; B=.device/bin; T0=$(date +%s); W=/tmp/diag; mkdir -p "$W"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
SIZE=${SIZE:-"--scale paper --min-particles 900000 --max-particles 1000000"}
timeout ${STATE_SECONDS:-150} $B/bench-main --out "$W" $SIZE states --problems fill --max-relax 0.3 \
  > "$R/states.log" 2>&1; echo "states: rc $? at $(( $(date +%s) - T0 )) s"
cp "$W"/states/*.csv "$R/" 2>/dev/null
TIMING="scaling --states --problems fill --methods morton-s5 --warmup 20 --steps 100 --profiled 10 --renumber"
for run in ${RUNS:-prev main regs128 regs96 regs64 nowalls owned prev-mixed main-mixed nowalls-mixed owned-mixed main-f32}; do
  P=f64; O=""
  case $run in
    *-mixed) P=mixed;; *-f32) P=f32;;
  esac
  case $run in
    prev*) X=bench-prev;;
    main*) X=bench-main;;
    regs*) X=bench-main; O="-cl-nv-maxrregcount=${run#regs}";;
    nowalls*) X=bench-diag; O="-DDEM_NO_WALL_FORCES";;
    owned*) X=bench-diag; O="-DDEM_OWNED_ONLY";;
  esac
  mkdir -p "$W/$run"; ln -sfn "$W/states" "$W/$run/states"
  DEM_BUILD_LOG=1 DEM_BUILD_OPTIONS="${VERBOSE--cl-nv-verbose} $O" timeout ${RUN_SECONDS:-60} $B/$X --out "$W/$run" \
    $SIZE $TIMING --precision $P > "$W/$run.log" 2>&1; rc=$?
  grep -v "ptxas\|^ \|Compile time" "$W/$run.log" > "$R/$run.log"
  grep -A3 "entry function 'dem_forces'" "$W/$run.log" | grep -v "Compile time" | sort -u > "$R/build-$run.txt"
  cp "$W/$run"/*.csv "$W/$run"/*.md "$R/" 2>/dev/null
  mkdir -p "$R/$run"; cp "$W/$run"/*.csv "$W/$run"/*.md "$R/$run/" 2>/dev/null
  echo "$run: rc $rc at $(( $(date +%s) - T0 )) s; $(grep -m1 'registers' "$R/build-$run.txt")"
done
echo "diag done at $(( $(date +%s) - T0 )) s" | tee "$R/done.txt"
