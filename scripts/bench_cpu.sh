#!/usr/bin/env bash
# CPU throughput benchmark of issue 2 (see bench/README.md): builds build-bench (Release, no CUDA), runs
# bench_cpu on the dense and dilute configurations with 1 and 2 threads, and, when LAMMPS is installed
# (Debian package lammps: `lmp`), runs the same dense work in LAMMPS on 2 MPI ranks for comparison.
#
#   scripts/bench_cpu.sh [--steps N] [--repeat R] [--no-lammps] [--lammps-steps N] [-- extra bench_cpu options]
#
# Output: the markdown tables on stdout; the configurations and LAMMPS inputs/logs under build-bench/bench_out.
set -euo pipefail
cd "$(dirname "$0")/.."

steps=1000
repeat=3
lammps=1
lammps_steps=100
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --steps) steps="$2"; shift 2 ;;
    --repeat) repeat="$2"; shift 2 ;;
    --no-lammps) lammps=0; shift ;;
    --lammps-steps) lammps_steps="$2"; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    *) echo "bench_cpu.sh: unknown option $1" >&2; exit 2 ;;
  esac
done

cmake -S . -B build-bench -G Ninja -DCLAYDEM_ENABLE_CUDA=OFF > /dev/null
ninja -C build-bench -j2 bench_cpu > /dev/null
out=build-bench/bench_out
mkdir -p "$out"

echo "## Machine"
echo
lscpu | grep -E "Model name|^CPU\(s\)|Thread\(s\) per core|L2 cache|L3 cache" | sed 's/^/    /'
echo "    load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
echo

echo "## claydem bench_cpu (random initial velocities)"
echo
./build-bench/bench/bench_cpu --steps "$steps" --repeat "$repeat" --write-config "$out" "${extra[@]}"
echo

if [[ $lammps == 1 ]] && command -v lmp > /dev/null; then
  echo "## Same dense work from rest: claydem vs LAMMPS (fix rigid/small + pair_style table), 2 cores"
  echo
  ./build-bench/bench/bench_cpu --config dense --drift-steps 0 --steps "$lammps_steps" --repeat "$repeat" \
    "${extra[@]}" | grep -E "^\| (config|---|dense)" | head -4
  python3 scripts/lammps_inputs.py "$out" --config dense --steps "$lammps_steps" > /dev/null
  for np in 1 2; do
    (cd "$out" && mpirun --allow-run-as-root --oversubscribe -np "$np" lmp -in dense.in -log "dense_np$np.log" > /dev/null)
    echo
    echo "LAMMPS, $np MPI rank(s): $(grep -E '^Loop time' "$out/dense_np$np.log")"
    grep -E "timesteps/s" "$out/dense_np$np.log" | sed 's/^/    /'
    grep -E "^(Pair|Neigh|Comm|Modify|Other) " "$out/dense_np$np.log" | sed 's/^/    /'
  done
fi
