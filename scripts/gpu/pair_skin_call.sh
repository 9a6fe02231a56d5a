#!/usr/bin/env bash
# One device call for v21 (bench/NOTES.md, session 24): the GPU tests at this head (PairSkinChangesNoTrajectory
# runs pair skins 1, 2 and 4), reduced B's settle from scratch with the default pair skin (1) and with
# backend.cuda.pair_skin = "4", and bench_gpu with the default and with CLAYDEM_GPU_PAIR_SKIN=4. (Session 24's first
# call ran binaries whose default was 4, against "1"; the defaults below are the same comparison now.)
# Carry [".deps/bundle"]; about 350 s of wall time. The logs are folded once at the end (fold_out) and the key lines
# printed before that.
#   SETTLE_SETS=';backend.cuda.pair_skin="4"' SETTLE_SECONDS=66 bash scripts/gpu/pair_skin_call.sh
# PARTS picks the parts (default "tests settle bench"); the session's last call:
#   PARTS="tests settle" SETTLE_SETS="" SETTLE_SECONDS=60 bash scripts/gpu/pair_skin_call.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
export ROOT
LOGS=${OUT:-$ROOT/out/gpu}
mkdir -p "$LOGS"
export OUT=$LOGS
source "$ROOT/scripts/gpu/carry_run.sh"
gpu_unbundle
# (time_to_solution.sh folds the logs itself unless FULL_CALL is set.)
PARTS=${PARTS:-tests settle bench}
[[ $PARTS == *tests* ]] && FULL_CALL=1 STAGES=tests bash "$ROOT/scripts/gpu/time_to_solution.sh" > "$LOGS/part1.log" 2>&1
grep -E "^\[  (PASSED|FAILED) |^\[gpu (pair skin|narrow stash)\]|tests? (PASSED|FAILED)|Segmentation|^\[==" "$LOGS/gpu_tests.log" "$LOGS/part1.log" 2>/dev/null | head -20
[[ $PARTS == *settle* ]] && SETTLE_SETS=${SETTLE_SETS-';backend.cuda.pair_skin="4"'} CASE=${CASE:-B} SETTLE_SECONDS=${SETTLE_SECONDS:-66} \
  bash "$ROOT/scripts/gpu/settle_ab.sh" > "$LOGS/part2.log" 2>&1
grep -E "^settle |settled after|advance \(all\)|on the GPU|captures|rebuilds \(|skin changes|each: |look-ahead|stage loops" \
  "$LOGS/part2.log" 2>/dev/null
[[ $PARTS == *bench* ]] && FULL_CALL=1 STAGES=bench BENCH_ENVS=${BENCH_ENVS-CLAYDEM_GPU_PAIR_SKIN=4} CLAYDEM_BENCH_VARIANTS=1 \
  bash "$ROOT/scripts/gpu/time_to_solution.sh" > "$LOGS/part3.log" 2>&1
grep -E "^\| (dense|dilute)|platelet pairs" "$LOGS"/bench*.log 2>/dev/null
fold_out
