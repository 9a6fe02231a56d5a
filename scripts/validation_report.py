#!/usr/bin/python3
"""The validation report (issue 12): one row per claim of the paper, from claydem run directories.

    /usr/bin/python3 scripts/validation_report.py RUN_DIR [RUN_DIR ...] --out docs/validation [--md docs/validation.md]
                     [--analyze] [--claydem build/claydem]

Each RUN_DIR is a finished (or stopped) `claydem run` directory of one of the paper's cases A-F at one size. The
case letter and the size come from case.resolved.toml (run.name "ci_B", "reduced_D", "paper_D"; or the
directory name), the preset from its speed.preset. With --analyze, `claydem analyze RUN_DIR` is run first where
RUN_DIR/analysis/summary.csv is missing (FF separations, stacks, fractal dimension come from it).

Writes docs/validation.md (the claims table: paper's value, claydem's value, the run and preset, agree or not
and why) and the pictures into --out (scripts/plots/make_figures.py: e-log sigma of all runs on one plot,
contacts by class against sigma, FF separation histograms, stack sizes, a cross-section). Claims of a size for
which no run directory is given are rows "not run". Needs numpy and matplotlib (/usr/bin/python3).

Each test of agreement is stated in its row (a tolerance chosen here, not the paper's: the paper gives its
numbers as "around" or "approximately").
"""
import argparse
import glob
import json
import math
import os
import re
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(HERE, "plots"))
import make_figures as mf  # noqa: E402
sys.path.insert(0, HERE)
import layer_void_ratio as lvr  # noqa: E402
import numpy as np  # noqa: E402

SIZES = {"ci": "CI size (~31 platelets)", "reduced": "reduced size (453 platelets)",
         "paper": "full size (3628 platelets)"}
FORCE_FACTOR = {"C": 0.1, "B": 1.0, "D": 10.0}  # paper Table 1: C, D = B's forces x 0.1, x 10


def resolved_case(path):
    """(run name, preset, dict of a few keys) from case.resolved.toml, parsed by hand (no toml module here)."""
    f = os.path.join(path, "case.resolved.toml")
    text = open(f).read() if os.path.exists(f) else ""
    # run.name: the name key of the [run] table (other tables have a name too: backend, stages).
    run_table = re.search(r"^\[run\]\s*$(.*?)(?=^\[)", text + "\n[", re.M | re.S)
    name = re.search(r"""^\s*name\s*=\s*['"]([^'"]+)['"]""", run_table.group(1) if run_table else "", re.M)
    preset = re.search(r"""^\s*preset\s*=\s*['"]([^'"]+)['"]""", text, re.M)
    return (name.group(1) if name else os.path.basename(path.rstrip("/"))), (preset.group(1) if preset else "none")


def resolved_seed(path):
    """run.seed from case.resolved.toml (None if absent)."""
    f = os.path.join(path, "case.resolved.toml")
    text = open(f).read() if os.path.exists(f) else ""
    run_table = re.search(r"^\[run\]\s*$(.*?)(?=^\[)", text + "\n[", re.M | re.S)
    m = re.search(r"^\s*seed\s*=\s*(\d+)", run_table.group(1) if run_table else "", re.M)
    return int(m.group(1)) if m else None


