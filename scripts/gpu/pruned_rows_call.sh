#!/usr/bin/env bash
# One device call for the pruned rows (bench/NOTES.md v15, v16): the GPU tests (PrunedRowsChangeNoTrajectory checks
# both partner layouts), bench_gpu with the default (column-major partners), with chunks and unpruned, and the
# reduced D loading (ab from its 5 kPa stage end) against an earlier bin/claydem and with chunks. Carry
# [".deps/bundle", "<FALLBACK_BUNDLE's folder>"]; about 330 s of wall time.
#   FALLBACK_BUNDLE=.deps/bundle_v14/claydem_gpu.tar.xz bash scripts/gpu/pruned_rows_call.sh
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
export ROOT
source "$ROOT/scripts/gpu/carry_run.sh"
gpu_unbundle
STAGES="tests bench ab" BENCH_ENVS="CLAYDEM_GPU_PARTNERS=chunks CLAYDEM_GPU_PRUNE=0" CLAYDEM_BENCH_VARIANTS=${CLAYDEM_BENCH_VARIANTS:-1} \
  AB_CASE=D AB_POINT=load@5kPa AB_SECONDS=${AB_SECONDS:-25} AB_ENVS="CLAYDEM_GPU_PARTNERS=chunks" \
  FALLBACK_BUNDLE=${FALLBACK_BUNDLE:?an earlier bin/claydem tarball for the ab baseline} \
  timeout "${CALL_SECONDS:-520}" bash "$ROOT/scripts/gpu/time_to_solution.sh"
