#!/usr/bin/python3
"""Pictures of claydem runs (paper Figs 7-16), from run directories.

    /usr/bin/python3 scripts/plots/make_figures.py RUN_DIR [RUN_DIR ...] --out DIR [--label NAME ...]

Needs numpy, matplotlib and h5py (Debian: python3-numpy python3-matplotlib python3-h5py; use /usr/bin/python3
where another python3 comes first on PATH). Reads, per run:
  series.csv                      e, stresses, K0 (every series row)
  contacts.csv                    contact counts per class during the run ([analysis] enabled = true)
  analysis/summary.csv            one row per analysed snapshot (`claydem analyze RUN_DIR`)
  analysis/<snapshot>.*           contacts, platelets, stack sizes, JSON of the last snapshot
  template.h5, snapshot_*.h5      for the cross-section
Writes into DIR:
  e_log_sigma.png      e against log sigma_v for every run, and K0 (Figs 7, 9, 10)
  contacts.png         FF / EF / EE / FW / EW contacts against sigma_v (Figs 8, 11)
  stacks.png           stacks, free platelets, bodies; coordination per platelet and per body (Fig 14)
  stack_sizes.png      N(>=L) on log-log axes with the fitted line N ~ L^-D (Fig 16)
  ff_separation.png    histogram of FF separations (Fig 13)
  cross_section.png    a vertical slice of the sample, every stack in its own colour (Fig 15)
When a run has no compression yet (no vertical stress on a platen), the stress axis is replaced by time and the
picture says so.
"""
import argparse
import csv
import glob
import json
import math
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

CLASS_COLOURS = {"FF": "tab:blue", "EF": "tab:orange", "EE": "tab:green", "FW": "tab:purple", "EW": "tab:brown"}


def read_csv(path):
    """CSV with a header row (lines starting with '#' skipped) -> dict of column -> numpy array (float where
    possible, else str)."""
    if not os.path.exists(path):
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    if len(rows) < 1:
        return None
    head, body = rows[0], rows[1:]
    out = {}
    for k, name in enumerate(head):
        col = [r[k] if k < len(r) else "" for r in body]
        try:
            out[name] = np.array([float(v) if v != "" else np.nan for v in col])
        except ValueError:
            out[name] = np.array(col)
    out["_rows"] = len(body)
    return out


class Run:
    def __init__(self, path, label=None):
        self.path = path.rstrip("/")
        self.label = label or os.path.basename(self.path)
        self.series = read_csv(os.path.join(self.path, "series.csv"))
        self.contacts = read_csv(os.path.join(self.path, "contacts.csv"))
        self.summary = read_csv(os.path.join(self.path, "analysis", "summary.csv"))
        self.stages = read_csv(os.path.join(self.path, "stages.csv"))
        if self.series is None:
            raise SystemExit(f"{self.path}: no series.csv (not a claydem run directory?)")

    def sigma_v(self, table):
        """Applied vertical stress (kPa): the top platen's, which the servo controls. For snapshot rows
        written when a load step reached its target (names like load_0.4kPa) the target itself."""
        top = table.get("sigma_top_kPa")
        if top is None:
            return None
        top = top.copy()
        if "snapshot" in table:
            for k, name in enumerate(table["snapshot"]):
                m = re.search(r"_([0-9.eE+-]+)kPa$", str(name))
                if m:
                    top[k] = float(m.group(1))
        return top

    def equilibrium_points(self):
        """(sigma, e, K0, label, met) at the end of each load step: stages.csv when it lists compress rows,
        else the analysed snapshots written at each target (analysis/summary.csv)."""
        st = self.stages
        if st is not None and "type" in st and (st["type"] == "compress").any():
            m = (st["type"] == "compress") & (st["sigma_top_kPa"] > 0)
            stage = np.array([str(n).split("@")[0] for n in st["stage"][m]])  # "load@0.1kPa" -> "load"
            return st["sigma_top_kPa"][m], st["void_ratio"][m], None, stage, st["criterion_met"][m] > 0, "stages.csv"
        sm = self.summary
        if sm is not None and sm["_rows"] > 0:
            names = np.array([str(n) for n in sm["snapshot"]])
            m = np.array([bool(re.search(r"kPa$", n)) for n in names])
            if m.any():
                sv = self.sigma_v(sm)
                stage = np.array([n.split("_", 2)[2].rsplit("_", 1)[0] if n.count("_") >= 3 else n for n in names])
                return sv[m], sm["void_ratio"][m], sm["K0"][m], stage[m], np.ones(m.sum(), bool), "snapshots at each target"
        return None

    def series_at(self, steps, column):
        """Series column at the rows nearest the given steps."""
        s = self.series["step"]
        idx = np.array([int(np.argmin(np.abs(s - st))) for st in steps], dtype=int)
        return self.series[column][idx]

    def compressed(self):
        """True when some series row has a compression stress on the top platen (a compression stage ran)."""
        top = self.series.get("sigma_top_kPa")
        return top is not None and np.nanmax(np.abs(top)) > 0

    def void_ratio(self):
        ep, es = self.series.get("void_ratio_platens"), self.series.get("void_ratio_sediment")
        if self.compressed() and ep is not None and np.nanmax(ep) > 0:
            return ep, "platens"
        return es, "sediment height"

    def analysis_file(self, suffix, which="peak"):
        """An analysed snapshot's file: "peak" = the one at the highest target stress (the paper's "ultimate
        stress" pictures), falling back to the last; "last" = the last one."""
        files = sorted(glob.glob(os.path.join(self.path, "analysis", "snapshot_*" + suffix)))
        if not files:
            return None
        if which == "peak":
            best, bs = files[-1], -1.0
            for f in files:
                m = re.search(r"_([0-9.eE+-]+)kPa" + re.escape(suffix) + "$", f)
                if m and float(m.group(1)) > bs:
                    best, bs = f, float(m.group(1))
            return best
        return files[-1]


