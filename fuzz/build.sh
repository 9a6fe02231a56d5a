#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) into fuzz/build/, compiling the sources in parallel
# (one job per core). Needs clang and its libFuzzer runtime (Debian: clang, libclang-rt-14-dev).
# Usage: bash fuzz/build.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
out="$here/build"
mkdir -p "$out/obj"
CXX="${CXX:-clang++}"
# NDEBUG as in the Release build: toml++ 3.3 has debug assertions that fire on inputs it then refuses
# properly (e.g. "[=" asserts in parse_key; without the assertion it reports a parse error).
# -fno-sanitize=unreachable: toml++ 3.3.0 reaches a TOML_UNREACHABLE in is_non_ascii_horizontal_whitespace for
# some non-ASCII characters after a key (e.g. U+022A, corpus/case_reader/toml_unreachable_u022a.toml); the
# Release build reports a parse error there, and the fuzzer would otherwise stop at this known third-party
# finding (fuzz/README.md). Only the sources that parse TOML get it.
flags=(-std=c++17 -O1 -g -DNDEBUG -fno-omit-frame-pointer -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
       -I"$root/include" -I"$root/host" -I/usr/include/eigen3)
toml_flags=(-fno-sanitize=unreachable)
# Only what the readers need: no backend, no HDF5. The case reader's sources also hold code the reader never
# runs (an .h5 template reader, the stage loops next to their keys in host/stages/*_stage.cpp, which call into
# the analysis, the servo and the fidelity measures): rather than link the whole program, fuzz_case_reader is linked with those references left
# unresolved (-no-pie, --unresolved-symbols=ignore-in-object-files). A reader that did reach one would crash
# at once, i.e. fail the fuzz pass, not pass silently. fuzz_stubs.cpp makes the two known ones abort instead.
common=(host/config_io.cpp host/platelet_template.cpp)
checkpoint=(fuzz/fuzz_checkpoint.cpp host/checkpoint.cpp)
csv=(fuzz/fuzz_csv_readers.cpp)
case_reader=(fuzz/fuzz_case_reader.cpp fuzz/fuzz_stubs.cpp host/case.cpp host/case_reader.cpp host/stages/stage_config.cpp
             host/stages/presets.cpp host/stages/settle_criterion.cpp host/analysis/analysis_config.cpp
             host/backend_registry.cpp host/stages/stage_type.cpp)
# The stage types, each with its own key reader (host/stages/settle_stage.cpp, compress_stage.cpp, ...): the
# registry (stage_type.cpp) names them.
for f in "$root"/host/stages/*_stage.cpp; do [[ -e "$f" ]] && case_reader+=("${f#"$root"/}"); done
obj() { echo "$out/obj/$(echo "$1" | tr / _).o"; }
compile() {  # source [extra flags...]
  local src="$1"; shift
  "$CXX" "${flags[@]}" "$@" -c "$root/$src" -o "$(obj "$src")"
}
pids=()
jobs_max="$(nproc)"
for src in "${common[@]}" "${checkpoint[@]}" "${csv[@]}" "${case_reader[@]}"; do
  extra=()
  for s in "${case_reader[@]}"; do [[ "$s" == "$src" ]] && extra=("${toml_flags[@]}"); done
  compile "$src" "${extra[@]+"${extra[@]}"}" &
  pids+=($!)
  while (($(jobs -rp | wc -l) >= jobs_max)); do wait -n; done
done
for p in "${pids[@]}"; do wait "$p"; done  # fails the script (set -e) if any compile failed
link() {  # target sources...
  local target="$1"; shift
  local objs=()
  for s in "$@" "${common[@]}"; do objs+=("$(obj "$s")"); done
  "$CXX" "${flags[@]}" "${objs[@]}" "${link_libs[@]+"${link_libs[@]}"}" -o "$out/$target"
}
link_libs=()
link fuzz_csv_readers "${csv[@]}"
link fuzz_checkpoint "${checkpoint[@]}"
link_libs=(-lfmt -no-pie -Wl,--unresolved-symbols=ignore-in-object-files)
link fuzz_case_reader "${case_reader[@]}"
echo "built: $(cd "$out" && ls fuzz_*[!g] | tr '\n' ' ')"
