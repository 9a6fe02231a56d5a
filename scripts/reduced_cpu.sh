#!/usr/bin/env bash
# Issue 12 on the CPU: the same reduced-size runs as scripts/gpu/reduced_quick.sh (the CI case's protocol, the
# quick preset, in the 5 um x 10 um cylinder: 453 platelets), one after another, each in runs/reduced/<name>
# (rq_B_s11, ...) and resumed from its checkpoint when one is there. With KEEP=folder each run is copied
# after it stops (`RESUMABLE=1 scripts/keep_run.sh`: checkpoint included, ~1 MB) into that folder, and a run missing from
# runs/reduced is first fetched from there, so a later session or a clean checkout continues it.
#   RUNS="B:11 A:11" HOURS=1.5 THREADS=2 KEEP=bench/study_runs/reduced_cpu bash scripts/reduced_cpu.sh
# SETS="key=value ..." and TAG name a variant as in reduced_quick.sh (<name>_<TAG>), e.g. gravity x400 with the quick
# preset's drag (docs/speed-accuracy.md, "Weight and impact speed"):
#   RUNS="B:13" TAG=g400v10 SETS="speed.gravity_factor=400" SETTLE_MAX=4000 bash scripts/reduced_cpu.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
CLAYDEM=${CLAYDEM:-$ROOT/build/claydem}
source "$ROOT/scripts/gpu/carry_run.sh"
[[ -x $CLAYDEM ]] || { echo "reduced_cpu: $CLAYDEM is not built (README: the build command)" >&2; exit 2; }
mkdir -p "$ROOT/runs/reduced"
for item in ${RUNS:-B:11}; do
  letter=${item%%:*} seed=${item#*:}
  size_variant "$letter" "$seed"
  [[ -n ${TAG:-} ]] && name=${name}_$TAG
  for kv in ${SETS:-}; do size_args+=(--set "$kv"); done
  run=$ROOT/runs/reduced/$name
  if [[ ! -e $run && -n ${KEEP:-} && -d $ROOT/$KEEP/$name ]]; then cp -r "$ROOT/$KEEP/$name" "$run"; fi
  [[ -f $run/final_poses.csv ]] && { echo "== $name: finished already ($run)"; continue; }
  resume=()
  [[ -f $run/checkpoint.bin ]] && resume=(--resume "$run")
  echo "== $name: $( ((${#resume[@]})) && echo resuming || echo new ) $(date -u +%H:%M:%S)"
  "$CLAYDEM" run "$ROOT/cases/ci/$letter.toml" --out "$run" --backend cpu --threads "${THREADS:-2}" \
    --max-hours "${HOURS:-1}" "${size_args[@]}" "${resume[@]}" > "$run.console.log" 2>&1
  rc=$?
  echo "== $name: exit $rc (0 finished, 75 stopped and resumable) $(date -u +%H:%M:%S)"
  grep -E "settled after|target .* (met|NOT)|stage times|diverged|error" "$run.console.log" | tail -12
  if [[ -n ${KEEP:-} ]]; then RESUMABLE=1 bash "$ROOT/scripts/keep_run.sh" "$run" "$ROOT/$KEEP"; fi
done
