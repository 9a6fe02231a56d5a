#!/usr/bin/env python3
"""The claydem Python module end to end on a small case: load it with an override, take the template and the
scene as numpy arrays and check them against the case, run it with the claydem binary, read its snapshots and
series, and analyse a snapshot (two platelets face to face 0.002 um apart, which this law pushes to ~0.0024 um: one FF
contact, cohesive under the run's analysis.cohesive_separation = 0.003 um, so one stack of two).

    check_python_module.py MODULE_DIR CLAYDEM_BINARY WORK_DIR"""
import os
import shutil
import subprocess
import sys

import numpy as np

sys.path.insert(0, sys.argv[1])
import claydem  # noqa: E402

binary, work = sys.argv[2], sys.argv[3]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
LAW = "".join(f"[law.{k}]\nA = {a}\nell = 0.0024\n" for k, a in
              [("FF", 0.45), ("EF", 0.05), ("EE", 0.05), ("FW", 0.45), ("EW", 0.05)])
CASE = f"""[run]
name = "py"
{LAW}
[scene]
source = "explicit"
[[scene.platelet]]
pos = [0.0, 0.0, 0.0]
[[scene.platelet]]
pos = [0.0, 0.0, 0.042]
[time]
dt = 1e-4
[[stages]]
type = "settle"
name = "hold"
max_time = 0.003
gravity = false
[output]
series_interval = 0.001
[fidelity]
barriers = false
[analysis]
cohesive_separation = 0.003
"""
path = os.path.join(work, "py.toml")
with open(path, "w") as f:
    f.write(CASE)
failures = []


def expect(cond, what):
    if not cond:
        failures.append(what)


case = claydem.load_case(path, ["run.name=py_override"])
expect(case.name == "py_override", f"override not applied: {case.name}")
expect(case.stages == [("hold", "settle")], f"stages {case.stages}")
expect("ke_per_platelet = " in case.resolved_toml, "resolved case lacks a stage default")
try:
    claydem.load_case(path, ["physics.gravity=10"])
    failures.append("a bad override was accepted")
except ValueError as e:
    expect("physics.gravity" in str(e), f"error does not name the key: {e}")

t = claydem.platelet_template(case)
n = t["spheres_per_platelet"]
expect(t["offset"].shape == (n * t["variants"], 3) and t["radius"].shape == (n,), "template shapes")
expect(set(np.unique(t["kind"])) == {0, 1}, "template kinds")
# Body frame: the spheres' centroid (equal-mass spheres of two radii: the geometric centroid) lies at the
# origin in x and y by symmetry, and the template is flat (z within half the thickness).
expect(np.all(np.abs(t["offset"][:n, 2]) <= 0.02 + 1e-12), "template not flat in z")

scene = claydem.build_scene(case)
expect(scene["pos"].shape == (2, 3) and np.allclose(scene["pos"][1], [0, 0, 0.042]), f"scene pos {scene['pos']}")
expect(np.allclose(scene["quat"], [[1, 0, 0, 0]] * 2), "scene quaternions")
expect(scene["walls"] == [], "explicit scene has walls")

run = os.path.join(work, "run")
p = subprocess.run([binary, "run", path, "--out", run, "--threads", "1", "--backend", "cpu"], capture_output=True, text=True)
if p.returncode != 0:
    sys.exit(f"claydem run failed: {p.stdout}\n{p.stderr}")
snaps = claydem.list_snapshots(run)
expect(len(snaps) == 1 and snaps[0].endswith("snapshot_0000_hold.h5"), f"snapshots {snaps}")
snap = claydem.read_snapshot(snaps[0])
expect(snap["stage"] == "hold" and snap["case"] == "py" and snap["step"] == 30, f"snapshot header {snap['stage']} {snap['step']}")
expect(snap["pos"].shape == (2, 3) and sorted(snap["id"].tolist()) == [0, 1], "snapshot arrays")
series = claydem.read_series(run)
# A row at the stage start and one at its end (no check falls inside 0.003 us).
expect(np.isclose(series["time_us"][0], 0) and np.isclose(series["time_us"][-1], 0.003) and series["stage_end"][-1] == 1,
       f"series times {series['time_us']}")
expect(np.all(np.diff(series["step"]) >= 0), "series steps decrease")
result = claydem.analyze_snapshot(run, snaps[0])
expect(result["contacts"]["FF"] == 1 and result["cohesive_FF"] == 1 and result["stacks"] == 1, f"analysis {result['contacts']} stacks {result['stacks']}")
expect(result["stack_size"].tolist() == [2] and result["free_platelets"] == 0, f"stack sizes {result['stack_size']}")
expect(claydem.__version__.startswith("claydem "), claydem.__version__)
for f in failures:
    print("FAIL:", f)
print(f"claydem python module: {len(failures)} failure(s)")
sys.exit(1 if failures else 0)
