#!/usr/bin/env bash
# Issue 11's precision mode on the GPU: reduced B's settle from scratch in double (the rigid path, the default) and
# in mixed precision (float distance and law; it runs the sphere path), with the step x(1 + 1e-6) of each as the
# yardstick of the settle's own chaos (the same sample, a perturbed trajectory). Carry [".deps/bundle"].
# Two halves on the same card:
#   speed:    double, sphere-path double and mixed, one after the other, SPEED_SECONDS each (steps a second);
#   accuracy: double x(1 + 1e-6), mixed and mixed x(1 + 1e-6) side by side (sharing the GPU, so no speed figure),
#             each to the settle's end or ACC_SECONDS; with the speed half's double (run to the settle's end, or
#             DOUBLE_SECONDS) their settled e are the comparison.
#   SPEED_SECONDS=30 DOUBLE_SECONDS=85 ACC_SECONDS=300 CASE=B bash scripts/gpu/precision_call.sh
# With PREC_SPEED=0 the speed half is skipped (the double baseline is then another run of the same binaries on the
# same card, e.g. device_call.sh's settle part), and SOLO_SECONDS gives mixed that long alone before the others start.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
export ROOT
source "$ROOT/scripts/gpu/carry_run.sh"
gpu_call_begin
export LD_LIBRARY_PATH=$ROOT/.deps/rt:$ROOT/.deps/bin:${LD_LIBRARY_PATH:-}
nvidia-smi -L | tee "$LOGS/card.log"
CASE_FILE=$ROOT/cases/reduced/${CASE:-B}.toml
DT=$(awk -F= '/^\[time\]/{t=1; next} /^\[/{t=0} t && $1 ~ /^dt *$/ {gsub(/ /, "", $2); print $2}' "$CASE_FILE")
DT_PLUS=$(python3 -c "print(repr($DT * (1 + 1e-6)))")
hours() { python3 -c "print($1/3600)"; }

# NAME SECONDS [--set ...]: a settle from scratch into /tmp/prec_NAME, its log in $LOGS/prec_NAME.log
settle() {
  local name=$1 secs=$2; shift 2
  rm -rf "/tmp/prec_$name"
  timeout $(( secs + 120 )) "$ROOT/.deps/bin/claydem" run "$CASE_FILE" --out "/tmp/prec_$name" --backend cuda \
    --max-hours "$(hours "$secs")" "$@" > "$LOGS/prec_$name.log" 2>&1
  echo "prec $name ($*): exit $?"
}
summary() {
  grep -E "^\[settle\] (step|settled)" "$LOGS/prec_$1.log" | tail -2
  grep -E "stage loops|path|precision" "$LOGS/prec_$1.log" | tail -3
}

if [[ ${PREC_SPEED:-1} == 1 ]]; then
  settle double "${DOUBLE_SECONDS:-85}"
  summary double
  settle sphere "${SPEED_SECONDS:-30}" --set 'backend.cuda.path="sphere"'
  summary sphere
  settle mixed_speed "${SPEED_SECONDS:-30}" --set 'backend.cuda.precision="mixed"'
  summary mixed_speed
fi

# SOLO_SECONDS: mixed runs alone that long first, so that its early progress lines give its own speed.
acc=${ACC_SECONDS:-300} solo=${SOLO_SECONDS:-0}
settle mixed "$acc" --set 'backend.cuda.precision="mixed"' &
sleep "$solo"
settle double_dtplus $(( acc - solo )) --set "time.dt=$DT_PLUS" &
settle mixed_dtplus $(( acc - solo )) --set 'backend.cuda.precision="mixed"' --set "time.dt=$DT_PLUS" &
wait
for n in double_dtplus mixed mixed_dtplus; do echo "== $n"; summary "$n"; done
for n in double sphere mixed_speed double_dtplus mixed mixed_dtplus; do
  [[ -f /tmp/prec_$n/stages.csv ]] && cp "/tmp/prec_$n/stages.csv" "$LOGS/prec_${n}_stages.csv"
  [[ -f /tmp/prec_$n/fidelity.txt ]] && cp "/tmp/prec_$n/fidelity.txt" "$LOGS/prec_${n}_fidelity.log"
done
fold_out
