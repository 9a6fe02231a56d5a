#!/usr/bin/env python3
"""Settled void ratio against the sample's weight and the platelets' impact speed (docs/speed-accuracy.md, "Weight and
impact speed"), from kept run directories: the gravity factor and the settling drag each ran with, the terminal speed
they give a lone platelet, the largest platelet kinetic energy against the law's smallest barrier (fidelity.txt) and
the settled e (stages.csv). Prints a markdown table and draws settled e against that energy ratio.

    /usr/bin/python3 scripts/weight_impact.py RUN_DIR [RUN_DIR ...] [--png docs/speed_accuracy/weight_impact.png]

Every RUN_DIR needs case.resolved.toml, stages.csv with a settle row, and fidelity.txt. A settle that stopped at
its max_time without meeting its criterion is listed as NOT settled (drawn as x).
"""
import argparse
import csv
import math
import os
import re
import sys
import tomllib

PAPER = {"A": 3.0, "B": 15.0}


def facts(run):
    """{case, size, seed, gravity_factor, drag /us, terminal um/us, ke_ratio, e, platelets} of RUN; ValueError names the
    file that lacks what is needed."""
    case_file, stages, fidelity = (os.path.join(run, f) for f in ("case.resolved.toml", "stages.csv", "fidelity.txt"))
    for f in (case_file, stages, fidelity):
        if not os.path.exists(f):
            raise ValueError(f"{f}: missing (not a kept run directory?)")
    case = tomllib.load(open(case_file, "rb"))
    m = re.match(r"(ci|reduced|paper)_([A-F])", case["run"]["name"])
    if not m:
        raise ValueError(f"{case_file}: run.name '{case['run']['name']}' is not like reduced_B")
    settle = next((s for s in case["stages"] if s["type"] == "settle"), None)
    if settle is None:
        raise ValueError(f"{case_file}: no settle stage")
    drag = -math.log(settle["scale_factor"]) / settle["scale_interval"]
    g = case["speed"]["gravity_factor"]
    gravity = case.get("physics", {}).get("gravity", 1e-5)  # um/us^2 (claydem's default: 10 m/s^2)
    rows = [r for r in csv.DictReader(l for l in open(stages) if not l.startswith("#")) if r["type"] == "settle"]
    if not rows:
        raise ValueError(f"{stages}: no settle row (the settle stage has not ended)")
    ke = re.search(r"largest platelet kinetic energy ([0-9.e+-]+) fJ = ([0-9.e+-]+) x the smallest barrier \((\w+)",
                   open(fidelity).read())
    if not ke:
        raise ValueError(f"{fidelity}: no 'largest platelet kinetic energy' line")
    log = open(os.path.join(run, "run.log")).read() if os.path.exists(os.path.join(run, "run.log")) else ""
    n = re.search(r"(\d+) platelets \(", log)
    return {"run": run, "size": m.group(1), "case": m.group(2), "seed": case["run"]["seed"], "gravity_factor": g,
            "drag": drag, "terminal": g * gravity / drag, "ke": float(ke.group(1)), "ke_ratio": float(ke.group(2)),
            "barrier": ke.group(3), "e": float(rows[-1]["void_ratio"]), "settled": rows[-1]["criterion_met"] == "1",
            "t_us": float(rows[-1]["sim_time_us"]), "platelets": int(n.group(1)) if n else None}


def table(fs):
    out = ["| run | case | size (platelets) | seed | gravity × | drag /µs | terminal speed µm/µs | largest KE / barrier | "
           "settled e | paper |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for f in sorted(fs, key=lambda f: (f["case"], f["size"], -f["gravity_factor"], f["drag"], f["seed"])):
        out.append(f"| `{os.path.relpath(f['run'])}` | {f['case']} | {f['size']} ({f['platelets']}) | {f['seed']} | "
                   f"{f['gravity_factor']:g} | {f['drag']:.3g} | {f['terminal']:.3g} | {f['ke_ratio']:.3g} ({f['barrier']}) | "
                   + (f"**{f['e']:.3g}**" if f["settled"] else f"{f['e']:.3g} (NOT settled: stopped at {f['t_us']:g} µs)")
                   + f" | ≈ {PAPER[f['case']]:g} |")
    return "\n".join(out)


def plot(fs, path):
    """Two panels: settled e against the gravity factor (marker size: the drag), and against the largest kinetic
    energy over the smallest barrier; colour by gravity, marker by case, hollow for full size, x for not settled."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.2), sharey=True)
    colours = {4000.0: "tab:red", 400.0: "tab:blue", 40.0: "tab:green"}
    markers = {"A": "s", "B": "o"}
    for ax, key in zip(axes, ("gravity_factor", "ke_ratio")):
        for f in fs:
            x, c = f[key], colours.get(f["gravity_factor"], "k")
            if not f["settled"]:  # stopped at max_time: its e is a bound (the sample was still moving), drawn as x
                ax.scatter(x, f["e"], marker="x", color=c)
                continue
            size = 40 * (1 + math.log10(max(f["drag"], 0.1) / 0.128)) if key == "gravity_factor" else 40
            ax.scatter(x, f["e"], s=size, marker=markers.get(f["case"], "^"),
                       facecolors="none" if f["size"] == "paper" else c, edgecolors=c)
            if key == "ke_ratio":
                ax.annotate(f"{f['case']} s{f['seed']}{' full' if f['size'] == 'paper' else ''}", (x, f["e"]),
                            textcoords="offset points", xytext=(5, 3), fontsize=7)
        for case, e in PAPER.items():
            ax.axhline(e, ls=":", color="grey")
            ax.text(0.01, e + 0.2, f"paper {case} ≈ {e:g}", fontsize=7, color="grey", transform=ax.get_yaxis_transform())
        ax.set_xscale("log")
    axes[0].set_xlabel("gravity factor (marker size grows with the settling drag)")
    axes[1].set_xlabel("largest platelet kinetic energy while settling / smallest barrier of the law")
    axes[0].set_ylabel("settled void ratio e")
    handles = [plt.Line2D([], [], ls="", marker="o", color=c, label=f"gravity ×{g:g}") for g, c in colours.items()]
    handles += [plt.Line2D([], [], ls="", marker=m, color="k", label=f"case {c}") for c, m in markers.items()]
    handles += [plt.Line2D([], [], ls="", marker="o", mfc="none", color="k", label="full size (hollow)")]
    axes[1].legend(handles=handles, fontsize=7, loc="upper right")
    sizes = sorted({f"{f['size']} ({f['platelets']})" for f in fs})
    fig.suptitle(f"Settled e against the weight and the impact energy, quick preset's settling otherwise: {', '.join(sizes)}",
                 fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--png", default=None, help="draw settled e against the energy ratio into this file")
    a = ap.parse_args(argv)
    try:
        fs = [facts(r) for r in a.runs]
    except ValueError as e:
        print(f"weight_impact: {e}", file=sys.stderr)
        return 2
    print(table(fs))
    if a.png:
        plot(fs, a.png)
        print(f"\nwrote {a.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