class CaseRun(mf.Run):
    def __init__(self, path):
        name, preset = resolved_case(path)
        m = re.match(r"(ci|reduced|paper)_([A-F])", name) or re.search(r"(ci|reduced|paper)[_/-]?([A-F])\b", path)
        if not m:
            raise SystemExit(f"{path}: cannot tell the case and size (run.name '{name}' is not like ci_B)")
        self.size, self.case, self.preset = m.group(1), m.group(2), preset
        self.seed = resolved_seed(path)
        super().__init__(path, label=f"{self.case} ({self.size}, {preset}, seed {self.seed})")
        self.where = f"`{os.path.relpath(path, ROOT)}` ({preset})"
        log = os.path.join(self.path, "run.log")
        g = re.search(r"backend [^\n]*?, (\d+) platelets \(", open(log).read()) if os.path.exists(log) else None
        self.n_platelets = int(g.group(1)) if g else None

    # -- what the stages table says --
    def settle(self):
        st = self.stages
        if st is None or "type" not in st:
            return None
        m = np.where(st["type"] == "settle")[0]
        if not len(m):
            return None
        k = m[-1]
        return {"e": float(st["void_ratio"][k]), "met": bool(st["criterion_met"][k] > 0),
                "t": float(st["sim_time_us"][k])}

    def targets(self, kind):
        """[(sigma target, e, criterion met)] of the load ("load") or unload ("unload") targets, in order."""
        st = self.stages
        out = []
        if st is None or "type" not in st:
            return out
        for k in range(st["_rows"]):
            if st["type"][k] != "compress":
                continue
            stage = str(st["stage"][k]).split("@")[0]
            if (kind == "unload") != ("unload" in stage):
                continue
            out.append((float(st["target_kPa"][k]), float(st["void_ratio"][k]), bool(st["criterion_met"][k] > 0)))
        return out

    def snapshot_contacts(self):
        """{step: (stage name, {class: count})} from the analysed snapshots (claydem analyze), for runs made
        without [analysis] enabled (no contacts.csv): every target end writes a snapshot. Read once."""
        if getattr(self, "_snapshot_contacts", None) is not None:
            return self._snapshot_contacts
        out = {}
        for p in glob.glob(os.path.join(self.path, "analysis", "snapshot_*.json")):
            d = json.load(open(p))
            c = d.get("contacts", {})
            out[int(d["step"])] = (str(d.get("stage", "")),
                                   {cls: float(c[cls]) for cls in ("FF", "EF", "EE", "cohesive_FF") if cls in c})
        self._snapshot_contacts = out
        return out

    def contacts_at_targets(self):
        """Contact counts at the end of each compress target: the contacts.csv row nearest the stage-end
        series row of that target, else the analysed snapshot of that step. [(target, kind, {class: count})]"""
        s, c = self.series, self.contacts
        if "stage_end" not in s:
            return []
        snaps = self.snapshot_contacts() if c is None or c["_rows"] == 0 else None
        if snaps is not None and not snaps:
            return []
        out = []
        for k in np.where((s["stage_end"] > 0) & (s["target_kPa"] > 0))[0]:
            if snaps is not None:
                hit = snaps.get(int(s["step"][k]))
                if hit is None:
                    continue
                counts = hit[1]
            else:
                j = int(np.argmin(np.abs(c["step"] - s["step"][k])))
                counts = {cls: float(c[cls][j]) for cls in ("FF", "EF", "EE", "cohesive_FF") if cls in c}
            out.append((float(s["target_kPa"][k]), int(s["stage"][k]), counts))
        return out

    def settled_contacts(self):
        c = self.contacts
        if c is None or c["_rows"] == 0:
            settled = [v[1] for v in self.snapshot_contacts().values() if v[0] == "settle"]
            return settled[-1] if settled else None
        m = np.where(c["stage"] == 0)[0]
        if not len(m):
            return None
        j = m[-1]
        return {cls: float(c[cls][j]) for cls in ("FF", "EF", "EE", "cohesive_FF") if cls in c}

    def k0_loading(self):
        """K0 at the end of each load target (virgin loading), from series.csv."""
        s = self.series
        if "stage_end" not in s or "K0" not in s:
            return []
        load_stage = None
        st = self.stages
        out = []
        for k in np.where((s["stage_end"] > 0) & (s["target_kPa"] > 0))[0]:
            out.append((float(s["target_kPa"][k]), int(s["stage"][k]), float(s["K0"][k])))
        if not out:
            return []
        load_stage = out[0][1]  # the first compress stage is the loading one
        return [(t, k0) for t, stg, k0 in out if stg == load_stage]

    def analysis_json(self, which):
        p = self.analysis_file(".json", which)
        return (json.load(open(p)), os.path.basename(p)) if p else (None, None)

    def ff_separations(self, which):
        p = self.analysis_file(".contacts.csv", which)
        c = mf.read_csv(p) if p else None
        if c is None or c["_rows"] == 0:
            return None, None
        v = c["ff_separation_um"]
        return v[np.isfinite(v)], os.path.basename(p)

    def min_gap(self):
        """Smallest sphere surface gap over every analysed snapshot's contacts (um)."""
        g = []
        for p in glob.glob(os.path.join(self.path, "analysis", "snapshot_*.contacts.csv")):
            c = mf.read_csv(p)
            if c is not None and c["_rows"] > 0:
                g.append(float(np.nanmin(c["min_gap_um"])))
        return (min(g), len(g)) if g else (None, 0)

    def fidelity(self):
        p = os.path.join(self.path, "fidelity.txt")
        return open(p).read() if os.path.exists(p) else ""


