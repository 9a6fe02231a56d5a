#!/usr/bin/env python3
"""The speed-accuracy study (issue 11): what each speed option does to the answer.

Runs cases A and B under a base protocol and under each speed option changed alone (and the presets), for
several seeds, reads each run's outputs (stages.csv, series.csv, fidelity.txt, contacts.csv) and writes a
table per option and a plot of speed against error into docs/ (docs/speed-accuracy.md between its study
markers, and a png).

Full study (the base is the reference: the paper's protocol, speed.preset = "reference"):
    /usr/bin/python3 bench/speed_accuracy.py --size ci --backend cpu          # CI size (31 platelets) on the CPU
    /usr/bin/python3 bench/speed_accuracy.py --size reduced --backend cuda    # 453 platelets on a GPU
Quick study (~15 platelets, short loading; the base is the "quick" preset, NOT the reference, so its errors are
against that base only). Measured on the project's shared 2-core machine (load average ~7 from other jobs), 2
runs at once: 12 runs in about 40 minutes of wall time; B's runs used 31-144 CPU seconds each, the production
variant the most (`--variants` picks a subset):
    /usr/bin/python3 bench/speed_accuracy.py --quick

Runs go to --runs DIR/<label>/<case>_<variant>_s<seed>; a run already finished is read, not rerun; one that
was stopped (its checkpoint.bin is there, no done.json) is continued with `claydem run --resume`. With
--max-hours H each claydem call stops cleanly before H hours and the study can be restarted later.
"""
import argparse
import concurrent.futures as cf
import csv
import json
import math
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Each option changed alone against the base, and the combinations users pick (the presets). Every entry is
# a list of `--set` overrides applied on top of the base's. Options that the base already has at that value
# are dropped by the caller.
FULL_VARIANTS = {
    "gravity x100": ["speed.gravity_factor=100.0"],
    "gravity x4000": ["speed.gravity_factor=4000.0"],
    "drag x0.99/1us": ["stages.0.scale_interval=1.0"],
    "drag x0.95/0.04us": ["stages.0.scale_factor=0.95", "stages.0.scale_interval=0.04"],
    "settle damping 0.1": ["stages.0.local_damping=0.1"],
    "settle dt_scale 4": ["stages.0.dt_scale=4.0"],
    "settle dt_scale 8": ["stages.0.dt_scale=8.0"],
    "time.dt x2": ["time.dt=1e-4"],
    "density x10": ["speed.density_scale=10.0"],
    "skin 0.002": ["neighbours.skin=0.002"],
    "skin 0.01": ["neighbours.skin=0.01"],
    "servo speed 0.3": ["stages.1.servo.speed_fraction=0.3", "stages.2.servo.speed_fraction=0.3"],
    "inertial cap 0.2": ["stages.1.servo.inertial_cap=0.2", "stages.2.servo.inertial_cap=0.2"],
    "loose equilibrium": [f"stages.{k}.{key}" for k in (1, 2)
                          for key in ("tolerance=0.05", "unbalanced=0.05", "consecutive=3")],
    "load damping 0.1": ["stages.1.local_damping=0.1", "stages.2.local_damping=0.1"],
    "preset production": ["speed.preset=\"production\""],
    "preset quick": ["speed.preset=\"quick\""],
    # Combinations on top of the stability-bound settling step (dt_scale 8), which is cheap enough to be run
    # to the end on the CPU at CI size when the dt_scale 1 reference is not (docs/speed-accuracy.md).
    "dt8 + gravity x100": ["stages.0.dt_scale=8.0", "speed.gravity_factor=100.0"],
    "dt8 + drag x0.99/1us": ["stages.0.dt_scale=8.0", "stages.0.scale_interval=1.0"],
    "dt8 + settle damping 0.1": ["stages.0.dt_scale=8.0", "stages.0.local_damping=0.1"],
    "dt8 + gravity x100 + drag x0.99/1us": ["stages.0.dt_scale=8.0", "speed.gravity_factor=100.0",
                                             "stages.0.scale_interval=1.0"],
}
# The quick study varies around the quick preset: the options that dominate its cost.
QUICK_VARIANTS = {
    "settle dt_scale 4": ["stages.0.dt_scale=4.0"],
    "gravity x1000": ["speed.gravity_factor=1000.0"],
    "drag x0.95/0.08us": ["stages.0.scale_interval=0.08"],
    "preset production": ["speed.preset=\"production\""],
}
# Around the quick preset at full CI size, settling only (--base-preset quick --settle-only): the options that
# decide the settling's cost, moved towards the reference one at a time. With the paper's weak drag the
# settling does not finish on the CPU at CI size (docs/speed-accuracy.md), so this is what can be measured.
AROUND_QUICK_VARIANTS = {
    "tight settle tolerances": ["stages.0.ke_per_platelet=1e-9", "stages.0.max_speed=1e-4", "stages.0.unbalanced=0.01"],
    "drag x0.95/0.16us": ["stages.0.scale_interval=0.16"],
    "drag x0.95/0.64us": ["stages.0.scale_interval=0.64"],
    "settle dt_scale 4": ["stages.0.dt_scale=4.0"],
    "gravity x1000 + drag x0.95/0.16us": ["speed.gravity_factor=1000.0", "stages.0.scale_interval=0.16"],
}
# CUDA only: the precision mode is an environment variable of the backend.
CUDA_ENV_VARIANTS = {"mixed precision": {"CLAYDEM_GPU_PRECISION": "mixed"}}

