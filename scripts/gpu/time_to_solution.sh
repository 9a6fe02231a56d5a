#!/usr/bin/env bash
# Issue 10 on the device, one call (carry [".deps/bin", ".deps/rt"]): the GPU tests, bench_gpu (rigid and sphere
# paths in the same run, so the baseline is on the same card), then `claydem run cases/reduced/B.toml` for
# RUN_SECONDS on each path, reporting steps per second from its series. Logs under $OUT.
#   STAGES="tests bench reduced" RUN_SECONDS=60 scripts/gpu/time_to_solution.sh
# Profiles (ncu): "kernels" (every kernel of a dense bench step), "reduced_kernels" (of a reduced run's steps,
# resumed from bench/study_runs/reduced_gpu/rq_${NCU_CASE:-D}_s${NCU_SEED:-11}), "ncu" (the rows kernel in depth).
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
LOGS=${OUT:-$ROOT/out/gpu}
mkdir -p "$LOGS"
export LD_LIBRARY_PATH=$ROOT/.deps/rt:$ROOT/.deps/bin:${LD_LIBRARY_PATH:-}
BIN=$ROOT/.deps/bin
STAGES=${STAGES:-tests bench reduced}
# Duration and throughputs of each kernel an ncu --section SpeedOfLight log holds.
kernel_table() {
  python3 - "$1" <<'PY'
import re, sys
name = None
for line in open(sys.argv[1]):
    m = re.match(r"\s+(?:void\s+)?(?:\S*::)?(k_\w+)", line)
    if m: name = m.group(1)
    m = re.search(r"Duration\s+(\S+)\s+([\d.,]+)", line)
    if m and name: print(f"{name:32s} {m.group(2):>10s} {m.group(1)}")
    m = re.search(r"(Memory Throughput|Compute \(SM\) Throughput)\s+%\s+([\d.]+)", line)
    if m and name: print(f"    {m.group(1)} {m.group(2)} %")
PY
}
# A copy of a finished kept run resumes from one of its stage ends (POINT, e.g. load@5kPa; nothing when empty):
# bench/study_runs/ab/<name>_<POINT>.ckp becomes its checkpoint and its final poses go (NCU_POINT, AB_POINT).
from_stage_end() {
  local dir=$1 name=$2 point=$3
  [[ -z $point ]] && return 0
  cp "$ROOT/bench/study_runs/ab/${name}_$point.ckp" "$dir/checkpoint.bin" && rm -f "$dir/final_poses.csv"
}
nvidia-smi -L
for stage in $STAGES; do
  case $stage in
    tests)
      CLAYDEM_REQUIRE_GPU=1 "$BIN/claydem_tests" --gtest_filter="${GTEST_FILTER:-GPU*}" 2>&1 | tee "$LOGS/gpu_tests.log" | grep -E "^\[|OK|FAILED|gpu" ;;
    bench)  # BENCH_STEPS="fused split": the benchmark once per step form (CLAYDEM_GPU_STEP), in the same call;
            # BENCH_ENVS="CLAYDEM_GPU_ROW_ORDER=a ...": once more per assignment (log bench_<value>.log)
      for form in ${BENCH_STEPS:-fused}; do
        sfx=; [[ $form != fused ]] && sfx=_$form
        CLAYDEM_GPU_STEP=$form "$BIN/bench_gpu" --csv "$LOGS/bench$sfx.csv" ${BENCH_ARGS:---cpu-steps 0} 2>&1 |
          tee "$LOGS/bench$sfx.log"
      done
      for assignment in ${BENCH_ENVS:-}; do
        sfx=_${assignment#*=}
        env "$assignment" "$BIN/bench_gpu" --csv "$LOGS/bench$sfx.csv" ${BENCH_ARGS:---cpu-steps 0} 2>&1 |
          tee "$LOGS/bench$sfx.log"
      done ;;
    kernels)  # every kernel of one rigid-path dense step: duration and limiter (after the warm-up launches)
      CLAYDEM_BENCH_VARIANTS=1 ncu --clock-control none --kernel-name regex:'k_' --launch-skip ${NCU_SKIP:-400} --launch-count ${NCU_COUNT:-12} \
        --section SpeedOfLight "$BIN/bench_gpu" --configs ${NCU_CONFIG:-dense} --steps 200 --warmup 2 --cpu-steps 0 > "$LOGS/kernels.log" 2>&1
      kernel_table "$LOGS/kernels.log" ;;
    reduced_kernels)  # the same for the steps of a reduced run, resumed for a short while from a kept run directory
      source "$ROOT/scripts/gpu/carry_run.sh"
      size_variant "${NCU_CASE:-D}" "${NCU_SEED:-11}"
      rm -rf "/tmp/ncu_$name" && cp -r "$ROOT/bench/study_runs/reduced_gpu/$name" "/tmp/ncu_$name"
      from_stage_end "/tmp/ncu_$name" "$name" "${NCU_POINT:-}"
      # NCU_EXTRA="--cache-control none": warm caches, as in the graphs (ncu flushes them before each kernel by default)
      CLAYDEM_GPU_STEP=${NCU_STEP:-fused} timeout 240 ncu --clock-control none ${NCU_EXTRA:-} --kernel-name regex:'k_' --launch-skip ${NCU_SKIP:-3000} --launch-count ${NCU_COUNT:-14} \
        --section SpeedOfLight "$BIN/claydem" run "$ROOT/cases/ci/${NCU_CASE:-D}.toml" --out "/tmp/ncu_$name" \
        --resume "/tmp/ncu_$name" --backend cuda --max-hours 0.01 "${size_args[@]}" > "$LOGS/reduced_kernels.log" 2>&1
      kernel_table "$LOGS/reduced_kernels.log" ;;
    reduced_deep)  # one launch of each step kernel of a reduced run in depth: occupancy, waves, stall reasons, and
                   # the source lines that stall (kernels: NCU_DEEP, a regex; the same resumed run as reduced_kernels)
      source "$ROOT/scripts/gpu/carry_run.sh"
      size_variant "${NCU_CASE:-D}" "${NCU_SEED:-11}"
      rm -rf "/tmp/deep_$name" && cp -r "$ROOT/bench/study_runs/reduced_gpu/$name" "/tmp/deep_$name"
      from_stage_end "/tmp/deep_$name" "$name" "${NCU_POINT:-}"
      timeout 300 ncu --clock-control none --kernel-name regex:"${NCU_DEEP:-k_rigid_(pose_walls|rows|scatter|finish)}" \
        --launch-skip ${NCU_SKIP:-3000} --launch-count ${NCU_COUNT:-4} --import-source yes \
        --section SpeedOfLight --section LaunchStats --section Occupancy --section SchedulerStats \
        --section WarpStateStats --section SourceCounters --section ComputeWorkloadAnalysis \
        "$BIN/claydem" run "$ROOT/cases/ci/${NCU_CASE:-D}.toml" --out "/tmp/deep_$name" \
        --resume "/tmp/deep_$name" --backend cuda --max-hours 0.01 "${size_args[@]}" > "$LOGS/reduced_deep.log" 2>&1
      grep -E "^  [a-z].*k_|Duration|Registers Per|Waves Per SM|Achieved Occupancy|Theoretical Occupancy|Block Limit|Issued Warp|No Eligible|Warp Cycles Per Issued|Stall" \
        "$LOGS/reduced_deep.log" | head -120 ;;
    ab)  # the same-card baseline: a kept reduced run resumed for AB_SECONDS by the earlier binaries (FALLBACK_BUNDLE)
         # and by these, one after the other; steps done and the run.log ledger of each. AB_POINT: resume from a kept
         # stage end, bench/study_runs/ab/<name>_<AB_POINT>.ckp (the kept runs are finished: their last checkpoint
         # has nothing left to run), e.g. AB_CASE=D AB_POINT=load@5kPa (D's 20 kPa target follows)
      source "$ROOT/scripts/gpu/carry_run.sh"
      size_variant "${AB_CASE:-F}" "${AB_SEED:-11}"
      rm -rf /tmp/ab_old && mkdir -p /tmp/ab_old && tar -C /tmp/ab_old -xf "$ROOT/${FALLBACK_BUNDLE:?ab needs FALLBACK_BUNDLE}"
      # AB_SPLIT=1: a third run, these binaries with CLAYDEM_GPU_STEP=split (the step's kernels unfused).
      # AB_NEW_STEP=<form>: the "new" run with CLAYDEM_GPU_STEP=<form>. AB_EXTRA_BUNDLE: a fourth run, the binaries
      # of another tarball (e.g. an intermediate commit, to tell two changes' shares apart).
      if [[ -n ${AB_EXTRA_BUNDLE:-} ]]; then
        rm -rf /tmp/ab_extra && mkdir -p /tmp/ab_extra && tar -C /tmp/ab_extra -xf "$ROOT/$AB_EXTRA_BUNDLE"
      fi
      # AB_ENVS="CLAYDEM_GPU_PRUNE=0 ...": one more run of these binaries per assignment (log ab_env<k>.log).
      envs=(${AB_ENVS:-}); env_runs=(); for k in "${!envs[@]}"; do env_runs+=("env$k"); done
      for which in old new ${AB_SPLIT:+split} ${AB_EXTRA_BUNDLE:+extra} "${env_runs[@]}"; do
        bin=$BIN; [[ $which == old ]] && bin=/tmp/ab_old/bin; [[ $which == extra ]] && bin=/tmp/ab_extra/bin
        unset CLAYDEM_GPU_STEP
        [[ $which == split ]] && export CLAYDEM_GPU_STEP=split
        [[ $which == new && -n ${AB_NEW_STEP:-} ]] && export CLAYDEM_GPU_STEP=$AB_NEW_STEP
        run_env=(); [[ $which == env* ]] && run_env=("${envs[${which#env}]}") && echo "ab $which: ${run_env[0]}"
        rm -rf "/tmp/ab_$name" && cp -r "$ROOT/bench/study_runs/reduced_gpu/$name" "/tmp/ab_$name"
        from_stage_end "/tmp/ab_$name" "$name" "${AB_POINT:-}"
        env "${run_env[@]}" LD_LIBRARY_PATH=$(dirname "$bin")/rt:$LD_LIBRARY_PATH timeout $(( ${AB_SECONDS:-45} + 60 )) "$bin/claydem" run \
          "$ROOT/cases/ci/${AB_CASE:-F}.toml" --out "/tmp/ab_$name" --resume "/tmp/ab_$name" --backend cuda \
          --max-hours "$(python3 -c "print(${AB_SECONDS:-45}/3600)")" "${size_args[@]}" > "$LOGS/ab_$which.log" 2>&1
        echo "ab $which ($bin): exit $?"
        grep -E "resuming .* at step|checkpoint written|advance \(all\)|batches \(|on the GPU|captures|rebuilds \(|each: |look-ahead|prunes|report\(\)|host mirrors|download\(\)" "$LOGS/ab_$which.log"
        # What the run's loop spends a step: the advance and the report and download after each (session 20).
        awk '/^  advance \(all\)/ {a = $3; n = $5} /^  report\(\)/ {r = $2} /^  download\(\)/ {d = $2}
             END {if (n > 0) printf "  steps a second: advance %.0f, advance + report + download %.0f\n", n / a, n / (a + r + d)}' \
          "$LOGS/ab_$which.log"
      done
      unset CLAYDEM_GPU_STEP ;;
    ncu)  # the limiter of the rigid rows kernel on the dense configuration (one launch)
      CLAYDEM_BENCH_VARIANTS=1 ncu --clock-control none --kernel-name regex:${NCU_KERNEL:-k_rigid_rows} --launch-skip 5 --launch-count 1 \
        --section SpeedOfLight --section MemoryWorkloadAnalysis --section ComputeWorkloadAnalysis --section Occupancy \
        "$BIN/bench_gpu" --configs dense --steps 20 --warmup 2 --cpu-steps 0 > "$LOGS/ncu.log" 2>&1
      grep -E "Duration|Throughput|Busy|Pipe|Hit Rate|Achieved Occupancy|Registers|Warp Cycles|Issue Slots|Executed Ipc" "$LOGS/ncu.log" | head -40 ;;
    reduced)
      for path in ${PATHS:-rigid sphere}; do
        rm -rf "/tmp/red_$path"
        CLAYDEM_GPU_PATH=$path timeout $(( ${RUN_SECONDS:-60} + 60 )) "$BIN/claydem" run "$ROOT/cases/reduced/${CASE:-B}.toml" \
          --out "/tmp/red_$path" --backend cuda --max-hours "$(python3 -c "print(${RUN_SECONDS:-60}/3600)")" \
          > "$LOGS/reduced_$path.log" 2>&1
        echo "reduced ${CASE:-B} $path: exit $?"; grep -E "stage times|^  [a-z]|steps/s|generat" "$LOGS/reduced_$path.log" | tail -30
        python3 - "/tmp/red_$path" "$path" <<'PY'
import csv, sys
rows = list(csv.DictReader(l for l in open(sys.argv[1] + "/series.csv") if not l.startswith("#")))
if len(rows) >= 2:
    print(f"{sys.argv[2]}: rows {len(rows)}, last step {rows[-1].get('step')}, time {rows[-1].get('time')} us")
PY
        cp "/tmp/red_$path/stages.csv" "$LOGS/stages_$path.csv" 2>/dev/null
      done ;;
  esac
done
# The device returns 8 files from $OUT: past that the logs go into one logs.tar.gz (session 18 lost its GPU test log
# to the limit). Not when called by full_call.sh, which folds once at its end.
if [[ -z ${FULL_CALL:-} ]]; then source "$ROOT/scripts/gpu/carry_run.sh"; OUT=$LOGS fold_out; fi
