#!/usr/bin/env bash
# Device time is scarce: build the GPU test and benchmark binaries HERE (nvcc needs no GPU; sm_90 + PTX) and
# carry them, so the device only runs them. Two halves:
#   scripts/gpu/prebuilt.sh pack          (here)  build-gpu-pack from a HEAD snapshot, binaries -> .deps/bin
#   scripts/gpu/prebuilt.sh run           (device, with carry [".deps/root", ".deps/bin"]) bench + GPU tests
# The snapshot keeps others' uncommitted edits out of the binaries. Runtime libraries come from .deps/root
# (Debian 12 HDF5 and friends, see fetch_deps.sh) plus the toolkit's libcudart and libgomp copied here.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
case ${1:-} in
  pack)
    set -e
    # Refresh the snapshot file by file, so unchanged files keep their times and ninja rebuilds only what changed.
    SNAP=$ROOT/.deps/snap NEW=$ROOT/.deps/snap.new
    rm -rf "$NEW" && mkdir -p "$NEW" "$SNAP"
    git -C "$ROOT" archive HEAD | tar -x -C "$NEW"
    (cd "$NEW" && find . -type f) | while read -r f; do
      cmp -s "$NEW/$f" "$SNAP/$f" || { mkdir -p "$(dirname "$SNAP/$f")"; cp "$NEW/$f" "$SNAP/$f"; }
    done
    (cd "$SNAP" && find . -type f) | while read -r f; do [ -e "$NEW/$f" ] || rm -f "$SNAP/$f"; done
    rm -rf "$NEW"
    cmake -S "$ROOT/.deps/snap" -B "$ROOT/build-gpu-pack" -G Ninja -DCLAYDEM_ENABLE_CUDA=ON -DCMAKE_CUDA_ARCHITECTURES=90
    ninja -C "$ROOT/build-gpu-pack" -j"${JOBS:-2}" claydem_tests bench_gpu claydem
    mkdir -p "$ROOT/.deps/bin"
    cp "$ROOT/build-gpu-pack/tests/claydem_tests" "$ROOT/build-gpu-pack/bench/bench_gpu" "$ROOT/build-gpu-pack/claydem" \
       "$ROOT/.deps/bin/"
    cp -L "$(ldd "$ROOT/.deps/bin/bench_gpu" | awk '/libcudart/ {print $3}')" \
          "$(ldd "$ROOT/.deps/bin/bench_gpu" | awk '/libgomp/ {print $3}')" "$ROOT/.deps/bin/"
    du -sh "$ROOT/.deps/bin" ;;
  run)
    LOGS=${OUT:-$ROOT/out/gpu}
    mkdir -p "$LOGS"
    export LD_LIBRARY_PATH=$ROOT/.deps/bin:$ROOT/.deps/root/usr/lib/x86_64-linux-gnu:$ROOT/.deps/root/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}
    nvidia-smi -L
    "$ROOT/.deps/bin/bench_gpu" --csv "$LOGS/bench.csv" ${BENCH_ARGS:---cpu-steps 0} 2>&1 | tee "$LOGS/bench.log"
    CLAYDEM_REQUIRE_GPU=1 "$ROOT/.deps/bin/claydem_tests" --gtest_filter='GPU*' 2>&1 | tee "$LOGS/gpu_tests.log"
    exit "${PIPESTATUS[0]}" ;;
  *) echo "usage: $0 pack|run"; exit 2 ;;
esac