NOT_IN_STUDY = {
    "platelet template resolution": "measured apart: coarser templates of 367 and 241 spheres recalibrated to the "
                                    "platelet-level targets (section \"The template's resolution\", session 15)",
    "energy drift": "a run writes kinetic energy only (series.csv), not the potential energy; measured apart by "
                    "bench/bench_energy_drift (section \"The step's energy error\", session 15)",
}


def base_sets(args):
    """The base protocol and the sample size."""
    s = [f"speed.preset=\"{'quick' if args.quick else args.base_preset}\"", "analysis.enabled=true",
         "analysis.interval_rows=1", "checkpoint.interval_seconds=300"]
    if args.quick:
        # ~15 platelets (half the CI cylinder's height at the same solid fraction), loading to 0.8 kPa and
        # unloading to 0.4 kPa, 10 us per target at most.
        s += ["scene.container.height=1.5", "stages.1.sigma_end=0.8", "stages.2.targets=[0.4]",
              "stages.1.max_time=10.0", "stages.2.max_time=10.0"]
    else:
        # The reference settles under real gravity: the fall over the mean spacing alone is ~390 us at CI
        # size; allow 10x.
        s += [f"stages.0.max_time={args.settle_max_time}"]
    if args.settle_only:
        # The loading is not part of this study: 1 us per target (and the run's cost is its settling's).
        s += ["stages.1.max_time=1.0", "stages.2.max_time=1.0"]
    return s


def case_file(args, name):
    return os.path.join(ROOT, "cases", args.size, f"{name}.toml")


def run_one(args, job):
    """Runs (or resumes, or just reads) one run; returns its directory."""
    out = job["dir"]
    done = os.path.join(out, "done.json")
    if os.path.exists(done):
        return out
    cmd = ["nice", "-n", str(args.nice), args.claydem, "run", case_file(args, job["case"]), "--backend", args.backend,
           "--threads", str(args.threads)]
    for s in job["sets"]:
        cmd += ["--set", s]
    resumed = os.path.exists(os.path.join(out, "checkpoint.bin"))
    cmd += ["--resume", out] if resumed else ["--out", out]
    if args.max_hours > 0:
        cmd += ["--max-hours", str(args.max_hours)]
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads), **job.get("env", {}))
    os.makedirs(os.path.dirname(out), exist_ok=True)
    t0 = time.time()
    log = out + ".log"
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
        # CPU seconds of this run alone (nice execs claydem, so the pid is claydem's): on a shared machine
        # the wall time measures the other jobs as much as the run.
        _, status, usage = os.wait4(proc.pid, 0)
        rc = os.waitstatus_to_exitcode(status)
    wall = time.time() - t0
    cpu = usage.ru_utime + usage.ru_stime
    walls_path = out + ".walls.json"
    attempts = json.load(open(walls_path)) if os.path.exists(walls_path) else []
    attempts = [a if isinstance(a, dict) else {"wall": a, "cpu": None, "rc": None} for a in attempts]  # older format
    attempts.append({"wall": wall, "cpu": cpu, "rc": rc})
    json.dump(attempts, open(walls_path, "w"))
    if rc == 0:
        json.dump({"rc": rc, "wall_seconds": sum(a["wall"] for a in attempts),
                   "cpu_seconds": (sum(a["cpu"] for a in attempts) if all(a["cpu"] is not None for a in attempts)
                                   else None), "attempts": len(attempts), "command": cmd},
                  open(done, "w"))
    elif rc != 75:
        print(f"speed_accuracy: run failed (exit {rc}): {log}", file=sys.stderr)
    return out