def run_facts(r):
    """One row of the runs table: what ran, on what, for how long."""
    head = open(os.path.join(r.path, "series.csv")).readline().strip()
    produced = head.split("produced by:", 1)[1].strip() if "produced by:" in head else "?"
    produced = re.sub(r"^claydem \S+ \(commit (\w+)[^)]*\)", r"commit \1", produced)
    # A run resumed on other builds or backends (settled on the CPU, loaded on a GPU): every leg, in order, from
    # run.log's "build and backend" lines, so the wall time is not read as one machine's.
    log = os.path.join(r.path, "run.log")
    legs = []
    if os.path.exists(log):
        for line in open(log, errors="replace"):
            m = re.search(r"build and backend: claydem \S+ \(commit (\w+)[^)]*\); backend (\w+)[^;]*; GPU ([^;]+); "
                          r"threads (\d+)", line)
            if m:
                where = f"{m.group(2)} {m.group(3).replace('NVIDIA ', '').replace(' 80GB HBM3', '')}" \
                    if m.group(2) == "cuda" else f"{m.group(2)}, {m.group(4)} threads"
                leg = f"{m.group(1)} {where}"
                if not legs or legs[-1] != leg:
                    legs.append(leg)
    if len(legs) > 1:
        produced = "legs: " + " → ".join(legs)
    text = open(os.path.join(r.path, "case.resolved.toml")).read() if os.path.exists(
        os.path.join(r.path, "case.resolved.toml")) else ""
    mt = re.findall(r"^max_time\s*=\s*(\S+)", text, re.M)
    st = r.settle()
    loads = r.targets("load") + r.targets("unload")
    wall = float(np.nansum(r.stages["wall_seconds"])) if r.stages is not None and "wall_seconds" in r.stages else float("nan")
    tpath = r.path.rstrip("/") + ".time"  # /usr/bin/time -v output beside the run directory, when there
    cpu = "–"
    if os.path.exists(tpath):
        t = open(tpath).read()
        u = re.search(r"User time \(seconds\): (\S+)", t)
        sy = re.search(r"System time \(seconds\): (\S+)", t)
        if u and sy:
            cpu = f"{float(u.group(1)) + float(sy.group(1)):.0f}"
    settle = (f"{st['e']:.3g}, {'met' if st['met'] else 'NOT met'}, {st['t']:.4g}" if st else "not finished")
    return [r.where, r.case, str(r.seed), str(r.n_platelets), r.preset, produced, settle,
            f"{sum(1 for x in loads if x[2])}/{len(loads)}, {'/'.join(dict.fromkeys(mt[1:])) if len(mt) > 1 else '?'}",
            f"{wall:.0f}", cpu]


def f3(x):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.3g}"


def log_sigma_shift(a, b):
    """Mean of log10 sigma_b(e) - log10 sigma_a(e) over the e range both loading curves cover (linear
    interpolation of log sigma against e between equilibria, criterion met or not). None without overlap."""
    def curve(r):
        pts = [(t, e) for t, e, met in r.targets("load")]
        if len(pts) < 2:
            return None
        s = np.log10([p[0] for p in pts])
        e = np.array([p[1] for p in pts])
        order = np.argsort(e)
        return e[order], s[order]
    ca, cb = curve(a), curve(b)
    if ca is None or cb is None:
        return None, "fewer than 2 load targets"
    lo, hi = max(ca[0][0], cb[0][0]), min(ca[0][-1], cb[0][-1])
    if not hi > lo:
        return None, (f"the loading curves do not overlap in e ({a.case}: {ca[0][0]:.3g}–{ca[0][-1]:.3g}, "
                      f"{b.case}: {cb[0][0]:.3g}–{cb[0][-1]:.3g})")
    grid = np.linspace(lo, hi, 20)
    d = np.interp(grid, *cb) - np.interp(grid, *ca)
    met = lambda r: f"{sum(1 for x in r.targets('load') if x[2])}/{len(r.targets('load'))}"
    return float(np.mean(d)), (f"over e {lo:.3g}–{hi:.3g} (targets σ against their e; load targets in equilibrium: "
                               f"{a.case} {met(a)}, {b.case} {met(b)})")


def merge_gap(ra, rb):
    """(lowest, highest common load target, relative |e_A - e_B| at each) of two runs, or None."""
    a, b = dict((t, e) for t, e, _ in ra.targets("load")), dict((t, e) for t, e, _ in rb.targets("load"))
    common = sorted(set(a) & set(b))
    if not common:
        return None
    rel = lambda t: abs(a[t] - b[t]) / (0.5 * (a[t] + b[t]))
    return common[0], common[-1], rel(common[0]), rel(common[-1])


