#!/usr/bin/env bash
# One device call that does issue 10's and issue 12's GPU work together (the machine starts bare each call, so
# few full calls beat many small ones): optionally the GPU tests and bench_gpu (scripts/gpu/time_to_solution.sh),
# then the reduced runs of scripts/gpu/reduced_quick.sh for whatever is left of CALL_SECONDS.
# Carry [".deps/bundle"] (scripts/gpu/prebuilt.sh pack, then bundle; unpacked here) or [".deps/bin", ".deps/rt"],
# + "runs/carry" to resume runs brought back by an earlier call.
#   FIRST="tests bench" RUNS="B:11" CALL_SECONDS=565 bash scripts/gpu/full_call.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
t0=$(date +%s)
source "$ROOT/scripts/gpu/carry_run.sh"
gpu_unbundle  # carried as [".deps/bundle"] (prebuilt.sh bundle) instead of .deps/bin and .deps/rt
export CLAYDEM_BENCH_VARIANTS=${CLAYDEM_BENCH_VARIANTS:-3}
if [[ -n ${FIRST:-} ]]; then
  # The profiles and the ab baseline resume kept reduced runs whatever SIZE the runs below use (FIRST_SIZE).
  FULL_CALL=1 SIZE=${FIRST_SIZE:-reduced} STAGES="$FIRST" timeout "${FIRST_SECONDS:-330}" bash "$ROOT/scripts/gpu/time_to_solution.sh"
fi
# FALLBACK_BUNDLE (a tarball of earlier binaries, carried too): if the new binaries failed a GPU test, the runs use
# the earlier ones, so a call's run time is not spent on physics a test has just refuted.
if [[ -n ${FALLBACK_BUNDLE:-} && -f ${OUT:-$ROOT/out/gpu}/gpu_tests.log ]] &&
   grep -q "FAILED" "${OUT:-$ROOT/out/gpu}/gpu_tests.log"; then
  echo "full_call: a GPU test failed: the runs use the binaries of $FALLBACK_BUNDLE"
  tar -C "$ROOT/.deps" -xf "$ROOT/$FALLBACK_BUNDLE"
fi
left=$(( ${CALL_SECONDS:-565} - ($(date +%s) - t0) ))
echo "full_call: ${left} s left for the runs ${RUNS:-B:11}"
RUNS=${RUNS:-B:11} SECONDS_=$left PATH_=${PATH_:-rigid} bash "$ROOT/scripts/gpu/reduced_quick.sh"
fold_out  # carry_run.sh
