#!/usr/bin/env python3
"""The platelet template's resolution as a speed option (issue 11): CI cases B and A with the default template (781
spheres) and with coarser ones recalibrated to the same platelet-level targets (cases/template/{B,A}_face*.toml),
each through its whole programme (settle, 0.2 ... 12.8 kPa, unloading) for three seeds, on the CPU, one thread a
run.

    /usr/bin/python3 bench/template_study.py --jobs 2 [--cases B A]    # run (or resume) and tabulate
    /usr/bin/python3 bench/template_study.py --no-run                  # only rewrite the table and the plot

Runs go to --runs/<variant>_s<seed> (case B; <case>_<variant>_s<seed> for the others); a finished run is read, not
rerun. The tables go into docs/speed-accuracy.md between the `study:template-ci-cpu` markers, the plot to
docs/speed_accuracy/template_resolution.png.
"""
import argparse
import concurrent.futures as cf
import os
import sys
import types

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import speed_accuracy as sa  # noqa: E402  (run_one, metrics, mean, write_study_block)

ROOT = sa.ROOT
# name: (case file under cases/ with {c} for the case letter, spheres of its template)
VARIANTS = {
    "default (face 0.032 µm)": ("ci/{c}", 781),
    "face 0.048 µm": ("template/{c}_face0.048", 367),
    "face 0.064 µm": ("template/{c}_face0.064", 241),
}
SEEDS = (11, 12, 13)


