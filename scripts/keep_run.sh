#!/usr/bin/env bash
# Copy a run directory into the repository without what is large and re-derivable: series.h5 (series.csv
# holds the same), template.h5 (template.csv), the analysed snapshots' .h5 copies, checkpoints, restart points
# and the XDMF series. What stays (stages.csv, series.csv, fidelity.txt, case.resolved.toml, run.log, poses,
# template.csv, the snapshots, analysis/*.json and *.csv) is what scripts/validation_report.py reads, so a
# report can be regenerated from a clean checkout.
#   scripts/keep_run.sh runs/validation/ci_B bench/study_runs/validation_ci
#   RESUMABLE=1 scripts/keep_run.sh runs/reduced/rq_B_s11 bench/study_runs/reduced_cpu   (checkpoint, series, restart points kept)
set -euo pipefail
src=${1:?run directory} dest=${2:?destination folder}
[[ -f $src/stages.csv ]] || { echo "keep_run: $src has no stages.csv: not a run directory" >&2; exit 2; }
mkdir -p "$dest"
name=$(basename "$src")
rm -rf "${dest:?}/$name.new"
mkdir -p "$dest/$name.new"
# RESUMABLE=1 (a stopped run a later session continues): everything but the analyses' copies and the lock.
if [[ ${RESUMABLE:-0} == 1 ]]; then
  skip=(--exclude='./analysis/*.h5' --exclude='./analysis/*.xdmf' --exclude='run.lock')
else
  skip=(--exclude='./analysis/*.h5' --exclude='./series.h5' --exclude='./template.h5' --exclude='*.ckp' --exclude='checkpoint.bin*'
        --exclude='stage_ends' --exclude='*.xdmf' --exclude='run.lock')
fi
tar -C "$src" "${skip[@]}" -cf - . | tar -C "$dest/$name.new" -xf -
rm -rf "${dest:?}/$name" && mv "$dest/$name.new" "$dest/$name"
du -sh "$dest/$name"
