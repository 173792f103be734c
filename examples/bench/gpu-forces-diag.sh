#!/bin/bash
# Where the forces kernels' time goes (issue 14), in one short call of the device tool: the fill
# settled at about 10^6 particles (made by bench-main; SIZE="--scale paper --min-particles 3000000
# --max-particles 3800000" and STATE_SECONDS=400 for the paper's 3.72 M), timed with the IGM
# Morton S5, renumbered on the device, each run with NVIDIA's build report (-cl-nv-verbose:
# registers, stack frame and spills of every kernel) beside its timing. The runs (RUNS):
#   prev, main      the A/B of one change: bench-prev the code before it, bench-main after it
#                   (session 19: 30a05a1, built with docs/bench/gpu-session19-diag/
#                   prev-checkpoint.patch to read today's checkpoints, against dba016e; next:
#                   dba016e, the wall contacts inside dem_forces, against the wall kernel of
#                   42d5c75)
#   regs128/96/64   bench-main with -cl-nv-maxrregcount=N (session 19: no change)
#   nowalls, owned  bench-diag with -DDEM_NO_WALL_FORCES or -DDEM_OWNED_ONLY, bench-main at
#                   dba016e built with docs/bench/gpu-session19-diag/diag.patch (wrong physics,
#                   for measurement only; the owned runs were stopped by the stability guards)
#   <run>-mixed, <run>-f32   the same in mixed precision or f32
# NVIDIA's build logs came back cut at about 8 KB after the first program, so build-<run>.txt
# may lack the forces kernel's report.
# STATES=DIR times the states in DIR instead of making them (with SIZE naming their size).
# Prepare .device/bin/{bench-prev,bench-main[,bench-diag]} and ../shared/device/* in .device;
# call the device tool with carry [".device"] and `bash examples/bench/gpu-forces-diag.sh`.
# Results: $OUT/diag.tgz (logs, CSV, build-<run>.txt with each run's report for dem_forces),
# packed after every run.
. .device/opencl-env.sh
export DEM_DEVICE=${DEM_DEVICE:-nvidia}
R=$OUT/diag; mkdir -p "$R"; B=.device/bin; T0=$(date +%s); W=/tmp/diag; mkdir -p "$W"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$R/gpu.txt"
SIZE=${SIZE:-"--scale paper --min-particles 900000 --max-particles 1000000"}
if [ -n "$STATES" ]; then
  # States of an earlier run on this machine (e.g. /tmp/paper-runs/bench/states, the fill that
  # gpu-paper-runs.sh ran to rest, as fil-3723875.ckpt).
  ln -sfn "$STATES" "$W/states"; echo "states: $STATES"
else
  timeout ${STATE_SECONDS:-150} $B/bench-main --out "$W" $SIZE states --problems fill --max-relax 0.3 \
    > "$R/states.log" 2>&1; echo "states: rc $? at $(( $(date +%s) - T0 )) s"
fi
cp "$W"/states/*.csv "$R/" 2>/dev/null
TIMING="scaling --states --problems fill --methods morton-s5 --warmup 20 --steps 100 --profiled 10 --renumber"
pack() { tar czf "$OUT/diag.tgz" -C "$OUT" --exclude=diag.tgz diag; }
for run in ${RUNS:-prev main prev-mixed main-mixed main-f32}; do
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
  grep -E -A3 "entry function 'dem_(wall_)?forces'" "$W/$run.log" | grep -v "Compile time" | sort -u > "$R/build-$run.txt"
  mkdir -p "$R/$run"; cp "$W/$run"/*.csv "$W/$run"/*.md "$R/$run/" 2>/dev/null
  echo "$run: rc $rc at $(( $(date +%s) - T0 )) s; $(grep -m1 'registers' "$R/build-$run.txt")"
  pack
done
echo "diag done at $(( $(date +%s) - T0 )) s" | tee "$R/done.txt"; pack
# Only the packed results come back (the tool returns a few files): drop the loose ones.
find "$OUT/diag" -mindepth 1 -delete
