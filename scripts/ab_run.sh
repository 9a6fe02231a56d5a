#!/usr/bin/env bash
# Two claydem binaries on the same work, in turn: each continues the same saved state (a run directory's stage
# end) for SECONDS of wall time on one thread, ROUNDS times; prints the steps each made and its pair-force time per
# step, and the largest relative difference of kinetic energy at the steps both reached (same physics?).
# Used for the host exp (docs: README "CPU throughput"):
#   git worktree add /tmp/old ad5864b~1 && cmake -S /tmp/old -B /tmp/oldbuild -G Ninja -DCLAYDEM_ENABLE_CUDA=OFF && ninja -C /tmp/oldbuild claydem
#   SIZE_LETTER=B SIZE_SEED=11 bash scripts/ab_run.sh /tmp/oldbuild/claydem build/claydem runs/reduced/rq_B_s11:settle 60
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
A=${1:?binary A} B=${2:?binary B} FROM=${3:?RUN_DIR:POINT} SECS=${4:-60}
source "$ROOT/scripts/gpu/carry_run.sh"
size_variant "${SIZE_LETTER:-B}" "${SIZE_SEED:-11}"  # the reduced run's keys (SIZE=paper for full size)
hours=$(python3 -c "print($SECS/3600)")
for round in $(seq "${ROUNDS:-2}"); do
  for which in A B; do
    bin=$A; [[ $which == B ]] && bin=$B
    out=/tmp/ab_${which}_$round
    rm -rf "$out"
    "$bin" run "$ROOT/cases/ci/${SIZE_LETTER:-B}.toml" --from "$FROM" --out "$out" --threads 1 --max-hours "$hours" \
      "${size_args[@]}" > "$out.log" 2>&1
    steps=$(grep -oE "^  [0-9]+ steps" "$out.log" | tail -1 | tr -dc 0-9)
    pair=$(grep -E "^  pair forces" "$out.log" | tail -1 | awk '{print $(NF-2)}')
    python3 -c "print(f'round $round $which: {$steps} steps in $SECS s, pair forces {1e3*$pair/max($steps,1):.3f} ms/step')"
  done
  python3 - "/tmp/ab_A_$round/series.csv" "/tmp/ab_B_$round/series.csv" <<'PY'
import csv, sys
def ke(p): return {int(r["step"]): float(r["kinetic_energy_fJ"]) for r in csv.DictReader(l for l in open(p) if not l.startswith("#"))}
a, b = ke(sys.argv[1]), ke(sys.argv[2])
common = sorted(set(a) & set(b))
worst = max((abs(a[s] - b[s]) / max(abs(a[s]), 1e-300) for s in common), default=float("nan"))
print(f"  kinetic energy at {len(common)} common steps (to {common[-1] if common else '-'}): largest relative difference {worst:.2e}")
PY
done
