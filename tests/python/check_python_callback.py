#!/usr/bin/env python3
"""claydem.run with a Python callback at checks, on the three-platelet stack of tests/test_experiment.cpp
(settle, then one compression target; CPU, one thread):
  - the callback sees every check that does not end its stage, in order, on the stage's check grid, with the
    criterion quantities against the case's thresholds; the kinetic energy it is given equals the one computed
    here from the platelet state it can read (translation + rotation, template mass and inertia);
  - a callback that lets the run go on changes nothing (final state bitwise equal to a run without one);
  - returning False stops the run with a checkpoint at that check; resumed, it ends bitwise where the
    uninterrupted run ends;
  - an exception raised in the callback ends the run with that exception; check.state() outside the callback
    raises.

    check_python_callback.py MODULE_DIR SOURCE_DIR WORK_DIR"""
import math
import os
import shutil
import sys

import numpy as np

sys.path.insert(0, sys.argv[1])
import claydem  # noqa: E402

source, work = os.path.abspath(sys.argv[2]), sys.argv[3]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)

platelets = ""
for k, twist in enumerate([0.0, 0.61, 1.37]):
    z = 0.5 * 0.04 + 0.002 + k * 0.042
    a = 0.5 * twist
    platelets += (f"[[scene.platelet]]\npos = [{0.001 * k}, 0.0, {z}]\nquat = [{math.cos(a)}, 0.0, 0.0, {math.sin(a)}]\n"
                  f"vel = [0.0, 0.0, {-0.003 if k == 2 else 0.0}]\n")
CASE = f"""include = ["{source}/cases/paper/laws/B.toml"]
[run]
name = "callback"
[scene]
source = "explicit"
{platelets}
[scene.container]
type = "cylinder"
diameter = 1.3
height = 0.3
[speed]
gravity_factor = 0.0
[time]
dt = 5e-5
[checkpoint]
interval_seconds = 0
[fidelity]
barriers = false
[output]
series_interval = 0.05
progress_seconds = 1000
hdf5 = false

[[stages]]
type = "settle"
name = "rest"
max_time = 2.0
check_interval = 0.02
scale_factor = 0.5
scale_interval = 0.01
ke_per_platelet = 1e-6
max_speed = 5e-3
window = 2

[[stages]]
type = "compress"
name = "load"
targets = [10.0]
max_time = 3.0
check_interval = 0.01
local_damping = 0.2
tolerance = 0.05
unbalanced = 0.05
consecutive = 3
approach_gap = 0.01
servo = {{ alpha = 0.5, speed_fraction = 0.1, interval = 20 }}
"""
path = os.path.join(work, "callback.toml")
with open(path, "w") as f:
    f.write(CASE)
case = claydem.load_case(path)
tmpl = claydem.platelet_template(case)
mass, inertia = tmpl["mass_pg"], np.array(tmpl["inertia_pg_um2"])
failures = []


def expect(cond, what):
    if not cond:
        failures.append(what)


def same_state(a, b):
    return all(np.array_equal(a[k], b[k]) for k in ("id", "pos", "quat", "vel", "angmom", "force"))


# 1. Every check, with its quantities; the state read inside the callback.
seen = []
kept = []


def record(check):
    state = check.state()
    ke = 0.5 * mass * np.sum(state["vel"] ** 2) + 0.5 * np.sum(state["angmom"] ** 2 / inertia)
    seen.append(dict(stage=check.stage, type=check.type, step=check.step, time=check.time_us, ke=check.kinetic_energy_fJ,
                     ke_pp=check.ke_per_platelet_fJ, ke_state=ke, ke_limit=check.ke_limit_fJ, vmax=check.max_speed,
                     vmax_state=float(np.max(np.linalg.norm(state["vel"], axis=1))), speed_limit=check.speed_limit,
                     unbal_limit=check.unbalanced_limit, target=check.target_kPa, tol=check.tolerance,
                     calm=check.calm_checks, need=check.calm_needed, sigma=check.sigma_top_kPa,
                     walls=[w["name"] for w in check.walls()], n=state["pos"].shape))
    kept.append(check)
    return True


