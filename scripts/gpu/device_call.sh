#!/usr/bin/env bash
# The general one-call script (it began as session 24's pair-skin call, scripts/gpu/pair_skin_call.sh): the GPU
# tests, reduced B's settle A/B (settle_ab.sh) and bench_gpu, each part picked by PARTS (default "tests settle
# bench"). Carry [".deps/bundle"] (and the FALLBACK_BUNDLE's folder for an A/B of two builds); the logs are folded
# once at the end (fold_out) and the key lines printed before that.
#   SETTLE_SETS: the settle's --set variants after the default, ';'-separated (default: ';backend.cuda.pair_skin="4"')
#   SETTLE_SECONDS, CASE (default B), OLD_SET and FALLBACK_BUNDLE (settle_ab.sh), BENCH_ENVS (bench variants' env);
#   PARTS may add "prec" (precision_call.sh) and "ab" (a kept reduced run resumed by both builds; see below)
#   PARTS="tests settle bench" SETTLE_SETS=';backend.cuda.narrow="search"' SETTLE_SECONDS=66 \
#     BENCH_ENVS="CLAYDEM_GPU_NARROW=search" bash scripts/gpu/device_call.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
export ROOT
source "$ROOT/scripts/gpu/carry_run.sh"
gpu_call_begin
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
# "ab": a kept reduced run resumed by FALLBACK_BUNDLE's binaries and by these (time_to_solution.sh's ab stage; AB_CASE,
# AB_POINT, AB_SECONDS), e.g. D's 20 kPa target from its 5 kPa stage end: AB_CASE=D AB_POINT=load@5kPa AB_SECONDS=30
[[ " $PARTS " == *" ab "* ]] && FULL_CALL=1 STAGES=ab bash "$ROOT/scripts/gpu/time_to_solution.sh" > "$LOGS/part4.log" 2>&1
grep -E "^ab |steps a second|stage loops" "$LOGS/part4.log" 2>/dev/null
# "prec": issue 11's precision runs (precision_call.sh; ACC_SECONDS, SOLO_SECONDS)
[[ " $PARTS " == *" prec "* ]] && bash "$ROOT/scripts/gpu/precision_call.sh" > "$LOGS/part5.log" 2>&1
grep -E "^prec |^== |settled after|stage loops" "$LOGS/part5.log" 2>/dev/null
fold_out