def slug(name):
    """An ASCII directory name: "face 0.048 µm" -> "face_0_048_um" (str.isalnum accepts µ; shells and tar may not)."""
    base = name.split(" (")[0].replace("µ", "u")
    return "".join(c if c.isascii() and c.isalnum() else "_" for c in base).strip("_")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--claydem", default=os.path.join(ROOT, "build", "claydem"))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--nice", type=int, default=10)
    p.add_argument("--max-hours", type=float, default=0.0)
    p.add_argument("--runs", default=os.path.join(ROOT, "runs", "template"))
    p.add_argument("--doc", default=os.path.join(ROOT, "docs", "speed-accuracy.md"))
    p.add_argument("--png", default=os.path.join(ROOT, "docs", "speed_accuracy", "template_resolution.png"))
    p.add_argument("--no-run", action="store_true")
    p.add_argument("--cases", nargs="+", default=["B"], help="CI cases (default B)")
    a = p.parse_args()
    run_args = types.SimpleNamespace(claydem=a.claydem, backend="cpu", threads=1, nice=a.nice, max_hours=a.max_hours,
                                     size=".")
    jobs = [{"case": case.format(c=c), "letter": c, "name": name, "seed": seed,
             "dir": os.path.join(a.runs, ("" if c == "B" else f"{c}_") + f"{slug(name)}_s{seed}"),
             "sets": [f"run.seed={seed}", "analysis.enabled=true", "analysis.interval_rows=1"]}
            for c in a.cases for name, (case, _) in VARIANTS.items() for seed in SEEDS]
    if not a.no_run:
        with cf.ThreadPoolExecutor(max_workers=a.jobs) as pool:
            list(pool.map(lambda j: sa.run_one(run_args, j), jobs))
    by = {}
    for j in jobs:
        if os.path.isdir(j["dir"]):
            by.setdefault((j["letter"], j["name"]), []).append((j["seed"], sa.metrics(j["dir"])))
    lines = [f"Study `template-ci-cpu`: CI case(s) {', '.join(a.cases)} (31 platelets), quick preset, seeds "
             f"{', '.join(map(str, SEEDS))}, this CPU, one thread a run, two at once (read CPU seconds). Command: "
             f"`/usr/bin/python3 bench/template_study.py {' '.join(sys.argv[1:])}`.", ""]
    summary = {}
    for c in a.cases:
        lines += [f"**Case {c}**", "",
                  "| template | spheres | seed | status | CPU s | steps | settled e | e at 0.2 / 0.8 / 3.2 / 12.8 kPa, "
                  "unloaded 3.2 / 1 | FF/EF/EE at 12.8 kPa | K0 at 12.8 kPa |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for name, (_, spheres) in VARIANTS.items():
            cpus, settled, top, points = [], [], [], []
            for seed, m in by.get((c, name), []):
                status = "finished" if m["finished"] else m.get("status", "not started")
                cpu = m.get("cpu") if m["finished"] else m.get("cpu_so_far")
                es = " / ".join(f"{e:.3f}{'' if met else '–'}" for _, _, e, met in m["e_load"]) or "–"
                loads = [(t, e) for st, t, e, _ in m["e_load"] if st.startswith("load")]
                cc = m["contacts"].get(1) if m["finished"] else None  # stage 1 = load
                k0 = [v for t, v in m["K0"] if loads and abs(t - max(loads)[0]) < 1e-9]
                lines.append(f"| {name} | {spheres} | {seed} | {status} | {sa.fmt(cpu, '{:.0f}')} | {m['steps']:.3g} | "
                             f"{sa.fmt(m.get('e_settled'))} | {es} | {'/'.join(map(str, cc)) if cc else '–'} | "
                             f"{sa.fmt(k0[-1] if k0 else None, '{:.2f}')} |")
                if m["finished"]:
                    cpus.append(cpu)
                    settled.append(m.get("e_settled"))
                    if loads:
                        top.append(max(loads)[1])
                    points.append((cpu, m.get("e_settled"), max(loads)[1] if loads else None))
            summary[(c, name)] = (spheres, cpus, settled, top, points)
        lines.append("")
    lines += ["| case | template | spheres | mean CPU s (runs) | speed-up | settled e: mean (range) | "
              "e at 12.8 kPa: mean (range) |", "| --- | --- | --- | --- | --- | --- | --- |"]

    def rng(xs):
        return f"{sa.mean(xs):.3f} ({min(xs):.3f}–{max(xs):.3f})" if xs else "–"
    for c in a.cases:
        base = summary.get((c, next(iter(VARIANTS))))
        base_cpu = sa.mean(base[1]) if base and base[1] else float("nan")
        for name in VARIANTS:
            spheres, cpus, settled, top, _ = summary[(c, name)]
            mc = sa.mean(cpus) if cpus else float("nan")
            lines.append(f"| {c} | {name} | {spheres} | {sa.fmt(mc, '{:.0f}')} ({len(cpus)}) | "
                         f"{sa.fmt(base_cpu / mc if cpus else None, '{:.2f}×')} | {rng(settled)} | {rng(top)} |")
    text = "\n".join(lines) + "\n\n![settled and loaded e against template spheres](speed_accuracy/template_resolution.png)\n"
    print(text)
    sa.write_study_block(a.doc, "template-ci-cpu", text)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
        marks = {"B": ("o", "s"), "A": ("^", "v")}
        for (c, name), (spheres, _, _, _, points) in summary.items():
            ms, ml = marks.get(c, ("o", "s"))
            for cpu, es, el in points:
                ax1.plot([spheres], [es], ms, color="C0")
                ax2.plot([cpu], [es], ms, color="C0")
                if el is not None:
                    ax1.plot([spheres], [el], ml, color="C1")
                    ax2.plot([cpu], [el], ml, color="C1")
        for c in a.cases:
            ms, ml = marks.get(c, ("o", "s"))
            ax1.plot([], [], ms, color="C0", label=f"{c}: settled e")
            ax1.plot([], [], ml, color="C1", label=f"{c}: e at 12.8 kPa")
        ax1.set_xlabel("spheres per platelet")
        ax1.set_ylabel("void ratio e")
        ax1.legend(fontsize=8)
        ax1.set_title(f"CI case(s) {', '.join(a.cases)}, three seeds per template")
        ax2.set_xlabel("CPU seconds of the whole programme (1 thread)")
        ax2.set_ylabel("void ratio e")
        ax2.set_title("speed against answer")
        fig.tight_layout()
        os.makedirs(os.path.dirname(a.png), exist_ok=True)
        fig.savefig(a.png, dpi=110)
    except ImportError:
        print("template_study: matplotlib missing: no plot", file=sys.stderr)


if __name__ == "__main__":
    main()
