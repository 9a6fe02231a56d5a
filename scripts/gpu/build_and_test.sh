#!/usr/bin/env bash
# Builds claydem with CUDA on a GPU machine without Debian -dev packages (dependencies from .deps/root, see
# fetch_deps.sh), runs the GPU tests with CLAYDEM_REQUIRE_GPU=1 (a skip is a failure), then the benchmark.
# Logs go to $OUT (the device tool's output folder) or out/gpu.
#
#   scripts/gpu/build_and_test.sh [configure|build|test|all]     (default all)
# Environment: BUILD_DIR (default build-gpu), JOBS, NINJA_TARGETS, BENCH_ARGS (extra bench_gpu arguments),
#   SIMULATE_BARE=1 ignores /usr prefixes when configuring, to check on a developer machine that everything
#   really comes from .deps.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
DEPS=${CLAYDEM_DEPS:-$ROOT/.deps/root}
BUILD=${BUILD_DIR:-$ROOT/build-gpu}
LOGS=${OUT:-$ROOT/out/gpu}
JOBS=${JOBS:-$(nproc)}
WHAT=${1:-all}
L=$DEPS/usr/lib/x86_64-linux-gnu
RUNLIBS=$L:$DEPS/lib/x86_64-linux-gnu
mkdir -p "$LOGS"
[ -d "$L" ] || { echo "build_and_test: $L missing: run scripts/gpu/fetch_deps.sh and carry .deps/root"; exit 1; }
export PATH=/usr/local/cuda/bin:$PATH

step() { echo "== $(date -u +%H:%M:%S) $*"; }

configure() {
  step configure
  { nvidia-smi || true; nvcc --version; cmake --version | head -1; ldd --version | head -1; head -2 /etc/os-release; } \
    > "$LOGS/env.txt" 2>&1
  local extra=()
  [ "${SIMULATE_BARE:-0}" = 1 ] && extra+=(-DCMAKE_SYSTEM_IGNORE_PREFIX_PATH=/usr)
  cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCLAYDEM_ENABLE_CUDA=ON \
    -DCMAKE_CUDA_ARCHITECTURES=90 \
    -DCMAKE_PREFIX_PATH="$DEPS/usr;$L/cmake;$DEPS/usr/share/eigen3/cmake;$DEPS/usr/share/cmake" \
    -DHDF5_ROOT="$L/hdf5/serial" -DHDF5_PREFER_PARALLEL=OFF \
    -DCMAKE_EXE_LINKER_FLAGS="-Wl,-rpath-link,$RUNLIBS -Wl,-rpath,$RUNLIBS" "${extra[@]}" 2>&1 | tee "$LOGS/configure.log"
  local rc=${PIPESTATUS[0]}
  grep -E "HDF5|Eigen|fmt|GTest|CLI11|TOML" "$BUILD/CMakeCache.txt" | grep -E "_DIR|LIBRAR|INCLUDE" | grep -v "NOTFOUND" \
    >> "$LOGS/configure.log" 2>/dev/null
  return $rc
}

build() {
  step build
  # Only what the GPU run needs (tests, their claydem binary, the benchmark): device time is scarce.
  ninja -C "$BUILD" -j"$JOBS" ${NINJA_TARGETS:-claydem claydem_tests bench_gpu} 2>&1 | tail -40 | tee "$LOGS/build.log"
  return ${PIPESTATUS[0]}
}

run_tests() {
  step "GPU tests"
  export LD_LIBRARY_PATH=$RUNLIBS:${LD_LIBRARY_PATH:-}
  CLAYDEM_REQUIRE_GPU=1 "$BUILD/claydem_tests" --gtest_filter='GPU*' 2>&1 | tee "$LOGS/gpu_tests.log"
  local rc=${PIPESTATUS[0]}
  step "benchmark"
  "$BUILD/bench_gpu" --csv "$LOGS/bench.csv" ${BENCH_ARGS:-} 2>&1 | tee "$LOGS/bench.log"
  local rb=${PIPESTATUS[0]}
  [ $rc -eq 0 ] && [ $rb -eq 0 ]
}

case $WHAT in
  configure) configure ;;
  build) configure && build ;;
  test) run_tests ;;
  all) configure && build && run_tests ;;
  *) echo "usage: $0 [configure|build|test|all]"; exit 2 ;;
esac
