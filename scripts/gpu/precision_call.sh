#!/usr/bin/env bash
# Issue 11's precision mode on the GPU: reduced B's settle from scratch in double (the rigid path, the default) and
# in mixed precision (float distance and law; it runs the sphere path), with the step x(1 + 1e-6) of each as the
# yardstick of the settle's own chaos (the same sample, a perturbed trajectory). Carry [".deps/bundle"].
# The accuracy half (what session 27 ran): mixed, mixed x(1 + 1e-6) and double x(1 + 1e-6) side by side (sharing
# the GPU, so no speed figure), each to the settle's end or ACC_SECONDS; SOLO_SECONDS gives mixed that long alone
# first. The double baseline at the case's step and each mode's speed come from settle_ab.sh, one run at a time on
# the same card (e.g. SETTLE_SETS='backend.cuda.precision="mixed"' SETTLE_SECONDS=225 bash scripts/gpu/settle_ab.sh).
#   ACC_SECONDS=210 SOLO_SECONDS=40 CASE=B bash scripts/gpu/precision_call.sh    (or PARTS=prec in device_call.sh)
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

# SOLO_SECONDS: mixed runs alone that long first, so that its early progress lines give its own speed.
acc=${ACC_SECONDS:-300} solo=${SOLO_SECONDS:-0}
settle mixed "$acc" --set 'backend.cuda.precision="mixed"' &
sleep "$solo"
settle double_dtplus $(( acc - solo )) --set "time.dt=$DT_PLUS" &
settle mixed_dtplus $(( acc - solo )) --set 'backend.cuda.precision="mixed"' --set "time.dt=$DT_PLUS" &
wait
for n in double_dtplus mixed mixed_dtplus; do
  echo "== $n"; summary "$n"
  [[ -f /tmp/prec_$n/stages.csv ]] && cp "/tmp/prec_$n/stages.csv" "$LOGS/prec_${n}_stages.csv"
  [[ -f /tmp/prec_$n/fidelity.txt ]] && cp "/tmp/prec_$n/fidelity.txt" "$LOGS/prec_${n}_fidelity.log"
done
fold_out
