#!/usr/bin/env bash
# The weight and impact study of docs/speed-accuracy.md ("Weight and impact speed") at CI size on the CPU: cases A
# and B, three seeds, settling only (each load and unload target gets 1 us, so the programme ends right after the
# settle), under the quick preset and under gravity x400 and x40 with the quick preset's drag (a tenth and a
# hundredth of its terminal speed). Runs go to runs/weight_impact_ci/<case>_<variant>_s<seed>; a finished run (final_poses.csv) is skipped, a
# stopped one (checkpoint.bin, no final_poses.csv) resumed. Then the table:
#   bash bench/weight_impact_ci.sh                 # JOBS=2 runs at once, one thread each
#   /usr/bin/python3 scripts/weight_impact.py runs/weight_impact_ci/*/
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BIN=${CLAYDEM:-$ROOT/build/claydem}
OUTDIR=${OUTDIR:-$ROOT/runs/weight_impact_ci}
JOBS=${JOBS:-2}
mkdir -p "$OUTDIR"
declare -A VARIANT=([quick]="" [g400v10]="--set speed.gravity_factor=400" [g40v100]="--set speed.gravity_factor=40")
one() {  # case variant seed
  local c=$1 v=$2 s=$3 dir=$OUTDIR/${1}_${2}_s$3 args=()
  [[ -f $dir/final_poses.csv ]] && return 0  # finished
  read -ra args <<< "${VARIANT[$v]}"
  local resume=(--out "$dir")
  [[ -f $dir/checkpoint.bin ]] && resume=(--resume "$dir")
  nice -n 10 "$BIN" run "$ROOT/cases/ci/$c.toml" "${resume[@]}" --threads 1 --backend cpu --set run.seed=$s \
    --set run.name="\"ci_$c\"" --set stages.0.max_time=8000 --set stages.1.max_time=1 --set stages.2.max_time=1 \
    --set output.snapshot_interval=0 "${args[@]}" > "$dir.log" 2>&1
  echo "$c $v seed $s: exit $? ($(grep '^settle,' "$dir/stages.csv" 2>/dev/null | cut -d, -f5-9))"
}
list=()
for c in B A; do for v in quick g400v10 g40v100; do for s in 11 12 13; do list+=("$c $v $s"); done; done; done
for item in "${list[@]}"; do
  while (( $(jobs -rp | wc -l) >= JOBS )); do sleep 2; done
  read -r c v s <<< "$item"
  one "$c" "$v" "$s" &
done
wait
