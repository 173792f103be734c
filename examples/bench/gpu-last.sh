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
PROBLEMS=${PROBLEMS:-fill,discharge} RUN_SECONDS=40 \
  RUNS=${RUNS:-prev main main-renumbered regs128 regs96 main-f32-renumbered} \
  exec bash "$(dirname "$0")/gpu-flows.sh" 150
