# Sourced by the scripts that run a case over several calls (paper_run.sh, reduced_quick.sh; size_variant also by
# scripts/reduced_cpu.sh and scripts/ab_run.sh on the CPU): a run
# directory travels between calls as runs/carry/<name>.tar.gz (carried in) and $OUT/<name>.tar.gz (brought back).

# Unpacks runs/carry/NAME.tar.gz into /tmp when it was carried, or else copies a resumable run kept in the tree
# ($KEPT/NAME with a checkpoint and no final_poses.csv; KEPT defaults to bench/study_runs/reduced_gpu, where
# `RESUMABLE=1 scripts/keep_run.sh` puts them); prints the --resume argument for claydem then.
# What the copy of run NAME kept in $KEPT is: "finished" (its final poses, or, for a full-size copy kept without
# them, a run.log whose last word is the finished run's "outputs in"), "resumable" (a checkpoint and no final poses)
# or "none" (absent, or kept stopped without a checkpoint: a new run).
kept_run_state() {
  local kept=$ROOT/${KEPT:-bench/study_runs/reduced_gpu}/$1
  if [[ -f $kept/final_poses.csv ]] ||
     grep -E "claydem: (outputs in|stopped)" "$kept/run.log" 2>/dev/null | tail -1 | grep -q "outputs in"; then echo finished
  elif [[ -f $kept/checkpoint.bin ]]; then echo resumable
  else echo none; fi
}

carry_unpack() {
  local name=$1 kept=$ROOT/${KEPT:-bench/study_runs/reduced_gpu}/$1
  rm -rf "/tmp/$name"
  if [[ -f $ROOT/runs/carry/$name.tar.gz ]]; then
    tar -xzf "$ROOT/runs/carry/$name.tar.gz" -C /tmp
    echo "--resume /tmp/$name"
  elif [[ $(kept_run_state "$name") == resumable ]]; then
    cp -r "$kept" "/tmp/$name"
    echo "--resume /tmp/$name"
  fi
}

# Packs /tmp/NAME into DEST/NAME.tar.gz, without the snapshots when the pack would exceed 15 MB (the device's
# limit on a file brought back is 16 MiB).
carry_pack() {
  local name=$1 dest=$2
  (cd /tmp && tar -czf "$dest/$name.tar.gz" "$name")
  if (( $(stat -c %s "$dest/$name.tar.gz") > 15000000 )); then
    (cd /tmp && tar -czf "$dest/$name.tar.gz" --exclude='snapshot_*' "$name")
  fi
}

# The reduced-size (or, with SIZE=paper, full-size) variant of CI case LETTER with SEED: the CI case's protocol
# (cases/ci/LETTER.toml, the quick preset) in the larger cylinder. Sets the globals name (rq_B_s11, pq_B_s11) and
# size_args (the --set arguments), shared by scripts/gpu/reduced_quick.sh and scripts/reduced_cpu.sh so the two
# run the same configuration.
size_variant() {
  local letter=$1 seed=$2 size dia height settle target
  # Up to `target` us per load and unload target, as cases/reduced and cases/paper allow (the CI cases' 100 us is
  # far too short for the taller sample: a reduced B run ended its 0.2 and 0.8 kPa targets at 0.02 and 0.10 kPa).
  if [[ ${SIZE:-reduced} == paper ]]; then name=pq_${letter}_s$seed size=paper dia=10.0 height=20.0 settle=1500.0 target=2000.0
  else name=rq_${letter}_s$seed size=reduced dia=5.0 height=10.0 settle=600.0 target=1000.0; fi
  # run.name says the size to scripts/validation_report.py ("reduced_B", "paper_B").
  size_args=(--set "run.name=\"${size}_$letter\"" --set "run.seed=$seed" --set scene.container.diameter=$dia
             --set scene.container.height=$height --set stages.0.max_time=${SETTLE_MAX:-$settle}
             --set stages.1.max_time=${TARGET_MAX:-$target} --set stages.2.max_time=${TARGET_MAX:-$target})
}

# A device call's start (device_call.sh, precision_call.sh): the logs go to $OUT (or out/gpu here), exported as OUT
# and LOGS, and the carried bundle is unpacked.
gpu_call_begin() {
  LOGS=${OUT:-$ROOT/out/gpu}
  mkdir -p "$LOGS"
  export OUT=$LOGS
  gpu_unbundle
}

# Unpacks .deps/bundle/claydem_gpu.tar.xz (scripts/gpu/prebuilt.sh bundle; or an older .tar.gz) into .deps when it was carried.
gpu_unbundle() {
  local b
  for b in "$ROOT"/.deps/bundle/claydem_gpu.tar.{xz,gz}; do
    if [[ -f $b ]]; then tar -C "$ROOT/.deps" -xf "$b" && echo "unpacked $b"; return; fi
  done
}

# The device returns at most 8 files from $OUT. Past that, the logs and CSVs go into one logs.tar.gz so that no
# run's pack is dropped (session 12 lost a finished run's tarball to the limit once and had to fetch it again).
fold_out() {
  local d=${OUT:-$ROOT/out/gpu} n
  n=$(find "$d" -maxdepth 1 -type f | wc -l)
  (( n <= 8 )) && return 0
  # A tarball already there keeps its name (a later fold takes the next free one): in session 24 a call's own
  # `tar -czf logs.tar.gz *.log` after a fold wrote an empty tarball over the folded logs, and they were lost.
  local pack=logs.tar.gz k=2
  while [[ -e $d/$pack ]]; do pack=logs$k.tar.gz; k=$((k + 1)); done
  (cd "$d" && shopt -s nullglob && small=(*.log *.csv) && ((${#small[@]})) &&
    tar -czf "$pack" --remove-files "${small[@]}")
  n=$(find "$d" -maxdepth 1 -type f | wc -l)
  echo "fold_out: folded the logs into $pack; $n files in $d"
  (( n <= 8 )) || echo "fold_out: WARNING: still $n files: the device returns 8; run fewer cases per call"
}