def read_csv(path):
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return list(csv.DictReader(row for row in f if not row.startswith("#")))


def metrics(run_dir):
    """What users read, from one run's outputs."""
    m = {"dir": run_dir, "finished": os.path.exists(os.path.join(run_dir, "done.json"))}
    if m["finished"]:
        d = json.load(open(os.path.join(run_dir, "done.json")))
        m["wall"] = d["wall_seconds"]
        m["cpu"] = d.get("cpu_seconds")  # absent in runs recorded before the script measured it
    stages = read_csv(os.path.join(run_dir, "stages.csv"))
    m["stage_wall"] = sum(float(r["wall_seconds"]) for r in stages)
    m["steps"] = sum(int(r["steps"]) for r in stages)
    for r in stages:
        if r["type"] == "settle":
            m["e_settled"] = float(r["void_ratio"])
            m["settled"] = r["criterion_met"] == "1"
            m["settle_time"] = float(r["sim_time_us"])
    m["e_load"] = [(r["stage"], float(r["target_kPa"]), float(r["void_ratio"]), r["criterion_met"] == "1")
                   for r in stages if r["type"] == "compress"]
    # K0 at each target end (series rows flagged stage_end with a target).
    series = read_csv(os.path.join(run_dir, "series.csv"))
    m["K0"] = [(float(r["target_kPa"]), float(r["K0"])) for r in series
               if r.get("stage_end") == "1" and float(r.get("target_kPa") or 0) > 0]
    # Contacts by class at the end of each stage (the last contacts.csv row of each stage index).
    last = {}
    for r in read_csv(os.path.join(run_dir, "contacts.csv")):
        last[int(r["stage"])] = r
    m["contacts"] = {k: (int(v["FF"]), int(v["EF"]), int(v["EE"])) for k, v in sorted(last.items())}
    fid = os.path.join(run_dir, "fidelity.txt")
    text = open(fid).read() if os.path.exists(fid) else ""
    k = re.search(r"largest platelet kinetic energy (\S+) fJ = (\S+) x the smallest barrier", text)
    if k:
        m["impact_fJ"], m["impact_barrier_ratio"] = float(k.group(1)), float(k.group(2))
    m["fidelity_errors"] = len(re.findall(r"ERROR", text))
    # How far the run got (also for a run that was stopped and not finished): the settle stage's rows.
    n = 31
    log = os.path.join(run_dir, "run.log")
    if os.path.exists(log):
        g = re.search(r"backend \S+, (\d+) platelets", open(log).read())
        n = int(g.group(1)) if g else n
    m["platelets"] = n
    settle_rows = [r for r in series if r["stage"] == "0"]
    m["settle_traj"] = [(float(r["time_us"]), float(r["void_ratio_sediment"])) for r in settle_rows]
    if settle_rows:
        last_row = settle_rows[-1]
        m["settle_reached_us"] = float(last_row["time_us"])
        m["settle_last_e"] = float(last_row["void_ratio_sediment"])
        m["settle_last_ke"] = float(last_row["kinetic_energy_fJ"]) / n
        m["settle_last_unbalanced"] = float(last_row["unbalanced_ratio"])
    cont = [r for r in read_csv(os.path.join(run_dir, "contacts.csv")) if r["stage"] == "0"]
    if cont:
        m["settle_last_contacts"] = (int(cont[-1]["FF"]), int(cont[-1]["EF"]), int(cont[-1]["EE"]))
    if not m["finished"]:
        walls_path = run_dir + ".walls.json"
        attempts = json.load(open(walls_path)) if os.path.exists(walls_path) else []
        # Attempts that ran (stopped: 75, diverged: 3); not the ones refused at the start (1, 2).
        ran = [a for a in attempts if isinstance(a, dict) and a.get("rc") in (0, 3, 75)]
        m["wall_so_far"] = sum(a["wall"] for a in ran)
        m["cpu_so_far"] = sum(a["cpu"] or 0 for a in ran)
        m["status"] = "diverged" if ran and ran[-1]["rc"] == 3 else "stopped (resumable)"
        logp = run_dir + ".log"
        g = re.findall(r"error: \[(\S+)\] step \d+ \(t (\S+) us\): the run diverged", open(logp).read()) \
            if os.path.exists(logp) else []
        if g:
            m["status"] = f"diverged at {g[-1][1]} µs ({g[-1][0]})"
    m["unvalidated"] = len(re.findall(r"WARNING: .* outside the validated range", text))
    return m


