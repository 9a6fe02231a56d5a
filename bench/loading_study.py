#!/usr/bin/env python3
"""The loading half of the speed-accuracy study (issue 11): each loading option alone, over whole programmes.

The settling decides most of the answer and varies from seed to seed (docs/speed-accuracy.md), so the loading
options are compared on ONE settled sample per case: every run branches from the settle-stage snapshot of
session 6's validation run (bench/study_runs/validation_ci/ci_<case>, seed 11, the quick preset), through the
case's loading programme with up to 4000 us per load target, via cases/branch/<case>_loading.toml. The base is
the quick preset's loading; each variant moves one option to the reference's value (the paper's protocol), and
"reference loading" moves all of them at once. Runs go to --runs/<case>_<variant>; a finished run is read, not
rerun; a stopped one (checkpoint.bin, no done.json) is resumed.

    /usr/bin/python3 bench/loading_study.py --cases B --jobs 2 --max-hours 1      # run (or resume) and tabulate
    /usr/bin/python3 bench/loading_study.py --cases B --no-run                     # only rewrite the table

It writes a table per case into docs/speed-accuracy.md between the `study:loading-ci-cpu` markers and a plot
of e against log sigma of every variant (docs/speed-accuracy-loading-<case>.png).
"""
import argparse
import concurrent.futures as cf
import math
import os
import sys
import types

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import speed_accuracy as sa  # noqa: E402  (run_one, metrics, read_csv, write_study_block)

ROOT = sa.ROOT
# Branch stages: 0 = load, 1 = unload. The reference values are the "reference" preset's
# (host/stages/presets.cpp): dt_scale 1, local damping 0.02, tolerance 0.02 / unbalanced 0.01 / 5 checks,
# inertial cap 1e-3.
BOTH = (0, 1)
VARIANTS = {
    "base (quick loading)": [],
    "cap 0.001 (ref)": [f"stages.{k}.servo.inertial_cap=0.001" for k in BOTH],
    "dt_scale 1 (ref)": [f"stages.{k}.dt_scale=1.0" for k in BOTH],
    # The servo updates every `interval` steps with a gain per update (host/stages/servo.cpp), so a 3x smaller
    # step makes its loop act 3x as often in simulated time; interval 60 keeps the loop's period of dt_scale 3.
    "dt_scale 1 + servo interval 60": [f"stages.{k}.{key}" for k in BOTH for key in ("dt_scale=1.0", "servo.interval=60")],
    "damping 0.02 (ref)": [f"stages.{k}.local_damping=0.02" for k in BOTH],
    "tight equilibrium (ref)": [f"stages.{k}.{key}" for k in BOTH
                                for key in ("tolerance=0.02", "unbalanced=0.01", "consecutive=5")],
    # The same loading with the step changed by 1e-6 of itself: how far a perturbation that changes no option
    # moves the loaded e of this sample (the chaotic spread, against which an option's effect is read).
    "base, dt x(1+1e-6)": ["time.dt=5.00005e-05"],
    "base, dt x(1-1e-6)": ["time.dt=4.99995e-05"],
    "base, dt x(1+2e-6)": ["time.dt=5.0001e-05"],
    "base, dt x(1-2e-6)": ["time.dt=4.9999e-05"],
    "cap 0.005": [f"stages.{k}.servo.inertial_cap=0.005" for k in BOTH],
    "cap 0.2": [f"stages.{k}.servo.inertial_cap=0.2" for k in BOTH],
    # The servo's stress filter (session 9, default 20 contact periods) off: each servo period's mean stress.
    "servo filter 0": [f"stages.{k}.servo.filter=0" for k in BOTH],
}
# Every loading option at the reference's value, the servo's loop period kept (interval 60, see above).
VARIANTS["reference loading"] = [s for name in ("cap 0.001 (ref)", "dt_scale 1 + servo interval 60", "damping 0.02 (ref)",
                                                "tight equilibrium (ref)") for s in VARIANTS[name]]
