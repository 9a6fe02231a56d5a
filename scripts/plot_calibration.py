#!/usr/bin/env python3
"""Plot a claydem calibration: mean platelet-level normal force vs separation per class, +/- one standard
deviation over the sampled orientations, with the targets (r0, F_A, F_R) and the achieved values marked.

usage: plot_calibration.py curves_X.csv summary_X.csv out.png

Both CSVs are written by `claydem calibrate` (units: um, nN).
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

CLASSES = ["FF", "EF", "EE", "FW", "EW"]


def read_curves(path):
    data = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            d = data.setdefault(row["class"], {k: [] for k in ("s", "mean", "std", "min", "max")})
            d["s"].append(float(row["s_um"]))
            d["mean"].append(float(row["mean_nN"]))
            d["std"].append(float(row["std_nN"]))
            d["min"].append(float(row["min_nN"]))
            d["max"].append(float(row["max_nN"]))
    return {k: {q: np.array(v) for q, v in d.items()} for k, d in data.items()}


def read_summary(path):
    with open(path) as f:
        return {row["class"]: row for row in csv.DictReader(f)}


def main():
    if len(sys.argv) != 4:
        print(__doc__)
        return 2
    curves, summary, out = read_curves(sys.argv[1]), read_summary(sys.argv[2]), sys.argv[3]
    case = next(iter(summary.values()))["case"]
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    for ax, cls in zip(axes.flat, CLASSES):
        c, s = curves[cls], summary[cls]
        fa_t, fr_t, r0_t = float(s["F_A_target_nN"]), float(s["F_R_target_nN"]), float(s["r0_target_um"])
        x = c["s"] * 1e3  # nm
        ax.fill_between(x, c["min"], c["max"], color="0.85", label="min..max over samples")
        ax.fill_between(x, c["mean"] - c["std"], c["mean"] + c["std"], color="tab:blue", alpha=0.35,
                        label="mean \u00b1 std")
        ax.plot(x, c["mean"], color="tab:blue", lw=1.5, label="mean")
        ax.axhline(0, color="k", lw=0.6)
        ax.axhline(fa_t, color="tab:red", ls="--", lw=0.8, label=f"F_A target {fa_t:g} nN")
        if fr_t > 0:
            ax.axhline(fr_t, color="tab:green", ls="--", lw=0.8, label=f"F_R target {fr_t:g} nN")
        ax.axvline(r0_t * 1e3, color="tab:purple", ls=":", lw=0.8, label=f"r0 target {r0_t * 1e3:g} nm")
        ax.plot([float(s["r0_um"]) * 1e3], [0], "o", color="tab:purple", ms=5)
        ax.plot([float(s["s_A_um"]) * 1e3], [float(s["F_A_nN"])], "v", color="tab:red", ms=6)
        if fr_t > 0:
            ax.plot([float(s["s_R_um"]) * 1e3], [float(s["F_R_nN"])], "^", color="tab:green", ms=6)
        spread = 100 * float(s["std_at_min_nN"]) / abs(fa_t)
        ax.set_title(f"case {case} {cls}: A={float(s['A_nN']):.4g} nN, B={float(s['B_nN']):.3g} nN, "
                     f"\u2113={float(s['ell_um']) * 1e3:.4g} nm\nstd at minimum {spread:.1f}% of |F_A|",
                     fontsize=9)
        lo = 1.8 * fa_t
        hi = max(4 * fr_t, 2.5 * abs(fa_t)) if fr_t > 0 else 2.5 * abs(fa_t)
        ax.set_ylim(lo, hi)
        ax.set_xlim(1.0, 8.0)
        ax.set_xlabel("separation s (nm)")
        ax.set_ylabel("normal force on platelet (nN, + repulsive)")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
        if fr_t > 0:
            # Inset-free zoom hint: the hump is small against F_A; show it in a second axis scale.
            ax2 = ax.inset_axes([0.45, 0.08, 0.5, 0.3])
            ax2.plot(x, c["mean"], color="tab:blue", lw=1)
            ax2.fill_between(x, c["mean"] - c["std"], c["mean"] + c["std"], color="tab:blue", alpha=0.3)
            ax2.axhline(fr_t, color="tab:green", ls="--", lw=0.8)
            ax2.axhline(0, color="k", lw=0.5)
            ax2.set_xlim(float(s["s_A_um"]) * 1e3 + 0.5, 8.0)
            ax2.set_ylim(-1.5 * fr_t, 2.0 * fr_t)
            ax2.tick_params(labelsize=6)
            ax2.set_title("repulsive hump", fontsize=6)
    ax = axes.flat[5]
    ax.axis("off")
    lines = [f"case {case}: target vs achieved (mean curve)", ""]
    lines.append(f"{'class':<5} {'r0 nm':>7} {'F_A nN':>9} {'F_R nN':>9} {'std@min':>8}")
    for cls in CLASSES:
        s = summary[cls]
        lines.append(f"{cls:<5} {float(s['r0_um']) * 1e3:7.4f} {float(s['F_A_nN']):9.4g} {float(s['F_R_nN']):9.4g} "
                     f"{100 * float(s['std_at_min_nN']) / abs(float(s['F_A_target_nN'])):7.1f}%")
    lines.append("")
    lines.append("targets: " + ", ".join(
        f"{c} ({float(summary[c]['r0_target_um']) * 1e3:g} nm, {float(summary[c]['F_A_target_nN']):g}, "
        f"{float(summary[c]['F_R_target_nN']):g})" for c in CLASSES[:3]))
    lines.append("FW uses the FF targets, EW the EF targets")
    ax.text(0.0, 1.0, "\n".join(lines), family="monospace", fontsize=9, va="top")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
