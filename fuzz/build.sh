#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) into fuzz/build/. Needs clang and its libFuzzer
# runtime (Debian: apt-get install clang). Usage: bash fuzz/build.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
out="$here/build"
mkdir -p "$out"
CXX="${CXX:-clang++}"
# NDEBUG as in the Release build: toml++ 3.3 has debug assertions that fire on inputs it then refuses
# properly (e.g. "[=" asserts in parse_key; without the assertion it reports a parse error).
flags=(-std=c++17 -O1 -g -DNDEBUG -fno-omit-frame-pointer -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
       -I"$root/include" -I"$root/host" -I/usr/include/eigen3)
# Only what the readers need: no backend, no HDF5.
common=("$root/host/config_io.cpp" "$root/host/platelet_template.cpp")
"$CXX" "${flags[@]}" "$here/fuzz_csv_readers.cpp" "${common[@]}" -o "$out/fuzz_csv_readers"
"$CXX" "${flags[@]}" "$here/fuzz_checkpoint.cpp" "$root/host/checkpoint.cpp" "${common[@]}" -o "$out/fuzz_checkpoint"
# -fno-sanitize=unreachable: toml++ 3.3.0 reaches a TOML_UNREACHABLE in is_non_ascii_horizontal_whitespace for
# some non-ASCII characters after a key (e.g. U+022A, corpus/case_reader/toml_unreachable_u022a.toml); the
# Release build reports a parse error there, and the fuzzer would otherwise stop at this known third-party
# finding (fuzz/README.md).
"$CXX" "${flags[@]}" -fno-sanitize=unreachable "$here/fuzz_case_reader.cpp" "$root/host/case.cpp" "$root/host/case_reader.cpp" \
  "$root/host/stages/stage_config.cpp" "$root/host/analysis/analysis_config.cpp" "${common[@]}" -lfmt \
  -o "$out/fuzz_case_reader"
echo "built: $(ls "$out" | tr '\n' ' ')"