def rows_for_size(size, runs, seeds=None):
    """The claims table rows for one size from its runs {case: CaseRun}; seeds {case: [CaseRun, ...]} adds the
    other seeds' value where a claim compares two cases run at the same seeds."""
    R = []

    def row(claim, paper, value, where, verdict, why):
        R.append((claim, paper, value, where, verdict, why))

    def missing(claim, paper, cases):
        row(claim, paper, "–", "–", "not run",
            f"no {SIZES[size]} run of {', '.join(cases)} given" + (" (made for the GPU; scripts/reduced_cpu.sh runs them on the CPU)" if size != "ci" else ""))

    # 1-2 settled e
    for case, target in (("A", 3.0), ("B", 15.0)):
        claim = f"settled e of {case}" + (" (fills the cylinder)" if case == "B" else "")
        if case not in runs or runs[case].settle() is None:
            missing(claim, f"≈ {target:g}", [case])
            continue
        r = runs[case]
        s = r.settle()
        e0 = float(r.series["void_ratio_sediment"][0]) if r.series["_rows"] else float("nan")
        ok = abs(s["e"] - target) <= 0.2 * target
        why = (f"tolerance ±20 %; {'criterion met' if s['met'] else 'criterion NOT met (stopped at max_time)'} after "
               f"{s['t']:.4g} µs; e at generation {e0:.3g}")
        try:  # the settled sample layer by layer: a sediment consolidated by its own weight is densest at its base
            prof = lvr.profile(r.path)
            base, top = prof["rows"][0], prof["rows"][prof["full"]]
            why += (f"; by 1 µm layers (scripts/layer_void_ratio.py) e {base[4]:.2f} at the base under {base[5]:.3f} kPa "
                    f"of the sample's weight (gravity ×{prof['gravity_factor']:g}), {top[4]:.2f} in the top full layer "
                    f"under {top[5]:.3f} kPa")
        except (FileNotFoundError, ValueError, KeyError):
            pass
        row(claim, f"≈ {target:g}", f"{s['e']:.3g}", r.where, "agrees" if ok and s["met"] else "disagrees", why)
    # 3 A and B merge above ~10 kPa
    claim = "A and B lines merge above ~10 kPa"
    if "A" in runs and "B" in runs and runs["A"].targets("load") and runs["B"].targets("load"):
        gap = merge_gap(runs["A"], runs["B"])
        if gap:
            low, top, d_low, d_top = gap
            ok = top >= 10 and d_top <= 0.1
            # No common target at or above 10 kPa (a run stopped early): the claim is not measured, not refuted.
            verdict = ("agrees" if ok else "disagrees") if top >= 10 else "not measured"
            value = (f"abs(e_A − e_B) / mean: {100 * d_low:.0f} % at {low:g} kPa, {100 * d_top:.0f} % at {top:g} kPa "
                     f"(seed {runs['A'].seed})")
            where = f"{runs['A'].where}, {runs['B'].where}"
            # The same claim at the other seeds both cases were run at: one seed's verdict may be spread.
            verdicts = {verdict}
            for ra in (seeds or {}).get("A", [])[1:]:
                rb = next((x for x in (seeds or {}).get("B", []) if x.seed == ra.seed), None)
                g = merge_gap(ra, rb) if rb else None
                if g and g[1] >= 10:
                    value += f"; seed {ra.seed}: {100 * g[3]:.0f} % at {g[1]:g} kPa"
                    where += f", {ra.where}, {rb.where}"
                    verdicts.add("agrees" if g[3] <= 0.1 else "disagrees")
            if len(verdicts) > 1:
                verdict = "undecided (the seeds disagree)"
            row(claim, "merge (Fig 7a)", value, where, verdict,
                "merged = within 10 % at the highest common target ≥ 10 kPa")
        else:
            missing(claim, "merge (Fig 7a)", ["A", "B (common targets)"])
    else:
        missing(claim, "merge (Fig 7a)", ["A", "B"])
    # 4 C, B, D shifted by the force factor
    for case in ("C", "D"):
        claim = f"{case} shifted from B along log σ by the force factor ×{FORCE_FACTOR[case]:g}"
        paper = f"{math.log10(FORCE_FACTOR[case]):+.0f} decade (Fig 9)"
        if case in runs and "B" in runs:
            shift, how = log_sigma_shift(runs["B"], runs[case])
            if shift is None:
                row(claim, paper, "not measurable", f"{runs['B'].where}, {runs[case].where}", "not measured", how)
            else:
                ok = abs(shift - math.log10(FORCE_FACTOR[case])) <= 0.3
                row(claim, paper, f"{shift:+.2f} decade", f"{runs['B'].where}, {runs[case].where}",
                    "agrees" if ok else "disagrees", f"mean log10 σ_{case}(e) − log10 σ_B(e) {how}; tolerance ±0.3 decade")
        else:
            missing(claim, paper, ["B", case])
    # 5 E shifted to higher stress than D
    claim = "E (attraction ×2) shifted to higher stress than D"
    if "E" in runs and "D" in runs:
        shift, how = log_sigma_shift(runs["D"], runs["E"])
        if shift is None:
            row(claim, "shifted right (Fig 10b)", "not measurable", f"{runs['D'].where}, {runs['E'].where}",
                "not measured", how)
        else:
            row(claim, "shifted right (Fig 10b)", f"{shift:+.2f} decade", f"{runs['D'].where}, {runs['E'].where}",
                "agrees" if shift > 0.05 else "disagrees", f"mean log10 σ_E(e) − log10 σ_D(e) {how}; agrees if > +0.05")
    else:
        missing(claim, "shifted right (Fig 10b)", ["D", "E"])
    # 6 F slightly higher e than D at high stress
    claim = "F (repulsion ×5) at slightly higher e than D at high stress"
    if "F" in runs and "D" in runs and runs["F"].targets("load") and runs["D"].targets("load"):
        d, f = dict((t, e) for t, e, _ in runs["D"].targets("load")), dict((t, e) for t, e, _ in runs["F"].targets("load"))
        common = sorted(set(d) & set(f))
        top = common[-1] if common else None
        if top is not None:
            rel = (f[top] - d[top]) / d[top]
            row(claim, "slightly higher e (Fig 10b)", f"e_F − e_D = {f[top] - d[top]:+.3g} ({100 * rel:+.1f} %) at {top:g} kPa",
                f"{runs['D'].where}, {runs['F'].where}", "agrees" if 0 < rel <= 0.15 else "disagrees",
                "agrees if 0 < (e_F − e_D)/e_D ≤ 15 % at the highest common target")
        else:
            row(claim, "slightly higher e (Fig 10b)", "not measurable", f"{runs['D'].where}, {runs['F'].where}",
                "not measured", "no load target reached by both")
    elif "F" in runs and "D" in runs:
        row(claim, "slightly higher e (Fig 10b)", "not measurable", f"{runs['D'].where}, {runs['F'].where}",
            "not measured", "D or F reached no load target")
    else:
        missing(claim, "slightly higher e (Fig 10b)", ["D", "F"])
    # 7-8 contacts during loading: EF rises most; biting point
    for case in ("B", "D"):
        claim = f"{case}: EF contacts rise most on loading; 'biting point' where EF growth stalls while FF grows fastest"
        if case not in runs:
            missing(claim, "Fig 8, 11", [case])
            continue
        r = runs[case]
        ct = r.contacts_at_targets()
        load = [(t, c) for t, stg, c in ct if stg == (ct[0][1] if ct else -1)]
        s0 = r.settled_contacts()
        if s0 is None or len(load) < 2:
            row(claim, "Fig 8, 11", "–", r.where, "not measured", "no contacts.csv rows at ≥ 2 load targets")
            continue
        pts = [(None, s0)] + load
        rise = {cls: load[-1][1][cls] - s0[cls] for cls in ("FF", "EF", "EE")}
        most = max(rise, key=rise.get)
        # rates per interval between targets (per decade of sigma), from the first load target on
        rates = []
        for (t1, c1), (t2, c2) in zip(load[:-1], load[1:]):
            dl = math.log10(t2 / t1)
            rates.append((t1, t2, (c2["EF"] - c1["EF"]) / dl, (c2["FF"] - c1["FF"]) / dl))
        kff = int(np.argmax([x[3] for x in rates]))
        stall = kff > 0 and rates[kff][2] < rates[kff - 1][2]
        seq = "; ".join(f"{t1:g}→{t2:g} kPa: dEF {ef:+.1f}, dFF {ff:+.1f} /decade" for t1, t2, ef, ff in rates)
        value = (f"settled→{load[-1][0]:g} kPa: ΔFF {rise['FF']:+.0f}, ΔEF {rise['EF']:+.0f}, ΔEE {rise['EE']:+.0f}; {seq}")
        ok = most == "EF" and stall
        row(claim, "EF rises most; biting point", value, r.where, "agrees" if ok else "disagrees",
            f"largest rise: {most}; FF grows fastest in {rates[kff][0]:g}→{rates[kff][1]:g} kPa, where EF growth "
            f"{'slows' if stall else 'does not slow (or it is the first interval)'} against the interval before")
    # 9 stiff unloading, FF unchanged
    for case in ("B", "D"):
        claim = f"{case}: stiff unloading, FF contacts unchanged"
        if case not in runs or not runs[case].targets("unload") or not runs[case].targets("load"):
            missing(claim, "Fig 12", [case + " (with unloading)"])
            continue
        r = runs[case]
        load, unload = r.targets("load"), r.targets("unload")
        top_t, top_e = load[-1][0], load[-1][1]
        end_t, end_e = unload[-1][0], unload[-1][1]
        # Both paths over the stress range they share, top -> low (low: the unloading's final stress, or the
        # loading's first target where unloading goes below it, as D's 1 kPa below its first 5 kPa), each
        # interpolated in log sigma.
        low = max(end_t, load[0][0])
        ls = np.log10([t for t, _, _ in load])
        le = np.array([e for _, e, _ in load])
        e_load_at_low = float(np.interp(math.log10(low), ls, le))
        us = np.log10([top_t] + [t for t, _, _ in unload])[::-1]
        ue = np.array([top_e] + [e for _, e, _ in unload])[::-1]
        e_unload_at_low = float(np.interp(math.log10(low), us, ue))
        de_unload = e_unload_at_low - top_e
        de_load = e_load_at_low - top_e
        ct = r.contacts_at_targets()
        ff_top = [c["FF"] for t, stg, c in ct if t == top_t]
        ff_end = [c["FF"] for t, stg, c in ct if t == end_t and stg != ct[0][1]] if ct else []
        dff = (ff_end[-1] - ff_top[-1]) / ff_top[-1] if ff_top and ff_end and ff_top[-1] else float("nan")
        ok = math.isfinite(de_load) and de_load > 0 and de_unload < 0.2 * de_load and math.isfinite(dff) and abs(dff) <= 0.1
        row(claim, "stiff; FF unchanged", f"Δe unloading {top_t:g}→{low:g} kPa: {de_unload:+.3g} (loading over the same "
            f"range: {de_load:+.3g}); FF {ff_top[-1] if ff_top else '–'}→{ff_end[-1] if ff_end else '–'} "
            f"({top_t:g}→{end_t:g} kPa)",
            r.where, "agrees" if ok else "disagrees",
            "stiff = unloading Δe < 20 % of loading Δe over the same stress range; unchanged = abs(ΔFF) ≤ 10 %")
    # 10-11 FF separations
    for which, paper, when in (("peak", "≈ 0.0015 µm at 1280 kPa", "at the highest stress"),
                               ("last", "≈ 0.002 µm after unloading", "after unloading")):
        claim = f"most common FF separation {when}"
        # The paper's case D; else B. The run must have reached a load target (peak) or unloaded (last).
        cands = [c for c in ("D", "B") if c in runs and runs[c].targets("unload" if which == "last" else "load")]
        if not cands:
            missing(claim, paper, ["D or B " + ("with unloading" if which == "last" else "with a load target")])
            continue
        case = cands[0]
        r = runs[case]
        sep, snap = r.ff_separations(which)
        if which == "last" and snap and "unload" not in snap:
            sep = None
        if sep is None or not len(sep):
            row(claim, paper, "–", r.where, "not measured", "no analysed snapshot with FF contacts (run with --analyze)")
            continue
        hist, edges = np.histogram(sep, bins=np.arange(min(0.0, sep.min()), sep.max() + 0.0004, 0.0002))
        mode = 0.5 * (edges[np.argmax(hist)] + edges[np.argmax(hist) + 1])
        m = re.search(r"_([0-9.eE+-]+)kPa", snap or "")
        top = float(m.group(1)) if m else float("nan")
        comparable = which == "last" or top >= 1000
        ok = abs(mode - (0.0015 if which == "peak" else 0.002)) <= 0.00025
        row(claim, paper, f"{mode:.4f} µm (mode of {len(sep)}, bins 0.0002 µm; median {np.median(sep):.4f})",
            f"{r.where}, {snap}", ("agrees" if ok else "disagrees") if comparable else "not comparable",
            f"agrees if the mode is within 0.00025 µm; {'' if comparable else f'stress of this snapshot {top:g} kPa, not 1280; '}"
            "separation: the paper's definition (analysis.ff_separation)")
    # 12 K0
    claim = "K0 = σh/σv during virgin loading"
    vals = []
    for case, r in sorted(runs.items()):
        met = {t: m for t, _, m in r.targets("load")}
        k = [(t, v, met.get(t, False)) for t, v in r.k0_loading() if math.isfinite(v)]
        if k:
            vals.append((case, k))
    if vals:
        value = "; ".join(f"{c}: " + ", ".join(f"{v:.2f}@{t:g}{'' if m else '*'}" for t, v, m in k) for c, k in vals)
        eq = [[v for _, v, m in k if m] for _, k in vals]
        last = [e[-1] for e in eq if e]
        ok = bool(last) and all(abs(v - 0.85) <= 0.15 for v in last)
        row(claim, "0.85", value, ", ".join(runs[c].where for c, _ in vals), "agrees" if ok else "disagrees",
            "K0 at the end of each load target (series.csv; * = target not in equilibrium); agrees if every case's K0 at "
            f"its highest target in equilibrium is within ±0.15 of 0.85 ({len(last)} cases have one)")
    else:
        missing(claim, "0.85", ["A–F"])
    # 13 fractal dimension
    claim = "stack-size distribution approaches fractal dimension 2.5"
    vals = []
    unloaded = []
    for case, r in sorted(runs.items()):
        j, snap = r.analysis_json("peak")
        if j and "kPa" not in (snap or ""):  # only the settled snapshot: the claim is about the loaded sample
            unloaded.append(case)
            continue
        if j:
            fit = j.get("fractal", j.get("fractal_fit", {})) or {}
            d = fit.get("D")
            vals.append((case, d, fit.get("points"), snap))
    if vals:
        value = "; ".join(f"{c}: {'no fit' if d is None else f'{d:.2f}'} ({n} sizes)" for c, d, n, _ in vals)
        ok = all(d is not None and abs(d - 2.5) <= 0.5 for _, d, _, _ in vals)
        row(claim, "≈ 2.5 (Fig 16)", value, ", ".join(f"{runs[c].where} {s}" for c, _, _, s in vals),
            "agrees" if ok else "disagrees", "the fractal dimension D of each case's snapshot at its highest stress (claydem "
            "analyze); agrees if every case's D is within ±0.5 of 2.5"
            + (f"; not counted: {', '.join(unloaded)} (no load target reached)" if unloaded else ""))
    else:
        missing(claim, "≈ 2.5", ["A–F (analysed)"])
    # 15 no overlaps
    claim = "no overlaps ever (no sphere pair below the law's r_min; sphere surfaces never touch)"
    vals = []
    for case, r in sorted(runs.items()):
        g, n = r.min_gap()
        fid = r.fidelity()
        guard = "below r_min" in fid and "0 below r_min" not in fid
        vals.append((case, g, n, guard))
    if vals:
        value = "; ".join(f"{c}: smallest gap {f3(g)} µm over {n} snapshots" for c, g, n, _ in vals)
        ok = all(g is not None and g > 0 for _, g, _, _ in vals)
        row(claim, "none", value, "all runs above", "agrees" if ok else "disagrees",
            "smallest sphere surface gap (analysis min_gap_um) over every analysed snapshot > 0; a pair below r_min "
            "during the run trips the divergence guard and stops the run (host/stages/guards.hpp), so a run that finished "
            "had none")
    return R