plain = claydem.run(case, out=os.path.join(work, "plain"), threads=1)
watched = claydem.run(case, out=os.path.join(work, "watched"), threads=1, on_check=record)
expect(plain["finished"] and watched["finished"] and not watched["stopped"], "runs did not finish")
expect(same_state(plain["state"], watched["state"]), "a callback that returns True changed the run")
settle = [s for s in seen if s["stage"] == "rest"]
load = [s for s in seen if s["stage"] == "load"]
expect(len(settle) >= 3 and len(load) >= 3, f"checks seen: {len(settle)} settle, {len(load)} load")
# The settle stage's dt_scale is 1, so its checks fall every 0.02 us / 5e-5 us = 400 steps from step 0.
steps = [s["step"] for s in settle]
expect(steps == sorted(steps) and len(set(steps)) == len(steps), "settle checks out of order")
expect(all(s["step"] % 400 == 0 for s in settle), f"settle checks off the 400-step grid: {steps[:5]}")
expect(all(math.isclose(s["time"], s["step"] * 5e-5, rel_tol=1e-12) for s in settle), "check time != step x dt")
for s in settle:
    expect(s["type"] == "settle" and s["ke_limit"] == 1e-6 and s["speed_limit"] == 5e-3 and s["need"] == 2,
           f"settle thresholds {s}")
    expect(math.isclose(s["ke"], s["ke_state"], rel_tol=1e-9, abs_tol=1e-30), f"KE {s['ke']} != {s['ke_state']} from the state")
    expect(math.isclose(s["ke_pp"], s["ke"] / 3, rel_tol=1e-12), "KE per platelet != KE / 3")
    expect(math.isclose(s["vmax"], s["vmax_state"], rel_tol=1e-9, abs_tol=1e-30), "max speed != the state's")
    expect(0 <= s["calm"] < s["need"], f"calm checks {s['calm']} of {s['need']} at a check that does not end the stage")
    expect(s["n"] == (3, 3) and len(s["walls"]) == 3 and {"bottom", "top"} <= set(s["walls"]),
           f"state shape {s['n']} walls {s['walls']}")
for s in load:
    expect(s["type"] == "compress" and s["target"] == 10.0 and s["tol"] == 0.05 and s["need"] == 3, f"load check {s}")
    expect(s["sigma"] != 0.0, "compress check without a stress")
expect(seen[-1]["step"] < watched["step"], "a check after the run's end")
# The run directory read back through the module: stages.csv and the restart points equal what run() returned.
stages = claydem.read_stages(watched["out_dir"])
expect([(r["stage"], int(r["steps"]), r["criterion_met"]) for r in stages] ==
       [(r["name"], r["steps"], r["criterion_met"]) for r in watched["results"]], f"read_stages {stages}")
expect(claydem.restart_points(watched["out_dir"]) == ["rest", "load", "load@10kPa", "checkpoint"],
       f"restart points {claydem.restart_points(watched['out_dir'])}")
try:
    kept[0].state()
    failures.append("check.state() worked after its callback returned")
except RuntimeError:
    pass

# 2. Stop at the fourth check of the load stage, then resume: bitwise the uninterrupted run.
stop_at = load[3]["step"]
stopped = claydem.run(case, out=os.path.join(work, "stopped"), threads=1,
                      on_check=lambda c: not (c.stage == "load" and c.step >= stop_at))
expect(stopped["stopped"] and not stopped["finished"] and stopped["step"] == stop_at,
       f"stop: stopped {stopped['stopped']} finished {stopped['finished']} step {stopped['step']} (wanted {stop_at})")
expect(os.path.exists(os.path.join(work, "stopped", "checkpoint.bin")), "no checkpoint after the callback stopped the run")
resumed = claydem.run(case, resume=os.path.join(work, "stopped"), threads=1)
expect(resumed["finished"] and resumed["step"] == plain["step"], "resumed run did not end where the plain one did")
expect(same_state(plain["state"], resumed["state"]), "stopped by the callback and resumed: not the uninterrupted run")
expect([r["steps"] for r in resumed["results"]] == [r["steps"] for r in plain["results"]], "stage results differ")


# 3. An exception in the callback ends the run with it.
def boom(check):
    raise ValueError("stop here " + check.stage)


try:
    claydem.run(case, out=os.path.join(work, "boom"), threads=1, on_check=boom)
    failures.append("an exception in the callback did not end the run")
except ValueError as e:
    expect("stop here rest" in str(e), f"exception text {e}")
try:
    claydem.run(case, out=os.path.join(work, "notcallable"), on_check=3)
    failures.append("a non-callable on_check was accepted")
except TypeError:
    pass
for f in failures:
    print("FAIL:", f)
print(f"claydem python callback: {len(seen)} checks seen, {len(failures)} failure(s)")
sys.exit(1 if failures else 0)
