#!/usr/bin/env python3
"""Issue 11's loading comparison: a group of runs (the reference's perturbed runs) against another (production's),
target by target, with standard errors from each group's spread, and the contacts by class and K0 at the top load
target. It reads the runs' rows from the loading study's blocks in docs/speed-accuracy.md (bench/loading_study.py
writes them, from runs that are not all kept in the tree), so a clean checkout gives the same table:

    /usr/bin/python3 bench/loading_compare.py --label loading-compare-ci-cpu --cases B A \\
        --ref "loading-reference-ci-cpu:reference loading" \\
        --prod "loading-production-ci-cpu:production" "loading-production-b-extra-ci-cpu:production, dt x(1" \\
               "loading-production-ablation-ci-cpu:production, dt x(1" "loading-production-extra9-ci-cpu:production, dt x(1"

Each group is a list of LABEL:PREFIX: the rows of study block LABEL whose variant name starts with PREFIX. A row
that is not finished is left out (and counted). The table goes between the `study:<label>` markers of --doc.
"""
import argparse
import math
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import speed_accuracy as sa  # noqa: E402

ROOT = os.path.dirname(HERE)
TARGETS = ["load 0.2 kPa", "load 0.8 kPa", "load 3.2 kPa", "load 12.8 kPa", "unload 3.2 kPa", "unload 1 kPa"]
TOP = 3  # the top load target's index in TARGETS


def study_rows(text, label):
    """{case: [(variant, status, e per target, (FF, EF, EE) or None, K0 or None)]} from study block `label`."""
    block = sa.read_study_block(text, label)
    if block is None:
        sys.exit(f"loading_compare: no study block `{label}` in the page")
    rows, case = {}, None
    for line in block.splitlines():  # (the table layout of bench/loading_study.py's table())
        if line.startswith("**Case "):
            case = line.split()[1].strip("*")
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if case is None or len(cells) != 8 or cells[0] in ("variant", "---"):
            continue
        es = [float(v.rstrip("–")) if v.rstrip("–") else math.nan for v in cells[4].split()]
        c = tuple(int(v) for v in cells[6].split("/")) if "/" in cells[6] else None
        k0 = float(cells[7]) if cells[7] not in ("–", "") else None
        rows.setdefault(case, []).append((cells[0], cells[1], es, c, k0))
    return rows


def group(text, specs, case):
    """The finished rows of `case` that the LABEL:PREFIX specs select, and the count of unfinished ones."""
    picked, unfinished = [], 0
    for spec in specs:
        label, _, prefix = spec.partition(":")
        for row in study_rows(text, label).get(case, []):
            if not row[0].startswith(prefix):
                continue
            if row[1] != "finished":
                unfinished += 1
                continue
            picked.append(row)
    return picked, unfinished


def stats(values):
    """(mean, min, max, standard error of the mean) of a list (SE nan for fewer than two)."""
    m = statistics.mean(values)
    se = statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return m, min(values), max(values), se


def summary(v, f="{:.3f}", fse="{:.2f}"):
    m, lo, hi, se = stats(v)
    return f"{f.format(m)} ({f.format(lo)}–{f.format(hi)}), {fse.format(se)}"


def difference(ref, prod, relative=True):
    """Production's mean against the reference's: (percent or None, difference, combined SE)."""
    (mr, _, _, sr), (mp, _, _, sp) = stats(ref), stats(prod)
    return (100 * (mp - mr) / mr if relative else None), mp - mr, math.hypot(sr, sp)


def in_se(d, se):
    """|d| in combined standard errors ("–" when the spread is nil or unknown)."""
    return f"{abs(d) / se:.1f}" if se > 0 else "–"


def case_table(text, case, ref_specs, prod_specs):
    ref, ref_left = group(text, ref_specs, case)
    prod, prod_left = group(text, prod_specs, case)
    if len(ref) < 2 or len(prod) < 2:
        return [f"**Case {case}**: fewer than two finished runs in a group ({len(ref)} references, {len(prod)} "
                "production): no comparison.", ""]
    lines = [f"**Case {case}**: {len(ref)} reference runs against {len(prod)} production runs"
             + (f" ({ref_left} unfinished reference run(s) left out)" if ref_left else "")
             + (f" ({prod_left} unfinished production run(s) left out)" if prod_left else "")
             + "; mean (range), standard error from the runs' spread; the difference in e (or in count), and the "
               "combined standard error.",
             "",
             "| at | references | production | production against the references |",
             "| --- | --- | --- | --- |"]
    for k, name in enumerate(TARGETS):
        r = [row[2][k] for row in ref if len(row[2]) > k and not math.isnan(row[2][k])]
        p = [row[2][k] for row in prod if len(row[2]) > k and not math.isnan(row[2][k])]
        if len(r) < 2 or len(p) < 2:
            continue
        pct, d, se = difference(r, p)
        bold = "**" if k == TOP else ""
        lines.append(f"| {bold}e, {name}{bold} | {summary(r)} | {summary(p)} | {bold}{pct:+.1f} %{bold} "
                     f"({d:+.2f}, {se:.2f}; {in_se(d, se)} SE) |")
    top = TARGETS[TOP].replace("load ", "")
    for k, cls in enumerate(("FF", "EF", "EE")):
        r = [row[3][k] for row in ref if row[3]]
        p = [row[3][k] for row in prod if row[3]]
        if len(r) > 1 and len(p) > 1:
            pct, d, se = difference(r, p)
            lines.append(f"| {cls} contacts at {top} | {summary(r, '{:.1f}', '{:.1f}')} | "
                         f"{summary(p, '{:.1f}', '{:.1f}')} | {pct:+.0f} % ({d:+.1f}, {se:.1f}; {in_se(d, se)} SE) |")
    r = [row[4] for row in ref if row[4] is not None]
    p = [row[4] for row in prod if row[4] is not None]
    if len(r) > 1 and len(p) > 1:
        _, d, se = difference(r, p, relative=False)
        lines.append(f"| K0 at {top} | {summary(r, '{:.2f}')} | {summary(p, '{:.2f}')} | {d:+.2f} ({se:.2f}; "
                     f"{in_se(d, se)} SE) |")
    return lines + [""]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--doc", default=os.path.join(ROOT, "docs", "speed-accuracy.md"))
    p.add_argument("--label", required=True, help="the study block of --doc this table goes into")
    p.add_argument("--cases", nargs="+", default=["B", "A"])
    p.add_argument("--ref", nargs="+", required=True, help="LABEL:PREFIX of the reference's runs")
    p.add_argument("--prod", nargs="+", required=True, help="LABEL:PREFIX of the runs compared with them")
    args = p.parse_args()
    text = open(args.doc).read()
    quoted = " ".join(f'"{a}"' if " " in a else a for a in sys.argv[1:])
    lines = [f"Study `{args.label}` (from the study blocks named in its command, not from new runs). Command: "
             f"`/usr/bin/python3 bench/loading_compare.py {quoted}`.", ""]
    for c in args.cases:
        lines += case_table(text, c, args.ref, args.prod)
    block = "\n".join(lines)
    print(block)
    sa.write_study_block(args.doc, args.label, block)


if __name__ == "__main__":
    main()
