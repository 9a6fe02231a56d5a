#!/usr/bin/env bash
# Installs what claydem builds and runs with on Debian 12 (bookworm). Idempotent; needs root (or sudo).
# CLAYDEM_WITH_PARAVIEW=1 (set by .ci/run) also tries python3-paraview, so ctest XdmfSeries.ParaView opens run.xdmf
# with ParaView's own reader (5.11 on bookworm: 35 packages, 148 MB of archives, 826 MB on disk; it was done within 3 min here, not timed closer);
# a failed ParaView install is reported and the check then skips, it does not stop the install.
# CLAYDEM_WITH_HIP=1 also installs hipcc and librocprim-dev (the HIP compile check of the GPU sources, which
# .ci/run runs when hipcc is present): 29 packages, 103 MB of archives, 658 MB on disk, 1 min 36 s to install on
# the project machine (measured with `time apt-get install -y hipcc librocprim-dev`, 2026-12-15); off by default.
set -euo pipefail
pkgs=(cmake ninja-build g++ libeigen3-dev libhdf5-dev libtomlplusplus-dev libcli11-dev libfmt-dev
      libspdlog-dev nlohmann-json3-dev pybind11-dev python3-dev
      libgtest-dev libbenchmark-dev python3-numpy python3-matplotlib python3-h5py
      clang libclang-rt-14-dev)  # clang and its libFuzzer runtime: the fuzz pass of .ci/run
if [[ "${CLAYDEM_WITH_HIP:-0}" == 1 ]]; then pkgs+=(hipcc librocprim-dev); fi
SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if ((${#missing[@]})); then
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
echo "claydem dependencies present: ${pkgs[*]}"
if [[ "${CLAYDEM_WITH_PARAVIEW:-0}" == 1 ]] && ! dpkg -s python3-paraview >/dev/null 2>&1; then
  if DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends paraview python3-paraview; then
    echo "python3-paraview installed: ctest XdmfSeries.ParaView runs ParaView's XDMF reader"
  else
    echo "python3-paraview could not be installed: ctest XdmfSeries.ParaView will skip"
  fi
fi
