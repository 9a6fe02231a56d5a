#!/usr/bin/env python3
"""bench/loading_compare.py on a page written here with known rows: the groups picked by block and prefix, an
unfinished row left out and counted, the means, ranges and standard errors, the differences with their combined
standard error, the contacts and K0 at the top target, and the error for a missing block. Exit 0 when every check
holds."""
import math
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "bench"))
sys.path.insert(0, HERE)
import loading_compare as lc  # noqa: E402
from checklib import Checks  # noqa: E402

HEAD = "| variant | status | CPU s | steps | e per target | Δe at top target | FF/EF/EE at top | K0 at top |\n" \
       "| --- | --- | --- | --- | --- | --- | --- | --- |\n"


def block(label, rows):
    return (f"<!-- study:{label}:begin -->\nStudy `{label}`.\n\n**Case B** — from somewhere.\n\n{HEAD}"
            + "".join(rows) + f"\n<!-- study:{label}:end -->\n")


def row(name, status, es, ffeeee, k0):
    return f"| {name} | {status} | 1 | 1e+06 | {' '.join(f'{e:.3f}' for e in es)} | – | {ffeeee} | {k0} |\n"


PAGE = ("# page\n"
        + block("refs", [row("reference loading", "finished", [6, 4, 3, 2.0, 2.1, 2.2], "10/40/10", "1.00"),
                         row("reference loading, dt x(1+1e-6)", "finished", [6, 4, 3, 3.0, 3.1, 3.2], "20/40/12",
                             "1.20"),
                         row("reference loading, dt x(1-1e-6)", "stopped", [6, 4], "–", "–"),
                         row("base (quick loading)", "finished", [9, 9, 9, 9.0, 9, 9], "1/1/1", "9.00")])
        + block("prod", [row("production loading", "finished", [5, 4, 3, 2.4, 2.5, 2.6], "12/44/10", "0.80"),
                         row("production, dt x(1+1e-6)", "finished", [5, 4, 3, 2.6, 2.7, 2.8], "14/46/12", "1.00"),
                         row("production + cap 0.001", "finished", [7, 7, 7, 7.0, 7, 7], "1/1/1", "5.00")]))


def near(a, b, tol=1e-9):
    return abs(a - b) <= tol


def main():
    check = Checks("check_loading_compare")

    ref, ref_left = lc.group(PAGE, ["refs:reference loading"], "B")
    prod, prod_left = lc.group(PAGE, ["prod:production loading", "prod:production, dt"], "B")
    check([r[0] for r in ref] == ["reference loading", "reference loading, dt x(1+1e-6)"], f"reference rows {ref}")
    check(ref_left == 1 and prod_left == 0, f"unfinished counts {ref_left}, {prod_left}")
    check(len(prod) == 2, f"production rows {[r[0] for r in prod]} (the prefix must leave out '+ cap')")
    check(ref[1][3] == (20, 40, 12) and near(ref[1][4], 1.2), f"contacts and K0 read {ref[1][3:]}")

    m, lo, hi, se = lc.stats([2.0, 3.0])
    check(near(m, 2.5) and near(lo, 2.0) and near(hi, 3.0) and near(se, 0.5), f"stats {m, lo, hi, se}")
    pct, d, cse = lc.difference([2.0, 3.0], [2.4, 2.6])
    # production 2.5 against 2.5: 0 %; SEs 0.5 and 0.1 -> combined sqrt(0.26)
    check(near(pct, 0.0) and near(d, 0.0) and near(cse, math.sqrt(0.26)), f"difference {pct, d, cse}")

    lines = lc.case_table(PAGE, "B", ["refs:reference loading"], ["prod:production loading", "prod:production, dt"])
    text = "\n".join(lines)
    check("2 reference runs against 2 production runs" in text and "1 unfinished reference run(s) left out" in text,
          f"case header: {lines[0]}")
    top = next((ln for ln in lines if ln.startswith("| **e, load 12.8 kPa**")), "")
    check("2.500 (2.000–3.000), 0.50" in top and "2.500 (2.400–2.600), 0.10" in top and "+0.0 %" in top
          and f"{math.sqrt(0.26):.2f}" in top, f"top target row: {top}")
    first = next((ln for ln in lines if ln.startswith("| e, load 0.2 kPa")), "")
    check("-16.7 %" in first and "(-1.00, 0.00; – SE)" in first, f"0.2 kPa row (no spread in either group): {first}")
    ff = next((ln for ln in lines if ln.startswith("| FF contacts")), "")
    check("15.0 (10.0–20.0), 5.0" in ff and "13.0 (12.0–14.0), 1.0" in ff and "-13 %" in ff, f"FF row: {ff}")
    k0 = next((ln for ln in lines if ln.startswith("| K0")), "")
    check("1.10 (1.00–1.20), 0.10" in k0 and "-0.20" in k0, f"K0 row: {k0}")
    few = lc.case_table(PAGE, "B", ["refs:reference loading, dt x(1+1e-6)"], ["prod:production"])
    check("fewer than two finished runs" in few[0], f"one reference run: {few[0]}")

    with tempfile.TemporaryDirectory() as tmp:
        page = os.path.join(tmp, "page.md")
        open(page, "w").write(PAGE)
        script = os.path.join(HERE, "..", "..", "bench", "loading_compare.py")
        bad = subprocess.run([sys.executable, script, "--doc", page, "--label", "out", "--cases", "B",
                              "--ref", "nosuch:reference", "--prod", "prod:production"], capture_output=True, text=True)
        check(bad.returncode != 0 and "no study block `nosuch`" in bad.stderr, f"missing block: {bad.stderr!r}")
        check(open(page).read() == PAGE, "a failed run changed the page")
        ok = subprocess.run([sys.executable, script, "--doc", page, "--label", "out", "--cases", "B",
                             "--ref", "refs:reference loading", "--prod", "prod:production loading",
                             "prod:production, dt"], capture_output=True, text=True)
        out = open(page).read()
        check(ok.returncode == 0 and "<!-- study:out:begin -->" in out and "**e, load 12.8 kPa**" in out,
              f"written block: rc {ok.returncode} {ok.stderr}")

    return check.report()


if __name__ == "__main__":
    sys.exit(main())