def x_axis(run, table):
    """(x values, label, log?) for a table: vertical stress when the run was compressed, else time."""
    if run.compressed():
        if "sigma_top_kPa" in table:
            sv = run.sigma_v(table)
        else:
            sv = run.series_at(table["step"], "sigma_top_kPa")
        return sv, r"applied vertical stress $\sigma_v$ (kPa)", True
    return table["time_us"], "time (µs)  [no compression stage in this run: against time]", False


def note(ax, text):
    ax.text(0.02, 0.02, text, transform=ax.transAxes, fontsize=7, color="0.35", va="bottom")


def fig_e_log_sigma(runs, out):
    fig, (ax, axk) = plt.subplots(1, 2, figsize=(10, 4.2))
    any_comp = any(r.compressed() for r in runs)
    skipped = []
    for r in runs:
        if any_comp and not r.compressed():  # settling only: its time axis does not belong on the sigma axis
            skipped.append(r.label)
            continue
        e, src = r.void_ratio()
        k0 = r.series.get("K0")
        if r.compressed():
            sv = r.sigma_v(r.series)
            ok = sv > 0
            (line,) = ax.semilogx(sv[ok], e[ok], "-", lw=0.6, alpha=0.45)
            c = line.get_color()
            if k0 is not None:
                axk.semilogx(sv[ok], k0[ok], ".", ms=2, alpha=0.3, color=c)
            eq = r.equilibrium_points()
            if eq is not None:
                x, y, k, stage, met, where = eq
                for j, name in enumerate(dict.fromkeys(stage)):
                    m = stage == name
                    # One legend entry per run (its colour); the styles are told once, in the panel's note.
                    ax.semilogx(x[m], y[m], "s--" if "unload" in name else "o-", ms=5, color=c,
                                label=r.label if j == 0 else None)
                    if (~met[m]).any():
                        ax.semilogx(x[m][~met[m]], y[m][~met[m]], "x", color="k", ms=7)
                    if k is not None:
                        axk.semilogx(x[m], k[m], "o-", ms=5, color=c)
            sm = r.summary
            if (eq is None or eq[2] is None) and sm is not None and sm["_rows"] > 0:
                # K0 at the analysed snapshots (written when each load step reached its target).
                ks = r.sigma_v(sm)
                m = np.array([str(n).endswith("kPa") for n in sm["snapshot"]])
                if m.any():
                    axk.semilogx(ks[m], sm["K0"][m], "o-", ms=5, color=c)
        else:
            ax.plot(r.series["time_us"], e, "-", label=f"{r.label}: settling only (e from {src})")
            if k0 is not None:
                axk.plot(r.series["time_us"], k0, "-", label=r.label)
    if any_comp:
        ax.set_xlabel(r"applied vertical stress $\sigma_v$ (kPa, top platen)")
        axk.set_xlabel(r"applied vertical stress $\sigma_v$ (kPa, top platen)")
        axk.axhline(0.85, color="0.6", ls="--", lw=1)
        axk.text(0.98, 0.85, "paper: 0.85", transform=axk.get_yaxis_transform(), ha="right", va="bottom", fontsize=7)
        note(axk, "dots: every series row (transients); markers: at each load step")
        note(ax, "lines: series rows; o: load, s: unload targets; "
                 "x: not in equilibrium")
        if skipped:
            ax.text(0.02, 0.02, "not plotted (settling only so far): " + "; ".join(skipped), transform=ax.transAxes,
                    fontsize=6, va="bottom")
    else:
        ax.set_xlabel("time (µs)")
        axk.set_xlabel("time (µs)")
        note(ax, "no compression stage in these runs yet: e against time")
        note(axk, "no compression: K0 = sigma_h / sigma_v of the settling sediment")
    ax.set_ylabel("void ratio e (from the platens)" if any_comp else "void ratio e")
    axk.set_ylabel(r"$K_0 = \sigma_h / \sigma_v$")
    ax.set_title("(a) one-dimensional compression (Figs 7, 9, 10)", fontsize=9)
    axk.set_title("(b) K0", fontsize=9)
    if any_comp:  # one entry per run, beside the panels, so that six cases and their seeds hide no data
        fig.set_size_inches(12.5, 4.6)
        fig.legend(*ax.get_legend_handles_labels(), loc="center right", fontsize=7, frameon=False)
        fig.tight_layout(rect=(0, 0, 0.8, 1))
    else:
        ax.legend(fontsize=6)
        axk.legend(fontsize=6)
        fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def contact_table(r):
    """Contact counts per row: contacts.csv of the run (every series row), else analysis/summary.csv."""
    if r.contacts is not None and r.contacts["_rows"] > 0:
        return r.contacts, "contacts.csv (during the run)"
    if r.summary is not None and r.summary["_rows"] > 0:
        return r.summary, "analysis/summary.csv (snapshots)"
    return None, None