# The production preset's loading, taken from the preset itself (host/stages/presets.cpp): the branch cases give no
# loading option of their own, so the preset switch changes only the loading (local damping 0.05, tolerances 0.03 /
# 0.02 / 4 checks; dt_scale 3 and the inertial cap 0.02 are quick's; the resolved cases differ in nothing else,
# checked in session 15); with the same step perturbations as the base, to read it against the sample's spread.
PRODUCTION = ['speed.preset="production"']
VARIANTS["production loading"] = PRODUCTION
for tag, dt in (("1+1e-6", "5.00005e-05"), ("1-1e-6", "4.99995e-05"), ("1+2e-6", "5.0001e-05"), ("1-2e-6", "4.9999e-05")):
    VARIANTS[f"production, dt x({tag})"] = PRODUCTION + [f"time.dt={dt}"]
# Production's loading with ONE option moved to the reference's value (session 21): which of them makes
# production's A end 28 % looser than the reference loading (docs/speed-accuracy.md, "The reference loading").
for ref_name in ("cap 0.001 (ref)", "dt_scale 1 + servo interval 60", "damping 0.02 (ref)", "tight equilibrium (ref)"):
    VARIANTS[f"production + {ref_name}"] = PRODUCTION + VARIANTS[ref_name]
# ... and the one that moved A most (tight equilibrium) again with the step perturbations: its spread.
for tag, dt in (("1+1e-6", "5.00005e-05"), ("1-1e-6", "4.99995e-05")):
    VARIANTS[f"production + tight equilibrium (ref), dt x({tag})"] = (VARIANTS["production + tight equilibrium (ref)"]
                                                                     + [f"time.dt={dt}"])
# Session 22: four more of the tight tolerances and two more of production itself, perturbed the same way, to tell
# a 0.4 shift of A's mean (2.76 -> 2.35 over three runs) from the 0.6-1.1 spread of single runs.
for tag, dt in (("1+2e-6", "5.0001e-05"), ("1-2e-6", "4.9999e-05"), ("1+3e-6", "5.00015e-05"), ("1-3e-6", "4.99985e-05")):
    VARIANTS[f"production + tight equilibrium (ref), dt x({tag})"] = (VARIANTS["production + tight equilibrium (ref)"]
                                                                     + [f"time.dt={dt}"])
for tag, dt in (("1+3e-6", "5.00015e-05"), ("1-3e-6", "4.99985e-05")):
    VARIANTS[f"production, dt x({tag})"] = PRODUCTION + [f"time.dt={dt}"]
# Session 27: an eighth and ninth production run a case, against the references' six (B's mean moved 0.07 with one).
for tag, dt in (("1+4e-6", "5.0002e-05"), ("1-4e-6", "4.9998e-05")):
    VARIANTS[f"production, dt x({tag})"] = PRODUCTION + [f"time.dt={dt}"]
# The two that moved A most, together (the reference less dt_scale 1 and the damping), and the cap again perturbed.
VARIANTS["production + cap 0.001 + tight equilibrium"] = (PRODUCTION + VARIANTS["cap 0.001 (ref)"]
                                                          + VARIANTS["tight equilibrium (ref)"])
VARIANTS["production + cap 0.001 (ref), dt x(1+1e-6)"] = (VARIANTS["production + cap 0.001 (ref)"]
                                                         + ["time.dt=5.00005e-05"])
VARIANTS["production + cap 0.001 + tight equilibrium, dt x(1+1e-6)"] = (
    VARIANTS["production + cap 0.001 + tight equilibrium"] + ["time.dt=5.00005e-05"])
