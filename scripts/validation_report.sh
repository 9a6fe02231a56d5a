#!/usr/bin/env bash
# docs/validation.md and its pictures (docs/validation/) from issue 12's run directories, in one command.
# A run missing under runs/ is first copied from its kept copy in bench/study_runs (a clean checkout has only
# those); a run without analyses is analysed (`claydem analyze`, through the report's --analyze).
#   bash scripts/validation_report.sh                 # regenerate docs/validation.md and docs/validation/*.png
#   bash scripts/validation_report.sh --check         # into a temporary folder, from the kept copies only; exit 1
#                                                     # when its claim and run tables differ from docs/validation.md
# CLAYDEM=path/to/claydem (default build/claydem) runs the analyses.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
CLAYDEM=${CLAYDEM:-$ROOT/build/claydem}
PY=${PYTHON:-/usr/bin/python3}
# The report's runs: one per case, size and seed (the first seed of a case makes its claims rows).
RUNS=(validation/ci_A validation/ci_B validation/ci_C validation/ci_D validation/ci_E validation/ci_F
      reduced_gpu/rq_A_s11 reduced_gpu/rq_A_s12 reduced_gpu/rq_B_s11 reduced_gpu/rq_B_s12 reduced_gpu/rq_C_s11
      reduced_gpu/rq_D_s11 reduced_gpu/rq_E_s11 reduced_gpu/rq_F_s11 paper_gpu/pq_B_s11 paper_gpu/pq_D_s11)
kept_of() {  # runs/validation/ci_A is kept as bench/study_runs/validation_ci/ci_A, the others under the same name
  local r=$1
  [[ $r == validation/* ]] && r=validation_ci/${r#validation/}
  echo "$ROOT/bench/study_runs/$r"
}
[[ -x $CLAYDEM ]] || { echo "validation_report.sh: no claydem at $CLAYDEM (build it, or set CLAYDEM)" >&2; exit 2; }

if [[ ${1:-} == --check ]]; then
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  args=()
  for r in "${RUNS[@]}"; do
    mkdir -p "$tmp/runs/$(dirname "$r")"
    cp -r "$(kept_of "$r")" "$tmp/runs/$r"
    args+=("$tmp/runs/$r")
  done
  "$PY" "$ROOT/scripts/validation_report.py" "${args[@]}" --analyze --claydem "$CLAYDEM" --out "$tmp/pics" \
    --md "$tmp/validation.md" --preamble "$ROOT/docs/validation/preamble.md" > /dev/null
  # The tables, with each run's path reduced to its name (the check's copies live elsewhere).
  tables() { sed -E 's#`[^`]*/(ci_[A-F]|rq_[A-F]_s[0-9]+|pq_[A-F]_s[0-9]+)`#`\1`#g; s#`(ci_[A-F]|rq_[A-F]_s[0-9]+|pq_[A-F]_s[0-9]+)`#`\1`#g' "$1" | grep '^| '; }
  if diff <(tables "$tmp/validation.md") <(tables "$ROOT/docs/validation.md"); then
    echo "validation_report.sh --check: docs/validation.md is what the kept runs give ($(tables "$tmp/validation.md" | wc -l) table rows)"
  else
    echo "validation_report.sh --check: docs/validation.md differs from the report of the kept runs (lines above:" \
         "< the kept runs, > the committed page); rerun bash scripts/validation_report.sh" >&2
    exit 1
  fi
  exit 0
fi

args=()
for r in "${RUNS[@]}"; do
  if [[ ! -d $ROOT/runs/$r ]]; then
    mkdir -p "$ROOT/runs/$(dirname "$r")"
    cp -r "$(kept_of "$r")" "$ROOT/runs/$r"
    echo "copied $(kept_of "$r") -> runs/$r"
  fi
  args+=("runs/$r")
done
cd "$ROOT"
"$PY" scripts/validation_report.py "${args[@]}" --analyze --claydem "$CLAYDEM" --out docs/validation \
  --md docs/validation.md --preamble docs/validation/preamble.md \
  --command "bash scripts/validation_report.sh   # = scripts/validation_report.py ${args[*]} --analyze --preamble docs/validation/preamble.md"
