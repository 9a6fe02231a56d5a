#!/usr/bin/env bash
# Device time is scarce: build the GPU test and benchmark binaries HERE (nvcc needs no GPU; sm_90 + PTX) and
# carry them, so the device only runs them. Two halves:
#   scripts/gpu/prebuilt.sh pack          (here)  build-gpu-pack from a HEAD snapshot, binaries -> .deps/bin
#                                                 (REV=<commit or branch> packs that commit instead of HEAD)
#   scripts/gpu/prebuilt.sh run           (device, with carry [".deps/bin", ".deps/rt"]) bench + GPU tests
#   scripts/gpu/prebuilt.sh copy          (here) the binaries of an existing CUDA build dir (BUILD=build) instead
#   scripts/gpu/prebuilt.sh bundle        (here, after pack or copy) .deps/bin + .deps/rt as one tarball to carry
# The binaries are stripped and their shared libraries (less the C/C++ runtime) copied to .deps/rt, so the
# carried tree stays under the device's 64 MiB.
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
    git -C "$ROOT" archive "${REV:-HEAD}" | tar -x -C "$NEW"
    (cd "$NEW" && find . -type f) | while read -r f; do
      cmp -s "$NEW/$f" "$SNAP/$f" || { mkdir -p "$(dirname "$SNAP/$f")"; cp "$NEW/$f" "$SNAP/$f"; }
    done
    (cd "$SNAP" && find . -type f) | while read -r f; do [ -e "$NEW/$f" ] || rm -f "$SNAP/$f"; done
    rm -rf "$NEW"
    cmake -S "$ROOT/.deps/snap" -B "$ROOT/build-gpu-pack" -G Ninja -DCLAYDEM_ENABLE_CUDA=ON -DCMAKE_CUDA_ARCHITECTURES=90
    ninja -C "$ROOT/build-gpu-pack" -j"${JOBS:-2}" claydem_tests bench_gpu claydem
    mkdir -p "$ROOT/.deps/bin"
    "$0" copy BUILD="$ROOT/build-gpu-pack" ;;
  copy)
    set -e
    B=${BUILD:-$ROOT/build}
    [[ ${2:-} == BUILD=* ]] && B=${2#BUILD=}
    mkdir -p "$ROOT/.deps/bin"
    rm -rf "$ROOT/.deps/rt" && mkdir -p "$ROOT/.deps/rt"
    cp "$B/tests/claydem_tests" "$B/bench/bench_gpu" "$B/claydem" "$ROOT/.deps/bin/"
    strip "$ROOT/.deps/bin/claydem_tests" "$ROOT/.deps/bin/bench_gpu" "$ROOT/.deps/bin/claydem"
    for b in claydem_tests bench_gpu claydem; do ldd "$ROOT/.deps/bin/$b" | awk '/=> \// {print $3}'; done | sort -u |
      grep -vE "/(libc|libm|libstdc\+\+|libgcc_s|ld-linux-x86-64|libpthread|libdl|librt)\.so" |
      while read -r f; do cp -L "$f" "$ROOT/.deps/rt/"; done
    du -sh "$ROOT/.deps/bin" "$ROOT/.deps/rt" ;;
  bundle)
    # The binaries and their libraries as one xz tarball (~10 MB instead of ~59 unpacked, ~20 as gzip): with the
    # kept study runs the tracked tree is ~44 MiB, so only a compact bundle fits the device's 64 MiB beside it.
    # Carry [".deps/bundle"]; scripts/gpu/full_call.sh unpacks it (gpu_unbundle in carry_run.sh).
    set -e
    mkdir -p "$ROOT/.deps/bundle"
    rm -f "$ROOT/.deps/bundle/claydem_gpu.tar.gz"
    tar -C "$ROOT/.deps" -cf - bin rt | xz -9 -T2 > "$ROOT/.deps/bundle/claydem_gpu.tar.xz"
    du -sh "$ROOT/.deps/bundle/claydem_gpu.tar.xz" ;;
  run)
    LOGS=${OUT:-$ROOT/out/gpu}
    mkdir -p "$LOGS"
    export LD_LIBRARY_PATH=$ROOT/.deps/rt:$ROOT/.deps/bin:$ROOT/.deps/root/usr/lib/x86_64-linux-gnu:$ROOT/.deps/root/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}
    nvidia-smi -L
    "$ROOT/.deps/bin/bench_gpu" --csv "$LOGS/bench.csv" ${BENCH_ARGS:---cpu-steps 0} 2>&1 | tee "$LOGS/bench.log"
    CLAYDEM_REQUIRE_GPU=1 "$ROOT/.deps/bin/claydem_tests" --gtest_filter='GPU*' 2>&1 | tee "$LOGS/gpu_tests.log"
    exit "${PIPESTATUS[0]}" ;;
  *) echo "usage: $0 pack|copy|bundle|run"; exit 2 ;;
esac