# The reference loading with the step changed by 1e-6 of itself (session 17): the reference's own chaotic spread.
VARIANTS["reference loading, dt x(1+1e-6)"] = VARIANTS["reference loading"] + ["time.dt=5.00005e-05"]
# A third (session 21): every production variant of A spread 0.6-0.9 in e over perturbed runs, so the first two
# references' 1.2 % may understate the reference's own spread.
VARIANTS["reference loading, dt x(1-1e-6)"] = VARIANTS["reference loading"] + ["time.dt=4.99995e-05"]
# A fourth (session 22): the third ended 0.97 above the first two, so three runs measure the reference's spread only
# roughly.
VARIANTS["reference loading, dt x(1+2e-6)"] = VARIANTS["reference loading"] + ["time.dt=5.0001e-05"]
# A fifth (session 24, for B): B's three references spread 0.94 in e at 12.8 kPa.
VARIANTS["reference loading, dt x(1-2e-6)"] = VARIANTS["reference loading"] + ["time.dt=4.9999e-05"]
# A sixth and seventh (session 26): the standard errors of five references (~0.2 in e, ~8 % of e at 12.8 kPa) are
# what keeps a preset's 2 % unresolved.
VARIANTS["reference loading, dt x(1+3e-6)"] = VARIANTS["reference loading"] + ["time.dt=5.00015e-05"]
VARIANTS["reference loading, dt x(1-3e-6)"] = VARIANTS["reference loading"] + ["time.dt=4.99985e-05"]
# Session 25: the servo's speed limit (speed_fraction: 0.1 by default and in every preset; the validated range is
# <= 0.1) at 0.3 on production's loading, with the same step perturbations, read against production's own five runs.
SERVO_SPEED_03 = [f"stages.{k}.servo.speed_fraction=0.3" for k in BOTH]
VARIANTS["production + servo speed 0.3"] = PRODUCTION + SERVO_SPEED_03
for tag, dt in (("1+1e-6", "5.00005e-05"), ("1-1e-6", "4.99995e-05"), ("1+2e-6", "5.0001e-05"), ("1-2e-6", "4.9999e-05")):
    VARIANTS[f"production + servo speed 0.3, dt x({tag})"] = PRODUCTION + SERVO_SPEED_03 + [f"time.dt={dt}"]
BASE = "base (quick loading)"


def slug(name):
    return "".join(c if c.isalnum() or c in ".-" else "_" for c in name).strip("_")


