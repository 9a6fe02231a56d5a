#!/usr/bin/env bash
# The user's workflow end to end on a CI case (issue 15), on the CPU (56 s wall measured on the 2-core project machine): settle case A once, load
# the settled sample through a second programme (branching from the run's "settle" restart point), watch the
# branch as a ParaView time series, and do all of it again from Python. Prints what it checks; exits non-zero on
# the first thing that does not hold.
#
#   bash scripts/workflow_demo.sh [BUILD_DIR] [WORK_DIR]      (defaults: build, /tmp/claydem_workflow)
#
# Small on purpose: case A with its cylinder cut to 1 um (10 platelets), 4 us per load target.
set -euo pipefail
build="${1:-build}"
work="${2:-/tmp/claydem_workflow}"
py=/usr/bin/python3
small=(--threads 1 --set scene.container.height=1.0 --set output.hdf5=true)
rm -rf "$work" && mkdir -p "$work"

echo "== 1. settle and load case A once: $work/ci_A"
"$build/claydem" run cases/ci/A.toml "${small[@]}" --set stages.1.max_time=4 --set stages.2.max_time=4 \
  --out "$work/ci_A" > "$work/ci_A.out"
grep -E "^\[[a-z@.0-9kPa]+\] (settled|in equilibrium|stopped)" "$work/ci_A.out"
ls "$work/ci_A/stage_ends"

echo "== 2. branch: the settled sample through another programme (cases/branch/A_reload.toml)"
"$build/claydem" run cases/branch/A_reload.toml "${small[@]}" --from "$work/ci_A:settle" \
  --set stages.0.max_time=4 --set stages.1.max_time=4 --out "$work/reload" > "$work/reload.out"
grep -E "^\[[a-z@.0-9kPa]+\] (settled|in equilibrium|stopped)|starts from|from_point|branch" "$work/reload.out" | head -8

echo "== 3. Python: the branch starts where the source's settle ended; series, analysis, a run with a callback"
PYTHONPATH="$build/python" "$py" - "$work" <<'EOF'
import os, sys
import numpy as np
import claydem
work = sys.argv[1]
src, br = os.path.join(work, "ci_A"), os.path.join(work, "reload")
print("restart points of the source:", claydem.restart_points(src))
stages = claydem.read_stages(src)
print("source stages:", [(r["stage"], r["criterion_met"], r["void_ratio"]) for r in stages])
s = claydem.read_series(src)
end = np.where((s["stage"] == 0) & (s["stage_end"] == 1))[0][-1]
b = claydem.read_series(br)
print(f"source settle end: step {s['step'][end]:.0f}, e {s['void_ratio_sediment'][end]:.12f}; "
      f"branch's first row: step {b['step'][0]:.0f}, e {b['void_ratio_sediment'][0]:.12f}")
assert b["step"][0] == s["step"][end] and b["void_ratio_sediment"][0] == s["void_ratio_sediment"][end], \
    "the branch does not start at the settled state"
snaps = claydem.list_snapshots(br)
a = claydem.analyze_snapshot(br, snaps[-1])
print(f"branch: {len(snaps)} snapshots; last {os.path.basename(snaps[-1])}: contacts {a['contacts']}")
checks = []
def on_check(c):
    checks.append((c.stage, c.step, c.ke_per_platelet_fJ, c.ke_limit_fJ))
    return len(checks) < 3          # stop after three checks: a checkpoint, resumable
case = claydem.load_case("cases/ci/A.toml", ["scene.container.height=1.0"])
res = claydem.run(case, out=os.path.join(work, "py_run"), threads=1, on_check=on_check)
print("python run: checks seen", checks)
assert len(checks) == 3
EOF

echo "== 4. ParaView: the branch's run.xdmf as a time series"
if "$py" -c "import paraview.simple" 2>/dev/null; then
  "$py" - "$work/reload/run.xdmf" <<'EOF'
import sys
import paraview.simple as pv
r = pv.XDMFReader(FileNames=[sys.argv[1]])
r.UpdatePipelineInformation()
times = list(r.TimestepValues)
r.UpdatePipeline(times[-1])
print(f"ParaView {pv.GetParaViewVersion()}: {len(times)} time steps {[round(t, 3) for t in times]} us; "
      f"points at the last {r.GetDataInformation().GetNumberOfPoints()}; arrays "
      f"{[r.PointData[i].Name for i in range(len(r.PointData))]}")
assert len(times) >= 2
EOF
else
  echo "ParaView's Python is not installed (CLAYDEM_WITH_PARAVIEW=1 bash scripts/install_deps.sh): checked with the schema reader"
  "$py" tests/python/check_run_xdmf.py "$build/claydem" "$work/xdmf_check"
fi
echo "workflow demo: all checks held"
