#!/usr/bin/env bash
# A paper-size run on the device that may span several calls: runs `claydem run CASE --backend cuda` for
# SECONDS, resuming from runs/carry/<name>.tar.gz when that was carried, and packs the run directory back under
# $OUT as <name>.tar.gz (series, stages, checkpoint, fidelity; snapshots left out when the pack would exceed
# 15 MB). Carry [".deps/bin", ".deps/rt", "runs/carry"] and put the returned tarball into runs/carry/ here.
#   CASE=cases/paper/B.toml SECONDS_=540 scripts/gpu/paper_run.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
LOGS=${OUT:-$ROOT/out/gpu}
mkdir -p "$LOGS"
export LD_LIBRARY_PATH=$ROOT/.deps/rt:$ROOT/.deps/bin:${LD_LIBRARY_PATH:-}
CASE=${CASE:-cases/paper/B.toml}
NAME=${NAME:-$(basename "$CASE" .toml)_paper}
RUN=/tmp/$NAME
SECS=${SECONDS_:-540}
source "$ROOT/scripts/gpu/carry_run.sh"
nvidia-smi -L
read -ra args <<< "$(carry_unpack "$NAME")"
(( ${#args[@]} )) && echo "resuming $RUN"
t0=$(date +%s)
"$ROOT/.deps/bin/claydem" run "$ROOT/$CASE" --out "$RUN" --backend cuda \
  --max-hours "$(python3 -c "print($SECS/3600)")" "${args[@]}" > "$LOGS/$NAME.log" 2>&1
rc=$?
echo "claydem exit $rc after $(( $(date +%s) - t0 )) s (75 = stopped, resumable)"
tail -15 "$LOGS/$NAME.log"
carry_pack "$NAME" "$LOGS"
ls -la "$LOGS"
