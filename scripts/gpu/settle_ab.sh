#!/usr/bin/env bash
# A reduced case's settle from scratch, SETTLE_SECONDS of wall time each, by these binaries once per SETTLE_SETS entry
# (`;`-separated `--set` assignments, an empty entry for the defaults) and, with FALLBACK_BUNDLE, by an earlier
# bin/claydem, one after the other on the same card (session 21: the rebuild share of the early settle). The forces do
# not depend on the list skin, so the runs follow the same trajectory: the steps each reached in the same time, and
# their run.log ledgers (rebuilds, skin), are the comparison. Carry [".deps/bundle"] (and the fallback's folder).
#   SETTLE_SETS=';backend.cuda.skin="cost"' CASE=B SETTLE_SECONDS=45 bash scripts/gpu/settle_ab.sh
# The adaptive skin follows measured host time, so two runs of one trajectory take different skins and their step
# rates spread by about 5 % (session 25) to 10 % (session 27, one card); to compare binaries, fix the skin in both:
#   FALLBACK_BUNDLE=.deps/bundle_old/claydem_gpu.tar.xz OLD_SET='backend.cuda.skin="case"' \
#   SETTLE_SETS='backend.cuda.skin="case"' bash scripts/gpu/settle_ab.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
export ROOT
source "$ROOT/scripts/gpu/carry_run.sh"
gpu_unbundle
LOGS=${OUT:-$ROOT/out/gpu}
mkdir -p "$LOGS"
export LD_LIBRARY_PATH=$ROOT/.deps/rt:$ROOT/.deps/bin:${LD_LIBRARY_PATH:-}
runs=()
if [[ -n ${FALLBACK_BUNDLE:-} ]]; then
  rm -rf /tmp/settle_bin_old && mkdir -p /tmp/settle_bin_old && tar -C /tmp/settle_bin_old -xf "$ROOT/$FALLBACK_BUNDLE" && runs+=(old)
fi
IFS=';' read -r -a sets <<< "${SETTLE_SETS:-}"
(( ${#sets[@]} )) || sets=("")
for k in "${!sets[@]}"; do runs+=("new$k"); done
secs=${SETTLE_SECONDS:-45}
nvidia-smi -L
for which in "${runs[@]}"; do
  bin=$ROOT/.deps/bin; [[ $which == old ]] && bin=/tmp/settle_bin_old/bin  # (not /tmp/settle_old: that is the old run's directory)
  set_args=(); [[ $which == new* && -n ${sets[${which#new}]} ]] && set_args=(--set "${sets[${which#new}]}")
  [[ $which == old && -n ${OLD_SET:-} ]] && set_args=(--set "$OLD_SET")  # e.g. the same fixed skin as the new runs
  rm -rf "/tmp/settle_$which"
  timeout $(( secs + 120 )) "$bin/claydem" run "$ROOT/cases/reduced/${CASE:-B}.toml" --out "/tmp/settle_$which" --backend cuda \
    --max-hours "$(python3 -c "print($secs/3600)")" "${set_args[@]}" > "$LOGS/settle_$which.log" 2>&1
  echo "settle $which ($bin ${set_args[*]}): exit $?"
  grep -E "^\[settle\] (step|settled)|advance \(all\)|batches \(|on the GPU|captures|rebuilds \(|skin changes|each: |look-ahead|prunes \(|stage loops" "$LOGS/settle_$which.log" | tail -16
done