def fig_contacts(runs, out):
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 4), squeeze=False)
    for ax, r in zip(axes[0], runs):
        t, src = contact_table(r)
        if t is None:
            ax.text(0.5, 0.5, "no contact data\n(enable [analysis] or run claydem analyze)", ha="center",
                    transform=ax.transAxes)
            continue
        x, xl, logx = x_axis(r, t)
        order = np.arange(len(x))  # in time order: unloading runs back along the stress axis (Fig 12)
        for cls in ["FF", "EF", "EE", "FW", "EW"]:
            if cls in t:
                (ax.semilogx if logx else ax.plot)(x[order], t[cls][order], "o-" if logx else "-", ms=3,
                                                   color=CLASS_COLOURS[cls], label=cls)
        if "cohesive_FF" in t:
            (ax.semilogx if logx else ax.plot)(x[order], t["cohesive_FF"][order], "--", color="tab:blue",
                                               label="cohesive FF")
        ax.set_xlabel(xl if logx else "time (µs)")
        ax.set_ylabel("contacts")
        ax.set_title(f"{r.label}: contacts by class (Figs 8, 11)", fontsize=9)
        ax.legend(fontsize=7)
        note(ax, f"from {src}" + ("" if logx else "; no compression yet: against time"))
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig_stacks(runs, out):
    fig, (ax, axz) = plt.subplots(1, 2, figsize=(10, 4.2))
    for k, r in enumerate(runs):
        t, src = contact_table(r)
        if t is None or "stacks" not in t:
            continue
        x, xl, logx = x_axis(r, t)
        c = f"C{k}"
        plot = ax.semilogx if logx else ax.plot
        plotz = axz.semilogx if logx else axz.plot
        plot(x, t["stacks"], "o-", ms=3, color=c, label=f"{r.label}: stacks")
        plot(x, t["free_platelets"], "s--", ms=3, color=c, label=f"{r.label}: free platelets")
        plot(x, t["bodies"], "^:", ms=3, color=c, label=f"{r.label}: bodies")
        plotz(x, t["coordination"], "o-", ms=3, color=c, label=f"{r.label}: per platelet")
        plotz(x, t["body_coordination"], "s--", ms=3, color=c, label=f"{r.label}: per body")
        ax.set_xlabel(xl if logx else "time (µs)")
        axz.set_xlabel(xl if logx else "time (µs)")
        if not logx:
            note(ax, "no compression yet: against time")
    ax.set_ylabel("number")
    axz.set_ylabel("mean coordination number")
    ax.set_title("(a) stacks, free platelets, bodies (Fig 14a)", fontsize=9)
    axz.set_title("(b) coordination (Fig 14b)", fontsize=9)
    ax.legend(fontsize=7)
    axz.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig_stack_sizes(runs, out):
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for r in runs:
        jpath = r.analysis_file(".json")
        if not jpath:
            continue
        j = json.load(open(jpath))
        d = j["stack_size_distribution"]
        L, N = np.array(d["L"], float), np.array(d["N_ge"], float)
        (line,) = ax.loglog(L, N, "o", label=f"{r.label} ({j['snapshot']})")
        f = j["fractal_fit"]
        # No fit is written as D = null (never 0); a 2-point fit has no error (D_stderr null).
        if f.get("D") is not None and f["points"] >= 2:
            Lf = np.array([f["L_lo"], f["L_hi"]], float)
            err = f" ± {f['D_stderr']:.2f}" if f.get("D_stderr") is not None else " (2 points, no error)"
            ax.loglog(Lf, 10 ** f["log10_N1"] * Lf ** (-f["D"]), "-", color=line.get_color(),
                      label=f"fit L={f['L_lo']}..{f['L_hi']}: D = {f['D']:.2f}{err}")
        else:
            note(ax, f"{r.label}: fewer than 2 sizes in the fit range, no fit")
    # The paper's tentative D = 2.5 for reference.
    xs = np.array([1, 10.0])
    ax.loglog(xs, ax.get_ylim()[1] * xs ** -2.5, ":", color="0.5", label="slope -2.5 (paper)")
    ax.set_xlabel("stack size L (platelets; free platelet = 1)")
    ax.set_ylabel(r"N($\geq$L) bodies")
    ax.set_title("stack-size distribution (Fig 16)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig_ff_separation(runs, out):
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    seps = []
    for r in runs:
        cpath = r.analysis_file(".contacts.csv")
        c = read_csv(cpath) if cpath else None
        if c is not None and c["_rows"] > 0:
            v = c["ff_separation_um"]
            seps.append(v[np.isfinite(v)])
    top = max([0.006] + [float(np.max(v)) + 0.0004 for v in seps if len(v)])
    bins = np.arange(min([0.0] + [float(np.min(v)) - 0.0002 for v in seps if len(v)]), min(top, 0.0122), 0.0002)
    for r in runs:
        # At the highest stress and, when the run went on (unloading), at its end: Fig 13 (a) and (b).
        paths = list(dict.fromkeys(p for p in (r.analysis_file(".contacts.csv"), r.analysis_file(".contacts.csv", "last")) if p))
        for k, cpath in enumerate(paths):
            c = read_csv(cpath)
            if c is None or c["_rows"] == 0:
                continue
            sep = c["ff_separation_um"]
            sep = sep[np.isfinite(sep)]
            stem = os.path.basename(cpath)[: -len(".contacts.csv")]
            ax.hist(sep, bins=bins, histtype="step", lw=1.5, ls="-" if k == 0 else "--",
                    label=f"{r.label} {stem}: {len(sep)} FF contacts")
    ax.axvline(0.002, color="0.5", ls="--", lw=1)
    ax.text(0.002, 1.0, r" $r_0$", transform=ax.get_xaxis_transform(), va="top", fontsize=8)
    # The definition the analysis used (analysis.ff_separation): "paper" = the shorter of the two
    # centre-to-mid-plane distances, "mean" = their mean; both less the thickness.
    defs = set()
    for r in runs:
        jpath = r.analysis_file(".json")
        if jpath:
            defs.add(json.load(open(jpath)).get("options", {}).get("ff_separation", "mean (before issue 16)"))
    how = ", ".join(sorted(defs)) if defs else "?"
    ax.set_xlabel(f"FF separation (µm): COM to the other's mid-plane, less the thickness [{how}]")
    ax.set_ylabel("FF contacts")
    ax.set_title("face-to-face separations (Fig 13)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def hexagon_corners(R):
    a = np.radians(np.arange(6) * 60.0)
    return np.stack([R * np.cos(a), R * np.sin(a), np.zeros(6)], axis=1)


def quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def stack_colours(stack_ids):
    rng = np.random.default_rng(1)
    ids = sorted(set(int(s) for s in stack_ids if s >= 0))
    cmap = plt.get_cmap("tab20")
    perm = rng.permutation(max(len(ids), 1))
    return {s: cmap(perm[k] % 20) for k, s in enumerate(ids)}


def fig_cross_section(run, out, slab=0.25):
    ppath = run.analysis_file(".platelets.csv")
    if not ppath:
        return False
    p = read_csv(ppath)
    stem = os.path.basename(ppath)[: -len(".platelets.csv")]
    snap = os.path.join(run.path, stem + ".h5")
    import h5py

    with h5py.File(snap, "r") as f:
        quat = f["platelets/quat"][:]
        pos = f["platelets/pos"][:]
    th, R = 0.04, 0.5
    tpath = os.path.join(run.path, "template.h5")
    if os.path.exists(tpath):
        with h5py.File(tpath, "r") as t:
            off, rad = t["offset"][:], t["radius"][:]
            th = float(t.attrs.get("thickness_um", th))
            # offset holds every template variant one after the other (attribute "variants"); radii are shared.
            rad_all = np.tile(rad, len(off) // len(rad))
            R = float(np.max(np.hypot(off[:, 0], off[:, 1]) + rad_all))
    stacks = p["stack"].astype(int)
    colours = stack_colours(stacks)
    y0 = float(np.median(pos[:, 1]))
    corners = hexagon_corners(R)
    fig, (ax, axp) = plt.subplots(1, 2, figsize=(11, 5.5))
    cut_polys, cut_cols, proj_polys, proj_cols = [], [], [], []
    for i in range(len(pos)):
        M = quat_matrix(quat[i])
        n = M[:, 2]
        col = colours.get(stacks[i], (0.75, 0.75, 0.75, 1.0))
        # (b) every platelet: its outline (hexagon with thickness) projected on the x-z plane.
        c3 = pos[i] + corners @ M.T
        top, bot = c3 + 0.5 * th * n, c3 - 0.5 * th * n
        pts = np.concatenate([top, bot])[:, [0, 2]]
        # Convex hull of the projected prism (12 points), by angle about the centroid after a monotone chain.
        proj_polys.append(convex_hull(pts))
        proj_cols.append(col)
        # (a) the slice y = y0: intersection of the mid-plane hexagon with the plane, thickened by the
        # platelet's thickness in the plane of the cut.
        seg = []
        for k in range(6):
            a, b = c3[k], c3[(k + 1) % 6]
            da, db = a[1] - y0, b[1] - y0
            if da == db or da * db > 0:
                continue
            s = da / (da - db)
            seg.append(a + s * (b - a))
        if len(seg) >= 2:
            a, b = seg[0][[0, 2]], seg[1][[0, 2]]
            # The slab |(x - c).n| <= t/2 cut by y = y0 is a strip of half-width t/2 / |n_xz| along n_xz.
            nxz = np.array([n[0], n[2]])
            ln = max(np.linalg.norm(nxz), 0.05)
            off2 = 0.5 * th * nxz / (ln * ln)
            cut_polys.append([a + off2, b + off2, b - off2, a - off2])
            cut_cols.append(col)
    ax.add_collection(PolyCollection(cut_polys, facecolors=cut_cols, edgecolors="k", linewidths=0.2))
    axp.add_collection(PolyCollection(proj_polys, facecolors=[(*c[:3], 0.55) for c in proj_cols],
                                      edgecolors="k", linewidths=0.2))
    for a in (ax, axp):
        a.set_xlim(pos[:, 0].min() - R, pos[:, 0].max() + R)
        a.set_ylim(min(0, pos[:, 2].min() - R), pos[:, 2].max() + R)
        a.set_aspect("equal")
        a.set_xlabel("x (µm)")
        a.set_ylabel("z (µm)")
    j = json.load(open(run.analysis_file(".json")))
    ax.set_title(f"(a) slice y = {y0:.2f} µm: {len(cut_polys)} platelets cut (Fig 15)", fontsize=9)
    axp.set_title(f"(b) all {len(pos)} platelets projected on x-z", fontsize=9)
    fig.suptitle(f"{run.label} {stem} ({j['stage']}): {j['stacks']} stacks in colour "
                 f"(largest {j['largest_stack']}), {j['free_platelets']} free platelets grey", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return True


def convex_hull(pts):
    pts = sorted(map(tuple, pts))
    if len(pts) <= 2:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="claydem run directories")
    ap.add_argument("--out", required=True, help="folder for the PNGs")
    ap.add_argument("--label", action="append", help="legend label per run (repeat, in order)")
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    labels = a.label or []
    runs = [Run(p, labels[k] if k < len(labels) else None) for k, p in enumerate(a.runs)]
    made = []
    for name, fn in [("e_log_sigma.png", fig_e_log_sigma), ("contacts.png", fig_contacts), ("stacks.png", fig_stacks),
                     ("stack_sizes.png", fig_stack_sizes), ("ff_separation.png", fig_ff_separation)]:
        path = os.path.join(a.out, name)
        fn(runs, path)
        made.append(path)
    path = os.path.join(a.out, "cross_section.png")
    if fig_cross_section(runs[0], path):
        made.append(path)
    else:
        print(f"{runs[0].path}: no analysis/snapshot_*.platelets.csv: run `claydem analyze {runs[0].path}` first",
              file=sys.stderr)
    for p in made:
        print(p)


if __name__ == "__main__":
    main()
