#!/usr/bin/python3
"""Compression curve of a claydem run: void ratio e against log sigma_v, loading and unloading.

Needs matplotlib (Debian: python3-matplotlib; use /usr/bin/python3 where a pyenv python lacks it).
Usage: scripts/plot_compression.py RUN_DIR [RUN_DIR ...] [-o out.png] [--all-rows]

Reads RUN_DIR/stages.csv (and series.csv), through the claydem Python module when build/python holds it. Each point is the end of one target of a compress stage:
sigma_v the top platen's normal stress (kPa, mean over the target's last check interval), e the void ratio of
the sample between the platens. Targets that ended at their max_time (criterion_met = 0) are drawn hollow;
points with sigma_v <= 0 (platen held by adhesion) are left out. --all-rows also draws every series row of
the compress stages as a thin line (the path between equilibria). The settled void ratio (end of the last
settle stage, from the sediment height) is a dotted line. Several runs are overlaid, labelled by directory.
"""
import argparse
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    with open(path) as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    head, body = rows[0], rows[1:]
    return [dict(zip(head, r)) for r in body]


def claydem_module():
    """The claydem Python module (build/python of this checkout, or on sys.path), or None."""
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "build", "python"))
    try:
        import claydem
        return claydem
    except ImportError:
        return None


def read_run(run):
    """series rows and stages rows of a run directory, as dicts: through the claydem module when it can be
    imported (its readers skip the provenance lines and type the values), else the CSVs directly."""
    has_stages = os.path.exists(os.path.join(run, "stages.csv"))
    claydem = claydem_module()
    if claydem is not None:
        columns = claydem.read_series(run)
        n = len(next(iter(columns.values()))) if columns else 0
        series = [{k: v[i] for k, v in columns.items()} for i in range(n)]
        return series, claydem.read_stages(run) if has_stages else []
    return read_csv(os.path.join(run, "series.csv")), read_csv(os.path.join(run, "stages.csv")) if has_stages else []


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("-o", "--out", default=None, help="PNG (default RUN_DIR/compression.png)")
    ap.add_argument("--all-rows", action="store_true")
    ap.add_argument("--settled-from", default=None,
                    help="run whose settle stage gives the settled e line (when the compression ran from its poses)")
    a = ap.parse_args()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for run in a.runs:
        series, stages = read_run(run)
        met = [s for s in stages if s["type"] == "compress"]
        label = os.path.basename(os.path.normpath(run))
        if a.all_rows:
            path = [r for r in series if float(r["target_kPa"]) > 0 and float(r["sigma_top_kPa"]) > 0]
            ax.plot([float(r["sigma_top_kPa"]) for r in path], [float(r["void_ratio_platens"]) for r in path], "-",
                    lw=0.5, alpha=0.4)
        if met:  # one point per target: stress (mean over its last check interval) and e, from stages.csv
            sig = [float(m["sigma_top_kPa"]) for m in met]
            e = [float(m["void_ratio"]) for m in met]
            ok = [int(m["criterion_met"]) == 1 for m in met]
        else:  # no stages.csv yet (run in progress): the target-end rows of the series
            ends = [r for r in series if float(r["stage_end"]) == 1 and float(r["target_kPa"]) > 0]
            sig = [float(r["sigma_top_kPa"]) for r in ends]
            e = [float(r["void_ratio_platens"]) for r in ends]
            ok = [True] * len(ends)
        keep = [i for i, v in enumerate(sig) if v > 0]
        line, = ax.plot([sig[i] for i in keep], [e[i] for i in keep], "-", lw=1.2, label=label)
        for i in keep:
            ax.plot([sig[i]], [e[i]], "o", color=line.get_color(), mfc=line.get_color() if ok[i] else "white", ms=5)
        settled = [m for m in stages if m["type"] == "settle"]
        if not settled and a.settled_from:
            settled = [m for m in read_run(a.settled_from)[1] if m["type"] == "settle"]
        if settled:
            es = float(settled[-1]["void_ratio"])
            ax.axhline(es, color=line.get_color(), ls=":", lw=0.8)
            ax.annotate(f"settled e = {es:.2f}", (0.02, es), xycoords=("axes fraction", "data"), fontsize=8,
                        color=line.get_color(), va="bottom")
    ax.set_xscale("log")
    ax.set_xlabel("vertical stress on the top platen sigma_v (kPa)")
    ax.set_ylabel("void ratio e")
    ax.set_title("one-dimensional compression (filled: equilibrium reached)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    out = a.out or os.path.join(a.runs[0], "compression.png")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