def table(args, case, results):
    base = results.get(BASE)
    base_e = {t: e for _, t, e, _ in base["e_load"]} if base else {}
    lines = [f"**Case {case}** — from `bench/study_runs/validation_ci/ci_{case}/snapshot_0000_settle.h5` "
             f"(settled e {args.settled_e.get(case, float('nan')):.3f}); e at each target (load … unload), "
             f"Δ against the base at the last load target; `–` after a value: target not met within its time.",
             "",
             "| variant | status | CPU s | steps | e per target | Δe at top target | FF/EF/EE at top | K0 at top |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in VARIANTS:
        m = results.get(name)
        if not m:
            continue
        status = "finished" if m["finished"] else m.get("status", "not started")
        if not m["finished"] and "settle_reached_us" in m:  # the branch's stage 0 is its load stage
            status += f", at {m['settle_reached_us']:.0f} µs e {m['settle_last_e']:.3f}"
        cpu = m.get("cpu") if m["finished"] else m.get("cpu_so_far")
        es = " ".join(f"{e:.3f}{'' if met else '–'}" for _, _, e, met in m["e_load"]) or "–"
        loads = [(t, e) for st, t, e, _ in m["e_load"] if st.startswith("load")]
        top = max(loads)[0] if loads else None
        d = "–"
        if top is not None and top in base_e and name != BASE and len(loads) == len([x for x in base["e_load"]
                                                                                      if x[0].startswith("load")]):
            d = f"{100 * (dict(loads)[top] - base_e[top]) / base_e[top]:+.1f} %"
        c = m["contacts"].get(0) if m["finished"] else None  # the branch's stage 0 is its load stage
        k0 = [v for t, v in m["K0"] if top is not None and abs(t - top) < 1e-9]
        lines.append(f"| {name} | {status} | {sa.fmt(cpu, '{:.0f}')} | {m['steps']:.3g} | {es} | {d} | "
                     f"{'/'.join(map(str, c)) if c else '–'} | {sa.fmt(k0[-1] if k0 else None, '{:.2f}')} |")
    return lines


def plot(case, results, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name, m in results.items():
        pts = [(t, e) for st, t, e, _ in m["e_load"] if st.startswith("load")]
        un = [(t, e) for st, t, e, _ in m["e_load"] if st.startswith("unload")]
        if not pts:
            continue
        line, = ax.plot([math.log10(t) for t, _ in pts], [e for _, e in pts], "o-", label=name)
        if un:
            ax.plot([math.log10(pts[-1][0])] + [math.log10(t) for t, _ in un], [pts[-1][1]] + [e for _, e in un],
                    "s--", color=line.get_color(), alpha=0.6)
    ax.set_xlabel("log10 σ (kPa)")
    ax.set_ylabel("void ratio e")
    ax.set_title(f"CI case {case}: loading options from one settled sample")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--claydem", default=os.path.join(ROOT, "build", "claydem"))
    p.add_argument("--cases", nargs="+", default=["B"])
    p.add_argument("--variants", nargs="*", default=None, help="only these variant names (default: all)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--nice", type=int, default=10)
    p.add_argument("--max-hours", type=float, default=0.0)
    p.add_argument("--runs", default=os.path.join(ROOT, "runs", "loading"))
    p.add_argument("--doc", default=os.path.join(ROOT, "docs", "speed-accuracy.md"))
    p.add_argument("--no-run", action="store_true")
    p.add_argument("--label", default="loading-ci-cpu",
                   help="the study block in --doc to (re)write, and the plots' name (default: loading-ci-cpu)")
    args = p.parse_args()
    names = args.variants or list(VARIANTS)
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        sys.exit(f"loading_study: unknown variant(s) {unknown}; known: {list(VARIANTS)}")
    run_args = types.SimpleNamespace(claydem=args.claydem, backend="cpu", threads=args.threads, nice=args.nice,
                                     max_hours=args.max_hours, size="branch")
    jobs = [{"case": f"{c}_loading", "dir": os.path.join(args.runs, f"{c}_{slug(n)}"), "letter": c, "name": n,
             "sets": VARIANTS[n] + ["analysis.enabled=true", "analysis.interval_rows=1",
                                    "checkpoint.interval_seconds=300"]} for c in args.cases for n in names]
    if not args.no_run:
        with cf.ThreadPoolExecutor(max_workers=args.jobs) as pool:
            list(pool.map(lambda j: sa.run_one(run_args, j), jobs))
    args.settled_e = {}
    for c in args.cases:
        st = sa.read_csv(os.path.join(ROOT, "bench", "study_runs", "validation_ci", f"ci_{c}", "stages.csv"))
        args.settled_e[c] = next((float(r["void_ratio"]) for r in st if r["type"] == "settle"), float("nan"))
    lines = [f"Study `{args.label}`: CI size (31 platelets), CPU, {args.threads} thread per run, beside other "
             f"runs (read CPU seconds, not wall). Command: `/usr/bin/python3 bench/loading_study.py "
             f"{' '.join(sys.argv[1:])}`.", ""]
    for c in args.cases:
        results = {j["name"]: sa.metrics(j["dir"]) for j in jobs if j["letter"] == c and os.path.isdir(j["dir"])}
        lines += table(args, c, results) + [""]
        stem = "speed-accuracy-loading" if args.label == "loading-ci-cpu" else f"speed-accuracy-{args.label}"
        png = os.path.join(os.path.dirname(args.doc), f"{stem}-{c}.png")
        plot(c, results, png)
        lines.append(f"![e against log sigma, case {c}]({stem}-{c}.png)")
        lines.append("")
    text = "\n".join(lines)
    print(text)
    sa.write_study_block(args.doc, args.label, text)


if __name__ == "__main__":
    main()
