#!/usr/bin/env bash
# A reduced case's settle from scratch, SETTLE_SECONDS of wall time each, by an earlier bin/claydem (FALLBACK_BUNDLE)
# and by these binaries, one after the other on the same card (session 21: the rebuild share of the early settle).
# The forces do not depend on the list skin, so both runs follow the same trajectory: the steps each reached in the
# same time, and their run.log ledgers (rebuilds, skin), are the comparison. Carry [".deps/bundle", "<bundle's folder>"].
#   FALLBACK_BUNDLE=.deps/bundle_v19/claydem_gpu.tar.xz CASE=B SETTLE_SECONDS=45 bash scripts/gpu/settle_ab.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
export ROOT
source "$ROOT/scripts/gpu/carry_run.sh"
gpu_unbundle
LOGS=${OUT:-$ROOT/out/gpu}
mkdir -p "$LOGS"
export LD_LIBRARY_PATH=$ROOT/.deps/rt:$ROOT/.deps/bin:${LD_LIBRARY_PATH:-}
rm -rf /tmp/settle_old && mkdir -p /tmp/settle_old && tar -C /tmp/settle_old -xf "$ROOT/${FALLBACK_BUNDLE:?an earlier bin/claydem tarball}"
secs=${SETTLE_SECONDS:-45}
nvidia-smi -L
for which in old new; do
  bin=$ROOT/.deps/bin; [[ $which == old ]] && bin=/tmp/settle_old/bin
  rm -rf "/tmp/settle_$which"
  timeout $(( secs + 120 )) "$bin/claydem" run "$ROOT/cases/reduced/${CASE:-B}.toml" --out "/tmp/settle_$which" --backend cuda \
    --max-hours "$(python3 -c "print($secs/3600)")" > "$LOGS/settle_$which.log" 2>&1
  echo "settle $which ($bin): exit $?"
  grep -E "^\[settle\] step|advance \(all\)|batches \(|on the GPU|captures|rebuilds \(|each: |look-ahead|prunes \(" "$LOGS/settle_$which.log" | tail -12
done
