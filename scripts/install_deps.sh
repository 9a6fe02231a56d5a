#!/usr/bin/env bash
# Installs what claydem builds and runs with on Debian 12 (bookworm). Idempotent; needs root (or sudo).
# Optional, not installed here: python3-paraview (the ctest XdmfSeries.ParaView check skips without it).
# CLAYDEM_WITH_HIP=1 also installs hipcc and librocprim-dev (the HIP compile check of the GPU sources, which
# .ci/run runs when hipcc is present): 29 packages, 103 MB of archives, 658 MB on disk, 1 min 36 s to install on
# the project machine (measured with `time apt-get install -y hipcc librocprim-dev`, 2026-12-15); off by default.
set -euo pipefail
pkgs=(cmake ninja-build g++ libeigen3-dev libhdf5-dev libtomlplusplus-dev libcli11-dev libfmt-dev
      libspdlog-dev nlohmann-json3-dev pybind11-dev python3-dev
      libgtest-dev libbenchmark-dev python3-numpy python3-matplotlib python3-h5py
      clang libclang-rt-14-dev)  # clang and its libFuzzer runtime: the fuzz pass of .ci/run
if [[ "${CLAYDEM_WITH_HIP:-0}" == 1 ]]; then pkgs+=(hipcc librocprim-dev); fi
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if ((${#missing[@]})); then
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
echo "claydem dependencies present: ${pkgs[*]}"
