#!/usr/bin/env bash
# A short fuzz pass (CI runs it, .ci/run): builds the targets (fuzz/build.sh) and runs each for SECONDS
# (default 30) from the kept corpus (fuzz/corpus/<target>, read only: new inputs go to a scratch folder).
# Fails on the first finding (crash, sanitizer report, accepted-but-invalid input, an input slower than 10 s,
# more than 2 GB), whose input is left in fuzz/build/findings/; also fails if a target does not run at all.
# Prints each target's executions and coverage (libFuzzer's cov: edges, ft: features).
# Usage: bash fuzz/run.sh [SECONDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
seconds="${1:-30}"
# CLAYDEM_FUZZ_PREBUILT=1: use the targets already in fuzz/build/ (when re-running by hand).
[[ -n "${CLAYDEM_FUZZ_PREBUILT:-}" ]] || bash "$here/build.sh"
findings="$here/build/findings"
rm -rf "$findings" && mkdir -p "$findings"
for t in case_reader csv_readers checkpoint; do
  scratch="$(mktemp -d)"
  log="$here/build/fuzz_$t.log"
  rc=0
  "$here/build/fuzz_$t" -max_total_time="$seconds" -max_len=8192 -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$findings/$t-" "$scratch" "$here/corpus/$t" >"$log" 2>&1 || rc=$?
  rm -rf "$scratch"
  grep -E "INITED|DONE|stat::number_of_executed_units|ERROR|SUMMARY" "$log" | sed "s/^/fuzz_$t: /" || true
  if ((rc != 0)) || ls "$findings/$t-"* >/dev/null 2>&1 || ! grep -q "^Done " "$log"; then
    echo "fuzz_$t: FAILED (exit $rc); log $log, input(s) in $findings/:" >&2
    tail -n 40 "$log" >&2
    exit 1
  fi
done
echo "fuzz pass: no findings"
