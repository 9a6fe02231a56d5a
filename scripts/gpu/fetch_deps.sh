#!/usr/bin/env bash
# Fetches the Debian 12 packages claydem needs to build on a bare GPU machine (no -dev packages there) and
# unpacks them into .deps/root (ignored by git, carried to the device: keep it under ~40 MB).
# Run on a Debian 12 machine with apt: scripts/gpu/fetch_deps.sh
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
DEPS=$ROOT/.deps
mkdir -p "$DEPS/debs"
cd "$DEPS/debs"
# Build-time: headers, CMake configs, static GoogleTest. Run-time: libhdf5 and what it links (curl and
# its TLS/LDAP/SSH stack), libfmt, libspdlog (nlohmann-json is header-only).
apt-get download libhdf5-dev libhdf5-103-1 libsz2 libaec0 libaec-dev libtomlplusplus-dev libtomlplusplus3 \
  libcli11-dev libfmt-dev libfmt9 libspdlog-dev libspdlog1.10 nlohmann-json3-dev libeigen3-dev libgtest-dev libgmock-dev googletest libcurl4 \
  libnghttp2-14 librtmp1 libssh2-1 libpsl5 libldap-2.5-0 libbrotli1 libgssapi-krb5-2 libkrb5-3 libk5crypto3 \
  libkrb5support0 libkeyutils1 libsasl2-2 libidn2-0 libunistring2 libgnutls30 libhogweed6 libnettle8 libgmp10 \
  libp11-kit0 libtasn1-6 libffi8 libssl3 libzstd1 zlib1g libcom-err2
rm -rf "$DEPS/root"
for f in *.deb; do dpkg -x "$f" "$DEPS/root"; done
cd "$DEPS/root"
# Not needed to build or run: documentation, sources, Fortran/C++ HDF5 bindings, static HDF5.
rm -rf usr/share/doc usr/share/man usr/share/lintian usr/src usr/lib/x86_64-linux-gnu/engines-3 \
  usr/lib/x86_64-linux-gnu/ossl-modules usr/lib/x86_64-linux-gnu/*fortran* usr/lib/x86_64-linux-gnu/libhdf5_serial*.a \
  usr/lib/x86_64-linux-gnu/libhdf5_serial_*cpp* usr/lib/x86_64-linux-gnu/libaec.a usr/lib/x86_64-linux-gnu/libsz.a
du -sh "$DEPS/root"
