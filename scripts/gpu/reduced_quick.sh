#!/usr/bin/env bash
# Issue 12 on the device: the CI cases' protocol (cases/ci/*.toml, the quick preset that the speed-accuracy
# study measured at CI size) at the reduced size (5 um x 10 um cylinder, solid fraction 0.06 -> ~450
# platelets), several runs one after another in one call, each for at most its share of the call's seconds.
# Each run resumes from runs/carry/<name>.tar.gz when that was carried (or else from a resumable run kept in
# bench/study_runs/reduced_gpu; a finished one kept there is skipped), and is packed back under $OUT as
# <name>.tar.gz (snapshots left out when the pack would exceed 15 MB); one log per run, all in runs.log.
# Carry [".deps/bin", ".deps/rt", "runs/carry"]; put the returned tarballs into runs/carry/ here.
# SIZE=paper runs the full size instead (10 um x 20 um cylinder -> ~3600 platelets; names pq_*).
#   RUNS="B:11 A:11" SECONDS_=540 PATH_=rigid scripts/gpu/reduced_quick.sh
# SETS="key=value ..." adds --set options to every run and TAG names the variant (<name>_<TAG>), e.g. the full-size B
# with a tenth of the quick preset's gravity and of its settling drag (the same terminal speed):
#   SIZE=paper RUNS="B:11" TAG=g400 SETS="speed.gravity_factor=400 stages.0.scale_interval=0.4" scripts/gpu/reduced_quick.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
LOGS=${OUT:-$ROOT/out/gpu}
mkdir -p "$LOGS"
export LD_LIBRARY_PATH=$ROOT/.deps/rt:$ROOT/.deps/bin:${LD_LIBRARY_PATH:-}
RUNS=${RUNS:-B:11 A:11}
SECS=${SECONDS_:-540}
read -ra list <<< "$RUNS"
remaining=${#list[@]}
source "$ROOT/scripts/gpu/carry_run.sh"
nvidia-smi -L | tee -a "$LOGS/runs.log"
t_call=$(date +%s)
for item in "${list[@]}"; do
  letter=${item%%:*} seed=${item#*:}
  size_variant "$letter" "$seed"
  [[ -n ${TAG:-} ]] && name=${name}_$TAG  # a variant of the run (SETS below) gets a directory of its own
  run=/tmp/$name
  if [[ ! -f $ROOT/runs/carry/$name.tar.gz && $(kept_run_state "$name") == finished ]]; then
    echo "== $name: finished already (${KEPT:-bench/study_runs/reduced_gpu}/$name)" | tee -a "$LOGS/runs.log"
    remaining=$(( remaining - 1 ))
    continue
  fi
  args=("${size_args[@]}")
  for kv in ${SETS:-}; do args+=(--set "$kv"); done  # e.g. SETS="speed.gravity_factor=400 stages.0.scale_interval=0.4"
  read -ra resume <<< "$(carry_unpack "$name")"
  args+=("${resume[@]}")
  # The time left in the call, shared among the runs still to go (a run that finished early leaves its rest to
  # the later ones).
  left=$(( SECS - ($(date +%s) - t_call) ))
  share=$(( left / remaining ))
  remaining=$(( remaining - 1 ))
  (( share < 20 )) && { echo "$name: no time left" | tee -a "$LOGS/runs.log"; continue; }
  t0=$(date +%s)
  CLAYDEM_GPU_PATH=${PATH_:-rigid} "$ROOT/.deps/bin/claydem" run "$ROOT/cases/ci/$letter.toml" --out "$run" \
    --backend ${BACKEND_:-cuda} --max-hours "$(python3 -c "print($share/3600)")" "${args[@]}" > "$LOGS/$name.log" 2>&1
  rc=$?
  { echo "== $name: exit $rc after $(( $(date +%s) - t0 )) s (75 = stopped, resumable)"
    grep -E "generat|settled|target|stage times|diverged|error" "$LOGS/$name.log" | tail -25
    tail -4 "$LOGS/$name.log"; } | tee -a "$LOGS/runs.log"
  carry_pack "$name" "$LOGS"
  rm -f "$LOGS/$name.log"  # its lines are in the run directory's run.log
done
ls -la "$LOGS"