def friction_row():
    """The friction claim: from the calibration's shear scene log, not from a run."""
    p = os.path.join(ROOT, "cases", "paper", "laws", "shear_B.txt")
    text = open(p).read() if os.path.exists(p) else ""
    m = re.search(r"load 10 nN.*mu mean (\S+), mu peak (\S+)", text)
    if not m:
        return ("platelet sliding friction", "0.03–0.05", "–", "–", "not measured", f"{p} missing")
    peak = float(m.group(2).rstrip(","))
    return ("platelet sliding friction (peak F_t/N at N = abs(F_A) = 10 nN, FF, case B law)", "0.03–0.05",
            f"{peak:.3g} (mean over the path {m.group(1).rstrip(',')})",
            "`cases/paper/laws/shear_B.txt` (`claydem calibrate --targets B --shear --shear-loads 1 2 5 10`)",
            "agrees" if 0.03 <= peak <= 0.05 else "disagrees",
            "the paper states no load or definition; 0.07–0.30 at 1–5 nN (docs/CALIBRATION.md)")


def seed_spread(cases):
    """Markdown lines: for every case with runs of several seeds, e after settling and at each target per seed, and
    the spread (max − min, and that over the mean), so that a claim's error can be told from sample-to-sample
    spread. Empty when no case has two seeds."""
    multi = {c: rs for c, rs in sorted(cases.items()) if len(rs) > 1}
    if not multi:
        return []
    L = ["Sample-to-sample spread (the same case and preset, different `run.seed`; the claims rows below use the "
         "first seed listed):", "",
         "| case | stage | " + "e per seed | spread (max − min) | spread / mean |", "| --- | --- | --- | --- | --- |"]
    for c, rs in multi.items():
        stages = [("settled", [r.settle()["e"] if r.settle() else None for r in rs])]
        keys = []
        for r in rs:
            for kind in ("load", "unload"):
                for t, _, _ in r.targets(kind):
                    if (kind, t) not in keys:
                        keys.append((kind, t))
        for kind, t in keys:
            stages.append((f"{kind} {t:g} kPa", [dict((x, e) for x, e, _ in r.targets(kind)).get(t) for r in rs]))
        for name, es in stages:
            got = [e for e in es if e is not None]
            per = ", ".join(f"{f3(e)} (s{r.seed})" for e, r in zip(es, rs))
            if len(got) >= 2:
                spread = max(got) - min(got)
                L.append(f"| {c} | {name} | {per} | {spread:.3g} | {100 * spread / np.mean(got):.1f} % |")
            else:
                L.append(f"| {c} | {name} | {per} | – | – |")
    return L + [""]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "validation"), help="folder for the pictures")
    ap.add_argument("--md", default=os.path.join(ROOT, "docs", "validation.md"))
    ap.add_argument("--analyze", action="store_true", help="run `claydem analyze` where analysis/ is missing")
    ap.add_argument("--claydem", default=os.path.join(ROOT, "build", "claydem"))
    ap.add_argument("--preamble", default=None, help="a markdown file put after the introduction (how the runs were made)")
    ap.add_argument("--command", default=None, help="the command line to print in the report (default: this one)")
    a = ap.parse_args(argv)
    if a.analyze:
        for p in a.runs:
            if not os.path.exists(os.path.join(p, "analysis", "summary.csv")):
                subprocess.run([a.claydem, "analyze", p, "--threads", "1"], check=True, stdout=subprocess.DEVNULL)
    runs = [CaseRun(p) for p in a.runs]
    # Several seeds of a case at one size: the first one given makes the claims rows; all of them are in the runs
    # table, the e-log sigma plot and the seed-spread table.
    by_size, all_seeds = {}, {}
    for r in runs:
        same = all_seeds.setdefault(r.size, {}).setdefault(r.case, [])
        if any(o.seed == r.seed for o in same):
            raise SystemExit(f"two runs of case {r.case} at size {r.size} with seed {r.seed}: {same[0].path}, {r.path}")
        same.append(r)
        by_size.setdefault(r.size, {}).setdefault(r.case, r)
    os.makedirs(a.out, exist_ok=True)
    pics = {}
    for size, rs in by_size.items():
        order = [rs[c] for c in sorted(rs)]
        every = [r for c in sorted(rs) for r in all_seeds[size][c]]
        path = os.path.join(a.out, f"{size}_e_log_sigma.png")
        mf.fig_e_log_sigma(every, path)
        pics.setdefault(size, []).append(path)
        for name, fn in [("contacts", mf.fig_contacts),
                         ("ff_separation", mf.fig_ff_separation), ("stack_sizes", mf.fig_stack_sizes),
                         ("stacks", mf.fig_stacks)]:
            path = os.path.join(a.out, f"{size}_{name}.png")
            fn(order if name != "contacts" else [r for r in order if r.case in ("B", "D")] or order, path)
            pics.setdefault(size, []).append(path)
        cs = [r for r in order if r.case in ("D", "B")]
        if cs:
            path = os.path.join(a.out, f"{size}_cross_section.png")
            if mf.fig_cross_section(cs[0], path):
                pics[size].append(path)
    cmd = a.command or " ".join(["/usr/bin/python3", "scripts/validation_report.py"] +
                                [os.path.relpath(x, ROOT) if os.path.isabs(x) else x for x in sys.argv[1:]])
    L = ["# Validation against de Bono & McDowell (issue 12)", "",
         "Generated by `scripts/validation_report.py` from run directories; do not edit the tables by hand, re-run:", "",
         f"    {cmd}", "",
         "One row per claim of the paper: the paper's value, claydem's value, the run (directory and speed preset) it "
         "came from, whether it agrees by the test stated in the row, and why. The tolerances are this script's "
         "choice; the paper gives its numbers as 'around' or 'approximately'.", ""]
    if a.preamble:
        L += [open(a.preamble).read().rstrip(), ""]
    for size in ("ci", "reduced", "paper"):
        rs = by_size.get(size, {})
        L.append(f"## {SIZES[size]}")
        L.append("")
        if size == "ci" and rs:
            L.append("**CI size is far too small for the paper's numbers to mean much**: ~31 platelets in a 2.4 µm × 3 µm "
                     "cylinder (the paper: 3628 in 10 µm × 20 µm), loading only to 12.8 kPa (the paper: 1280 kPa), "
                     "one seed. These rows test the pipeline and show trends at best; read them so.")
            L.append("")
        if rs:
            L.append("| run | case | seed | platelets | preset | produced by | settle: e, criterion, µs simulated | load/unload "
                     "targets reached (criterion met / all), max_time per target µs | wall s (stages.csv) | CPU s |")
            L.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
            for c in sorted(rs):
                for r in all_seeds[size][c]:
                    L.append("| " + " | ".join(run_facts(r)) + " |")
            L.append("")
            L += seed_spread(all_seeds[size])
        L.append("| claim | paper | claydem | run (preset) | verdict | why / test |")
        L.append("| --- | --- | --- | --- | --- | --- |")
        for claim, paper, value, where, verdict, why in rows_for_size(size, rs, all_seeds.get(size)):
            L.append(f"| {claim} | {paper} | {value} | {where} | **{verdict}** | {why} |")
        if size == "ci":
            claim, paper, value, where, verdict, why = friction_row()
            L.append(f"| {claim} | {paper} | {value} | {where} | **{verdict}** | {why} (a property of the law and the "
                     "template: the same at every size) |")
        L.append("")
        for p in pics.get(size, []):
            L.append(f"![{os.path.basename(p)}]({os.path.relpath(p, os.path.dirname(os.path.abspath(a.md)))})")
        L.append("")
    open(a.md, "w").write("\n".join(L) + "\n")
    print(a.md)
    for ps in pics.values():
        for p in ps:
            print(p)


if __name__ == "__main__":
    main()