def mean(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return sum(xs) / len(xs) if xs else float("nan")


def spread(xs):
    xs = [x for x in xs if x is not None]
    if len(xs) < 2:
        return float("nan")
    mu = mean(xs)
    return math.sqrt(sum((x - mu) ** 2 for x in xs) / (len(xs) - 1))


def summarize(runs):
    """Mean over seeds of one variant of one case."""
    fin = [r for r in runs if r.get("finished")]
    s = {"n": len(runs), "finished": len(fin)}
    s["wall"] = mean([r.get("wall") for r in fin])
    s["cpu"] = mean([r.get("cpu") for r in fin])
    s["steps"] = mean([r.get("steps") for r in fin])
    # Speed is measured by CPU seconds where every run has them, else by wall seconds (noisier).
    s["cost"], s["cost_kind"] = (s["cpu"], "cpu") if fin and all(r.get("cpu") for r in fin) else (s["wall"], "wall")
    s["e_settled"] = mean([r.get("e_settled") for r in fin])
    s["e_settled_sd"] = spread([r.get("e_settled") for r in fin])
    s["settled"] = sum(1 for r in fin if r.get("settled"))
    loads = {}
    for r in fin:
        for stage, target, e, met in r["e_load"]:
            loads.setdefault(stage, []).append(e)
    s["e_load"] = {k: mean(v) for k, v in loads.items()}
    s["load_met"] = sum(1 for r in fin for t in r["e_load"] if t[3])
    s["load_all"] = sum(len(r["e_load"]) for r in fin)
    k0 = {}
    for r in fin:
        for target, v in r["K0"]:
            k0.setdefault(target, []).append(v)
    s["K0_last"] = mean(k0[max(k0)]) if k0 else float("nan")
    cont = [r["contacts"].get(0) for r in fin if r["contacts"].get(0)]
    s["contacts_settled"] = tuple(mean([c[i] for c in cont]) for i in range(3)) if cont else None
    s["impact_ratio"] = mean([r.get("impact_barrier_ratio") for r in fin])
    s["errors"] = sum(r["fidelity_errors"] for r in fin)
    s["settle_time"] = mean([r.get("settle_time") for r in fin])
    s["settle_cpu"] = mean([r["cpu"] * sum(float(x["wall_seconds"]) for x in read_csv(os.path.join(r["dir"], "stages.csv"))
                                           if x["type"] == "settle") / max(r["stage_wall"], 1e-9)
                            for r in fin if r.get("cpu")])
    s["settle_wall"] = mean([sum(float(x["wall_seconds"]) for x in read_csv(os.path.join(r["dir"], "stages.csv"))
                              if x["type"] == "settle") for r in fin])
    # A run that did not finish (stopped, resumable): how far its settling got, and what it cost so far.
    s["unfinished"] = [r for r in runs if not r.get("finished")]
    s["runs"] = runs
    return s


def study_markers(label):
    """The comment lines that enclose study block `label` in a page."""
    return f"<!-- study:{label}:begin -->", f"<!-- study:{label}:end -->"


def read_study_block(text, label):
    """The text between the `study:<label>` markers of a page's text, or None when the page has no such block."""
    begin, end = study_markers(label)
    if begin not in text or end not in text:
        return None
    return text[text.index(begin) + len(begin):text.index(end)]


def write_study_block(md, label, block):
    """Puts `block` between the `study:<label>` markers of the page `md` (appended with them when absent)."""
    begin, end = study_markers(label)
    text = open(md).read() if os.path.exists(md) else "# Speed and accuracy\n"
    if begin in text and end in text:
        text = text[:text.index(begin) + len(begin)] + "\n" + block + text[text.index(end):]
    else:
        text += f"\n{begin}\n{block}{end}\n"
    open(md, "w").write(text)


def fmt(x, f="{:.3g}"):
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f.format(x)


def write_outputs(args, label, table, base_name, png, md):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = []
    base_desc = "the \"quick\" preset (NOT the reference)" if args.quick else "the reference (speed.preset = \"reference\")"
    lines.append(f"Study `{label}`: cases {', '.join(args.cases)} at size `{args.size}`"
                 f"{' reduced to ~15 platelets (scene.container.height = 1.5)' if args.quick else ''}, backend "
                 f"{args.backend}, {args.threads} thread(s) per run, seeds {', '.join(map(str, args.seeds))}; base: "
                 f"{base_desc}. Command: `{' '.join(['/usr/bin/python3', 'bench/speed_accuracy.py'] + sys.argv[1:])}`. "
                 "Wall times are on the machine that ran it, niced, with other jobs running: read ratios, not seconds.")
    lines.append("")
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for case in args.cases:
        base = table[case][base_name]
        lines.append(f"**Case {case}** (base: {base['finished']}/{base['n']} runs finished; settled e "
                     f"{fmt(base['e_settled'], '{:.3f}')} ± {fmt(base['e_settled_sd'], '{:.3f}')} over seeds)")
        lines.append("")
        lines.append("| variant | runs done | wall s | CPU s | steps | speed-up | settled (of done) | settled e | "
                     "Δe settled | e per load/unload step | max \\|Δe\\| load | K0 last | FF/EF/EE settled | "
                     "impact/barrier | fidelity errors |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for name, s in table[case].items():
            # CPU seconds when both sides have them for every run, else wall seconds on both sides.
            kind = "cpu" if s["cost_kind"] == base["cost_kind"] == "cpu" else "wall"
            speed = base[kind] / s[kind] if s[kind] and s[kind] > 0 else float("nan")
            de = (s["e_settled"] - base["e_settled"]) / base["e_settled"] if base["e_settled"] else float("nan")
            dl = [abs(v - base["e_load"][k]) / base["e_load"][k] for k, v in s["e_load"].items()
                  if k in base["e_load"] and base["e_load"][k]]
            dload = max(dl) if dl else float("nan")
            loads = (" ".join(f"{v:.3f}" for v in s["e_load"].values()) + f" ({s['load_met']}/{s['load_all']} in "
                     "equilibrium)") if s["e_load"] else "–"
            c = s["contacts_settled"]
            cs = "/".join(f"{x:.1f}" for x in c) if c else "–"
            lines.append(f"| {name} | {s['finished']}/{s['n']} | {fmt(s['wall'], '{:.0f}')} | {fmt(s['cpu'], '{:.0f}')} | "
                         f"{fmt(s['steps'], '{:.3g}')} | {fmt(speed, '{:.2f}')} ({kind}) | "
                         f"{s['settled']} | {fmt(s['e_settled'], '{:.3f}')} | {fmt(100 * de, '{:+.1f}%')} | {loads} | "
                         f"{fmt(100 * dload, '{:.1f}%')} | {fmt(s['K0_last'])} | {cs} | {fmt(s['impact_ratio'])} | "
                         f"{s['errors']} |")
            if name != base_name and not math.isnan(speed) and not math.isnan(de):
                ax.scatter(speed, 100 * abs(de), marker="o" if case == "A" else "s", color="C0" if case == "A" else "C1")
                ax.annotate(f"{case}: {name}", (speed, 100 * abs(de)), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        if not math.isnan(base["e_settled_sd"]) and base["e_settled"]:
            ax.axhline(100 * base["e_settled_sd"] / base["e_settled"], ls=":", color="C0" if case == "A" else "C1",
                       lw=1, label=f"{case}: seed spread of the base")
        lines.append("")
    lines.append("Not in this study: " + "; ".join(f"{k} ({v})" for k, v in NOT_IN_STUDY.items()) + ".")
    ax.set_xscale("log")
    ax.set_xlabel("speed-up against the base (CPU or wall time ratio, see the table)")
    ax.set_ylabel("|Δ settled e| against the base (%)")
    ax.set_title(f"speed against error ({label}; base: {'quick preset' if args.quick else 'reference'})", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    block = "\n".join(lines) + f"\n\n![speed against error]({os.path.basename(png)})\n"
    write_study_block(md, label, block)
    json.dump(table, open(os.path.join(args.runs, label, "summary.json"), "w"), indent=1, default=str)
    print(block)


def max_traj_error(run, ref):
    """Largest |e_run(t) - e_ref(t)| / e_ref(t) of the settle stage over the times both reached (series rows
    of the run, the reference interpolated), and that common time."""
    a, b = run.get("settle_traj") or [], ref.get("settle_traj") or []
    if len(a) < 2 or len(b) < 2:
        return float("nan"), 0.0
    t_end = min(a[-1][0], b[-1][0])
    worst = 0.0
    for t, e in a:
        if t > t_end:
            break
        k = next((i for i, (tb, _) in enumerate(b) if tb >= t), len(b) - 1)
        (t0, e0), (t1, e1) = b[max(k - 1, 0)], b[k]
        er = e0 + (e1 - e0) * ((t - t0) / (t1 - t0) if t1 > t0 else 0.0)
        worst = max(worst, abs(e - er) / er)
    return worst, t_end


def agreement_time(run, ref, rel=1e-3):
    """Simulated time (us) up to which the run's settling e(t) stays within rel of the reference's at every
    common series row (both runs write rows at the same times)."""
    b = dict(ref.get("settle_traj") or [])
    t_ok = 0.0
    for t, e in run.get("settle_traj") or []:
        if t not in b:
            continue
        if abs(e - b[t]) > rel * b[t]:
            break
        t_ok = t
    return t_ok


def write_full_outputs(args, label, table, base_name, png, md):
    """The full study: errors and speed-ups against --compare-base (the reference when it finished), the
    unfinished reference's progress, and the trajectory error against the reference where gravity is real."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cmp_name = args.compare_base or base_name
    lines = [f"Study `{label}`: cases {', '.join(args.cases)} at size `{args.size}`, backend {args.backend}, "
             f"{args.threads} thread(s) per run, niced, seeds {', '.join(map(str, args.seeds))}; errors and speed-ups "
             f"against **{cmp_name}**. Command: `{' '.join(['/usr/bin/python3', 'bench/speed_accuracy.py'] + sys.argv[1:])}`. "
             "CPU seconds are this run's own (getrusage), on a shared 2-core machine. Δe and speed-up: against the "
             f"mean over the seeds of {cmp_name}; variants ran the first seed only.", ""]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    points = 0
    for case in args.cases:
        rows = table[case]
        ref = rows[base_name]
        cmp = rows.get(cmp_name, ref)
        ref_run = (ref["runs"] or [{}])[0]
        lines.append(f"**Case {case}**")
        lines.append("")
        for u in ref["unfinished"]:
            lines.append(f"The reference (seed {os.path.basename(u['dir']).rsplit('_s', 1)[-1]}) did **not finish**: "
                         f"its settling reached {fmt(u.get('settle_reached_us'), '{:.4g}')} µs simulated in "
                         f"{fmt(u.get('cpu_so_far'), '{:.0f}')} CPU s (settle max_time {args.settle_max_time:g} µs); there "
                         f"e (sediment) = {fmt(u.get('settle_last_e'), '{:.3f}')}, KE/platelet "
                         f"{fmt(u.get('settle_last_ke'))} fJ (criterion < 1e-9), unbalanced ratio "
                         f"{fmt(u.get('settle_last_unbalanced'))} (< 0.01), FF/EF/EE "
                         f"{'/'.join(map(str, u.get('settle_last_contacts', ('–',) * 3)))}.")
            lines.append("")
        lines.append("| variant | finished | settled (criterion met) | time to settle µs | settle CPU s | total CPU s | "
                     "speed-up (CPU) | settled e | Δe settled | e(t) as the base's first seed (within 0.1 %) until µs | "
                     "FF/EF/EE settled | e per load/unload target (in equilibrium) | max \\|Δe\\| load | K0 last | "
                     "impact/barrier | fidelity errors |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for name, s in rows.items():
            r0 = (s["runs"] or [{}])[0]
            if s["finished"]:
                speed = cmp["cpu"] / s["cpu"] if cmp.get("finished") and s["cpu"] else float("nan")
                de = (s["e_settled"] - cmp["e_settled"]) / cmp["e_settled"] if cmp.get("finished") else float("nan")
                dl = [abs(v - cmp["e_load"][k]) / cmp["e_load"][k] for k, v in s["e_load"].items()
                      if k in cmp.get("e_load", {}) and cmp["e_load"][k]]
                dload = max(dl) if dl else float("nan")
                loads = (" ".join(f"{v:.3f}" for v in s["e_load"].values()) +
                         f" ({s['load_met']}/{s['load_all']})") if s["e_load"] else "–"
            else:
                speed = de = dload = float("nan")
                loads = "–"
            t_agree = agreement_time(r0, ref_run) if name != base_name else float("nan")
            c = s["contacts_settled"] or r0.get("settle_last_contacts")
            cs = "/".join(f"{x:.0f}" for x in c) if c else "–"
            lines.append(
                f"| {name} | {s['finished']}/{s['n']}{'' if s['finished'] else ', ' + r0.get('status', '')} | {s['settled']} | {fmt(s['settle_time'], '{:.4g}')} | "
                f"{fmt(s['settle_wall'], '{:.0f}') if False else fmt(s.get('settle_cpu'), '{:.0f}')} | "
                f"{fmt(s['cpu'], '{:.0f}') if s['finished'] else '≥ ' + fmt(r0.get('cpu_so_far'), '{:.0f}')} | "
                f"{fmt(speed, '{:.2f}')} | {fmt(s['e_settled'], '{:.3f}') if s['finished'] else '(' + fmt(r0.get('settle_last_e'), '{:.3f}') + ' at ' + fmt(r0.get('settle_reached_us'), '{:.4g}') + ' µs)'} | "
                f"{fmt(100 * de, '{:+.1f}%')} | {fmt(t_agree, '{:.4g}')} | {cs} | {loads} | "
                f"{fmt(100 * dload, '{:.1f}%')} | {fmt(s['K0_last'])} | {fmt(s['impact_ratio'])} | {s['errors']} |")
            if name != cmp_name and not math.isnan(speed) and not math.isnan(de):
                ax.scatter(speed, 100 * abs(de), marker="o" if case == "A" else "s", color="C0" if case == "A" else "C1")
                ax.annotate(f"{case}: {name}", (speed, 100 * abs(de)), fontsize=6, xytext=(3, 3),
                            textcoords="offset points")
                points += 1
        if cmp.get("finished", 0) >= 2 and cmp["e_settled"] and not math.isnan(cmp["e_settled_sd"]):
            ax.axhline(100 * cmp["e_settled_sd"] / cmp["e_settled"], ls="--", lw=1, color="C3",
                       label=f"{case}: seed spread of {cmp_name} (sd, {cmp['finished']} seeds)")
        lines.append("")
    lines.append("Not in this study: " + "; ".join(f"{k} ({v})" for k, v in NOT_IN_STUDY.items()) + ".")
    ax.axhline(2.0, ls=":", color="0.5", lw=1, label="2 % (the issue's tolerance)")
    ax.set_xscale("log")
    ax.set_xlabel(f"speed-up against {cmp_name} (CPU seconds of the whole run)")
    ax.set_ylabel(f"|Δ settled e| against {cmp_name} (%)")
    ax.set_title(f"speed against error ({label})", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    # The settling of every run against simulated time: e (sediment) and kinetic energy per platelet.
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for case in args.cases:
        for k, (name, s) in enumerate(table[case].items()):
            for j, r in enumerate(s["runs"]):
                series = [x for x in read_csv(os.path.join(r["dir"], "series.csv")) if x["stage"] == "0"]
                if not series:
                    continue
                t = [float(x["time_us"]) for x in series]
                seed = os.path.basename(r["dir"]).rsplit("_s", 1)[-1]
                lab = f"{case} {name} s{seed}" + ("" if r.get("finished") else f" ({r.get('status', 'not finished')})")
                ax1.plot(t, [float(x["void_ratio_sediment"]) for x in series], color=f"C{k}", lw=1,
                         ls=["-", "--", ":"][j % 3], label=lab)
                ax2.semilogy(t, [max(float(x["kinetic_energy_fJ"]) / r.get("platelets", 31), 1e-14) for x in series],
                             color=f"C{k}", lw=1, ls=["-", "--", ":"][j % 3])
    ax1.set_xscale("log")
    ax2.set_xscale("log")
    ax1.set_xlabel("simulated time in the settle stage (µs)")
    ax2.set_xlabel("simulated time in the settle stage (µs)")
    ax1.set_ylabel("e (from the sediment height)")
    ax2.set_ylabel("kinetic energy per platelet (fJ)")
    ax2.axhline(1e-9, color="0.5", ls=":", lw=1)
    ax2.text(1.0, 1e-9, "reference criterion 1e-9 fJ", fontsize=7, va="bottom")
    ax1.legend(fontsize=6)
    ax1.set_title(f"settling ({label})", fontsize=9)
    fig.tight_layout()
    png2 = png[:-4] + "-settling.png"
    fig.savefig(png2, dpi=110)
    plt.close(fig)
    speed_png = (f"![speed against error]({os.path.basename(png)})\n\n" if points else
                 "(No speed-against-error plot: no variant finished against a finished base.)\n\n")
    if not points and os.path.exists(png):
        os.remove(png)
    block = "\n".join(lines) + "\n\n" + speed_png + f"![settling against time]({os.path.basename(png2)})\n"
    write_study_block(md, label, block)
    json.dump({c: {k: {kk: vv for kk, vv in v.items() if kk not in ("runs", "unfinished")} for k, v in t.items()}
               for c, t in table.items()}, open(os.path.join(args.runs, label, "summary.json"), "w"), indent=1,
              default=str)
    print(block)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--claydem", default=os.path.join(ROOT, "build", "claydem"))
    p.add_argument("--backend", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--size", default="ci", choices=["ci", "reduced"])
    p.add_argument("--cases", nargs="+", default=["A", "B"])
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="run.seed values (default 11 12 13; quick: 11 12)")
    p.add_argument("--quick", action="store_true", help="~15 platelets around the quick preset (see the docstring)")
    p.add_argument("--variants", nargs="*", default=None, help="only these variant names (default: all)")
    p.add_argument("--jobs", type=int, default=2, help="runs at once")
    p.add_argument("--threads", type=int, default=1, help="threads per run")
    p.add_argument("--nice", type=int, default=10)
    p.add_argument("--max-hours", type=float, default=0.0, help="passed to claydem run (stop cleanly; rerun to resume)")
    p.add_argument("--settle-max-time", type=float, default=2000.0, help="us, settle limit of the full study")
    p.add_argument("--runs", default=os.path.join(ROOT, "runs", "speed_accuracy"))
    p.add_argument("--doc", default=os.path.join(ROOT, "docs", "speed-accuracy.md"))
    p.add_argument("--base-seeds-only-variants", type=int, default=1,
                   help="seeds for each variant (the base runs all --seeds; variants the first N)")
    p.add_argument("--compare-base", default=None,
                   help="variant the errors and speed-ups are measured against (default: the base); for a reference "
                        "that did not finish, a finished variant shown to follow it (docs/speed-accuracy.md)")
    p.add_argument("--base-preset", default="reference", choices=["reference", "production", "quick"],
                   help="the base protocol of the full study (default: the reference)")
    p.add_argument("--settle-only", action="store_true", help="measure the settling only (loading 1 us per target)")
    p.add_argument("--no-run", action="store_true", help="only read the runs already there and write the tables")
    p.add_argument("--skip-base", action="store_true",
                   help="do not run the base here (another invocation runs it); still read it for the tables")
    args = p.parse_args()
    if args.seeds is None:
        args.seeds = [11, 12] if args.quick else [11, 12, 13]
    label = ("quick" if args.quick else "full") + f"-{args.size}-{args.backend}"
    variants = dict(QUICK_VARIANTS if args.quick else FULL_VARIANTS)
    if not args.quick and args.base_preset != "reference":
        label += f"-around-{args.base_preset}" + ("-settle" if args.settle_only else "")
        variants = dict(AROUND_QUICK_VARIANTS) if args.base_preset == "quick" else {}
    if not args.quick and args.backend == "cuda":
        variants.update({k: [] for k in CUDA_ENV_VARIANTS})
    if args.variants is not None:
        variants = {k: v for k, v in variants.items() if k in args.variants}
    base_name = ("base (quick preset)" if args.quick else
                 "reference" if args.base_preset == "reference" else f"base ({args.base_preset} preset)")
    jobs = []
    for case in args.cases:
        for name, sets in [(base_name, [])] + list(variants.items()):
            seeds = args.seeds if name == base_name else args.seeds[:args.base_seeds_only_variants]
            for seed in seeds:
                tag = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")
                jobs.append({"case": case, "variant": name, "seed": seed,
                             "sets": base_sets(args) + [f"run.seed={seed}"] + sets,
                             "env": CUDA_ENV_VARIANTS.get(name, {}),
                             "dir": os.path.join(args.runs, label, f"{case}_{tag}_s{seed}")})
    print(f"speed_accuracy: {len(jobs)} runs, {args.jobs} at once, {args.threads} thread(s) each -> {args.runs}/{label}")
    if args.no_run:
        jobs_to_run = []
    else:
        jobs_to_run = [j for j in jobs if not (args.skip_base and j["variant"] == base_name)]
    with cf.ThreadPoolExecutor(max_workers=args.jobs) as ex:
        futures = {ex.submit(run_one, args, j): j for j in jobs_to_run}
        for f in cf.as_completed(futures):
            j = futures[f]
            m = metrics(f.result())
            print(f"  {j['case']} {j['variant']} seed {j['seed']}: finished {m['finished']}, wall "
                  f"{fmt(m.get('wall'), '{:.0f}')} s, settled e {fmt(m.get('e_settled'), '{:.3f}')}", flush=True)
    table = {}
    for case in args.cases:
        table[case] = {}
        for name in [base_name] + list(variants):
            runs = [metrics(j["dir"]) for j in jobs if j["case"] == case and j["variant"] == name]
            table[case][name] = summarize(runs)
    png = os.path.join(os.path.dirname(args.doc), f"speed-accuracy-{label}.png")
    (write_outputs if args.quick else write_full_outputs)(args, label, table, base_name, png, args.doc)


if __name__ == "__main__":
    main()
