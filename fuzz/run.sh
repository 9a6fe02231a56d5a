#!/usr/bin/env bash
# A short fuzz pass: builds the targets (fuzz/build.sh) and runs each for SECONDS (default 30) from the
# committed corpus (fuzz/corpus/<target>, read only: new inputs go to a scratch folder). Exits non-zero on the
# first finding, whose input is left in fuzz/build/findings/. Usage: bash fuzz/run.sh [SECONDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
seconds="${1:-30}"
bash "$here/build.sh"
mkdir -p "$here/build/findings"
for t in case_reader csv_readers checkpoint; do
  scratch="$(mktemp -d)"
  echo "fuzz_$t: ${seconds} s"
  "$here/build/fuzz_$t" -max_total_time="$seconds" -max_len=8192 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$here/build/findings/$t-" "$scratch" "$here/corpus/$t" 2>&1 |
    grep -E "stat::number_of_executed_units|DONE|ERROR|SUMMARY" || true
  rm -rf "$scratch"
  if ls "$here/build/findings/$t-"* >/dev/null 2>&1; then
    echo "fuzz_$t: finding(s) in $here/build/findings/" >&2
    exit 1
  fi
done
echo "fuzz pass: no findings"
