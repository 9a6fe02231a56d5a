#!/usr/bin/env bash
# The CPU comparison of issue 10, side by side: claydem's OpenMP backend and LAMMPS on the same work, a
# bench_cpu configuration (dense: stacks at gap 0.002 um, solid fraction 0.40, periodic; dilute: random
# platelets at solid fraction 0.06, most touching nothing) written by claydem
# (`bench_cpu --write-config`) and turned into a LAMMPS input by scripts/lammps_inputs.py (one atom per sphere of
# the same template, pair_style table of claydem's law, rigid bodies, same skin and time step), both from rest.
# The two codes run alternately, R rounds of (claydem 1 thread, LAMMPS 1 rank, claydem 2 threads, LAMMPS 2
# ranks), so a load change on this shared machine hits both; per code and core count the best round counts.
#
#   scripts/bench_vs_lammps.sh [--config dense|dilute] [--steps N] [--rounds R] [--fix rigid|rigid/small] [--out DIR]
#
# Needs LAMMPS (Debian package lammps: lmp, mpirun). Prints a markdown table of steps/s and the ratio.
set -euo pipefail
cd "$(dirname "$0")/.."

config=dense
steps=200
rounds=3
fix=rigid
out=build-bench/vs_lammps
while [[ $# -gt 0 ]]; do
  case "$1" in
    --config) config="$2"; shift 2
      [[ $config == dense || $config == dilute ]] || { echo "bench_vs_lammps.sh: --config must be dense or dilute, got '$config'" >&2; exit 2; } ;;
    --steps) steps="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --fix) fix="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    *) echo "bench_vs_lammps.sh: unknown option $1 (allowed: --config dense|dilute, --steps N, --rounds R, --fix rigid|rigid/small, --out DIR)" >&2
       exit 2 ;;
  esac
done
command -v lmp > /dev/null || { echo "bench_vs_lammps.sh: LAMMPS (lmp) not found: apt-get install lammps" >&2; exit 2; }

cmake -S . -B build-bench -G Ninja -DCLAYDEM_ENABLE_CUDA=OFF > /dev/null
ninja -C build-bench -j2 bench_cpu > /dev/null
mkdir -p "$out"
./build-bench/bench/bench_cpu --config "$config" --write-config "$out" --no-run > /dev/null
python3 scripts/lammps_inputs.py "$out" --config "$config" --steps "$steps" --fix "$fix" > /dev/null

claydem_rate() {  # threads -> steps/s of the timed steps
  ./build-bench/bench/bench_cpu --poses "$out/${config}_poses.csv" --template "$out/template.csv" --drift-steps 0 \
    --threads "$1" --steps "$steps" --repeat 1 2> /dev/null | awk -F'|' -v tag="${config}_poses" '$2 ~ tag {gsub(/ /, "", $6); print $6; exit}'
}
lammps_rate() {  # ranks -> steps/s of the run (Loop time: the timed steps, setup excluded)
  (cd "$out" && mpirun --allow-run-as-root --oversubscribe -np "$1" lmp -in "$config.in" -log "lammps_np$1.log" > /dev/null)
  awk '/^Loop time of/ {print $9 / $4}' "$out/lammps_np$1.log"
}
best() { printf '%s\n' "$@" | sort -g | tail -1; }

declare -A runs
for ((r = 1; r <= rounds; ++r)); do
  for n in 1 2; do
    runs[c$n]+="$(claydem_rate "$n") "
    runs[l$n]+="$(lammps_rate "$n") "
  done
  echo "round $r: claydem ${runs[c1]}/ ${runs[c2]}; LAMMPS ${runs[l1]}/ ${runs[l2]} (1 / 2 cores)" >&2
done

echo "## claydem vs LAMMPS, $config configuration, $steps steps from rest, best of $rounds alternating rounds"
echo
echo "- machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) CPUs; load average at the end $(cut -d' ' -f1-3 /proc/loadavg)"
echo "- LAMMPS: $(lmp -h | sed -n 2p | sed 's/^ *//'), fix $fix, pair_style table, MPI ranks; claydem: OpenMP threads"
echo
echo "| cores | claydem steps/s (rounds) | LAMMPS steps/s (rounds) | ratio (best / best) | ratio per round (median) |"
echo "|---|---|---|---|---|"
for n in 1 2; do
  # shellcheck disable=SC2086
  c=$(best ${runs[c$n]}); l=$(best ${runs[l$n]})
  per_round=$(paste -d' ' <(printf '%s\n' ${runs[c$n]}) <(printf '%s\n' ${runs[l$n]}) | awk '{printf "%.2f\n", $1 / $2}')
  median=$(printf '%s\n' $per_round | sort -g | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}')
  echo "| $n | $c (${runs[c$n]% }) | $(printf '%.1f' "$l") (${runs[l$n]% }) | $(awk -v c="$c" -v l="$l" 'BEGIN {printf "%.2f", c / l}') | $(echo $per_round) ($median) |"
done
