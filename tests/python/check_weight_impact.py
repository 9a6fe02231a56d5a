#!/usr/bin/env python3
"""scripts/weight_impact.py on run directories written here with known numbers: the drag and terminal speed from the
settle stage's velocity scaling and the gravity, the settled e and the energy ratio read back, the table's order, and
an unsettled run's mark, and the errors (naming the file) for a run whose settle has not ended and for a fidelity
report without the energy line. Exit 0 when every check holds."""
import math
import os
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts"))
import weight_impact as wi  # noqa: E402
from checklib import Checks  # noqa: E402

CASE = """[run]
name = "{name}"
seed = {seed}
[physics]
gravity = 1e-5
[speed]
gravity_factor = {g}
[[stages]]
name = "settle"
type = "settle"
scale_factor = 0.95
scale_interval = {interval}
[[stages]]
name = "load"
type = "compress"
"""
STAGES = """# produced by: test
stage,type,target_kPa,criterion_met,steps,sim_time_us,wall_seconds,sigma_top_kPa,void_ratio
settle,settle,0,{met},1000,10,1.0,0,{e}
load@0.2kPa,compress,0.2,1,100,1,0.1,0.2,3.0
"""
FIDELITY = "settling: largest platelet kinetic energy {ke:.3e} fJ = {ratio} x the smallest barrier (EE 7.473e-05 fJ); x\n"


def write_run(root, name, seed, g, interval, e, met=1, ratio="16.6", fidelity=True):
    os.makedirs(root)
    open(os.path.join(root, "case.resolved.toml"), "w").write(CASE.format(name=name, seed=seed, g=g, interval=interval))
    stages = STAGES.format(met=met, e=e)
    if met is None:  # the settle stage has not ended: no settle row
        stages = "\n".join(l for l in stages.splitlines() if not l.startswith("settle,")) + "\n"
    open(os.path.join(root, "stages.csv"), "w").write(stages)
    open(os.path.join(root, "run.log"), "w").write("case 'x', backend cuda, 453 platelets (354 000 spheres)\n")
    open(os.path.join(root, "fidelity.txt"), "w").write(
        FIDELITY.format(ke=float(ratio) * 7.473e-05, ratio=ratio) if fidelity else "no energy line\n")


def main():
    check = Checks("check_weight_impact")

    with tempfile.TemporaryDirectory() as tmp:
        quick = os.path.join(tmp, "quick")
        slow = os.path.join(tmp, "slow")
        write_run(quick, "reduced_B", 11, 4000.0, 0.04, 8.5, ratio="23.1")
        write_run(slow, "reduced_B", 12, 400.0, 0.04, 10.6)
        f = wi.facts(quick)
        drag = -math.log(0.95) / 0.04
        check(abs(f["drag"] - drag) < 1e-12 and abs(f["drag"] - 1.2823) < 1e-4, f"drag {f['drag']}")
        check(abs(f["terminal"] - 4000 * 1e-5 / drag) < 1e-15, f"terminal {f['terminal']}")
        check(f["e"] == 8.5 and f["ke_ratio"] == 23.1 and f["barrier"] == "EE", f"read back {f}")
        check((f["case"], f["size"], f["seed"], f["platelets"]) == ("B", "reduced", 11, 453), f"identity {f}")
        s = wi.facts(slow)
        check(abs(s["terminal"] - f["terminal"] / 10) < 1e-15, "a tenth of the gravity, a tenth of the terminal speed")
        rows = wi.table([s, f]).splitlines()
        check(len(rows) == 4 and "| 4000 |" in rows[2] and "| 400 |" in rows[3], f"table order {rows}")
        check("**10.6**" in rows[3] and "≈ 15" in rows[3], f"table row {rows[3]}")
        unsettled = os.path.join(tmp, "unsettled")
        write_run(unsettled, "reduced_B", 13, 40.0, 0.04, 12.4, met=0)
        u = wi.facts(unsettled)
        check(not u["settled"] and f["settled"] and u["t_us"] == 10.0, f"settled flags {u['settled']} {f['settled']}")
        check("NOT settled: stopped at 10 µs" in wi.table([u]), "an unsettled run is marked in the table")
        for bad, args, needle in (("nosettle", {"met": None}, "stages.csv"), ("nofid", {"fidelity": False}, "fidelity.txt")):
            d = os.path.join(tmp, bad)
            write_run(d, "reduced_B", 13, 400.0, 0.04, 9.0, **args)
            try:
                wi.facts(d)
                check.fail(f"{bad}: no error")
            except ValueError as e:
                check(needle in str(e) and d in str(e), f"{bad}: error does not name {needle}: {e}")
        check(wi.main([quick, os.path.join(tmp, "nosettle")]) == 2, "bad input exits 2")
    return check.report()


if __name__ == "__main__":
    sys.exit(main())
