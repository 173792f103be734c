#!/bin/bash
# The paper's runs end to end on the GPU (issue 14), with the programs a user runs
# (examples/hopper, examples/avalanche) in PRECISION (default mixed): the 3 723 875-particle hopper
# fill until at rest (root-mean-square speed below 0.01 m/s, at most t = 3 s), its discharge until
# the hopper is empty (99.9 % of the mass below the orifice, at most 5 s), and the
# 4 241 517-particle avalanche until at rest (below 0.05 m/s, at most t = 12 s).
# Between them, `bench scaling --states` times the settled fill and the discharge 0.1 s after the
# gate opened, in f64 and PRECISION, on those very states (IGM Morton S5, renumbered on the device).
#
# One call of the device tool runs for at most LIMIT seconds (default 540) and goes on where the
# last call on the same warm machine stopped: the state stays in /tmp/paper-runs, a phase that
# finished leaves a mark, and a run cut short by the limit gets SIGTERM, writes its checkpoint and
# is resumed by the next call. Call again until summary.txt says "all done". With less device
# time left than LIMIT plus a minute, set LIMIT lower (the tool's kill would take the checkpoint
# with it). Session 17 ran it (docs/bench/gpu-session17-paper-runs/) with binaries from before
# two fixes it needed: the CLI's checkpoint interval (a multiple of neither output interval wrote
# none) and a repeated SIGTERM (`timeout` signals the command and its group; it ended the run
# without a checkpoint).
# Prepare: .device/bin/{hopper,avalanche,bench-main} (`cargo build --release --example hopper
# --example avalanche --example bench`; bench as bench-main), the files of ../shared/device in
# .device; call the device tool with carry [".device"] and `bash examples/bench/gpu-paper-runs.sh`.
# The discharge's continuation checkpoints every DISCHARGE_CHECKPOINT_INTERVAL s (default
# 0.25; each checkpoint of the 3.72 M hopper is about 1 GB, and a call's end writes one anyway).
# ONLY="avalanche" (phase names, space-separated: fill, timing-fill-f64, ..., discharge-start,
# discharge, avalanche) runs those phases alone and skips the others.
# Results: $OUT/results.tgz (CSV series, logs, pictures, wall times, file sizes; no checkpoints)
# and $OUT/summary.txt.
. .device/opencl-env.sh
export DEM_DEVICE=${DEM_DEVICE:-nvidia}
P=${PRECISION:-mixed}
W=${WORK:-/tmp/paper-runs}; B=$PWD/.device/bin; mkdir -p "$W/bench/states"
T0=$(date +%s); LIMIT=${LIMIT:-540}
left() { echo $(( LIMIT - ($(date +%s) - T0) )); }
pack() {
  (cd "$W" && find . -type f -printf '%s %p\n' | sort -k2) > "$W/sizes.txt"
  tar czf "$OUT/results.tgz" -C "$W" --exclude='*.ckpt' . ; cp "$W/wall.txt" "$OUT/summary.txt"
}
(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader || echo "no nvidia-smi") >> "$W/gpu.txt"
echo "call at $(date -u +%FT%TZ) on $(head -1 "$W/gpu.txt" | cut -d, -f1), precision $P" >> "$W/wall.txt"

# phase NAME COMMAND...: runs COMMAND unless NAME finished in an earlier call; gives it the time
# left less 30 s for its last checkpoint; marks NAME done when the command exits with 0.
phase() {
  local name=$1; shift
  [ -e "$W/$name.done" ] && return 0
  case " ${ONLY:-$name} " in *" $name "*) ;; *) return 0;; esac
  local t=$(( $(left) - 30 ))
  if [ "$t" -lt 30 ]; then echo "$name: no time left in this call" >> "$W/wall.txt"; return 1; fi
  local s=$(date +%s)
  echo "== $(date -u +%T) $*" >> "$W/$name.log"
  timeout --preserve-status -s TERM "$t" "$@" >> "$W/$name.log" 2>&1; local rc=$?
  echo "$name: exit $rc after $(( $(date +%s) - s )) s" >> "$W/wall.txt"
  [ "$rc" = 0 ] && touch "$W/$name.done"
  pack
  [ "$rc" = 0 ]
}
# A run's continuation: `--resume CKPT` when its checkpoint exists, a fresh series otherwise.
resume() { if [ -e "$1" ]; then echo "--resume $1"; else echo "--overwrite"; fi; }
# The adaptive skin at most MAX_SKIN radii (default 1): the CLI's default of 2 lists about 40
# partners per particle in a dense packing, more than the contact capacity of 32.
OUTS="--max-skin-over-radius ${MAX_SKIN:-1} --no-vtk --png --quiet --output-interval"

phase fill $B/hopper fill ${FILL_SIZE:---size 5} --precision $P --until-rest 0.01 --end-time 3 \
  $OUTS 0.02 --checkpoint-interval 0.1 --out "$W/fill" $(resume "$W/fill/fill.ckpt") || { pack; exit 0; }
ln -sfn "$W/fill/fill.ckpt" "$W/bench/states/fil-3723875.ckpt"  # bench states' names: fil, dis, ava

TIMING="--scale paper --min-particles 3000000 --max-particles 3800000 scaling --states \
  --methods morton-s5 --warmup 100 --steps 100 --profiled 10 --renumber"
# timing NAME PROBLEM: both precisions on <problem>'s state in $W/bench/states.
timing() {
  [ "${TIMINGS:-1}" = 1 ] || return 0
  for p in f64 $P; do
    mkdir -p "$W/bench/$1-$p"; ln -sfn "$W/bench/states" "$W/bench/$1-$p/states"
    phase timing-$1-$p $B/bench-main --out "$W/bench/$1-$p" $TIMING --problems $2 --precision $p \
      || return 1
  done
}
timing fill fill || { pack; exit 0; }

# The discharge: its first 0.1 s (the state the timings take), then on from its checkpoint.
phase discharge-start $B/hopper discharge --from "$W/fill/fill.ckpt" --duration 0.1 \
  $OUTS 0.01 --checkpoint-interval 0.1 --out "$W/discharge" --overwrite || { pack; exit 0; }
[ -e "$W/bench/states/dis-3723875.ckpt" ] || [ ! -e "$W/discharge/discharge.ckpt" ] \
  || cp "$W/discharge/discharge.ckpt" "$W/bench/states/dis-3723875.ckpt"
timing discharge discharge || { pack; exit 0; }
phase discharge $B/hopper discharge --from "$W/discharge/discharge.ckpt" --until-discharged 0.999 \
  --duration 5 $OUTS 0.01 --checkpoint-interval ${DISCHARGE_CHECKPOINT_INTERVAL:-0.25} --out "$W/discharge" || { pack; exit 0; }

phase avalanche $B/avalanche ${AVALANCHE_SIZE:---size 6} --precision $P --until-rest 0.05 --end-time 12 \
  $OUTS 0.1 --checkpoint-interval 0.5 --out "$W/avalanche" $(resume "$W/avalanche/avalanche.ckpt") \
  || { pack; exit 0; }
echo "${ONLY:+only $ONLY: }all done" >> "$W/wall.txt"; pack
