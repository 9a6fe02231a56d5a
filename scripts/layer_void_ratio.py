#!/usr/bin/env python3
"""The void ratio of a cylinder sample layer by layer, from an analysed snapshot of a run directory.

A sediment that consolidates under its own weight is densest at its base; one whose structure is set by the law
alone is not. Each platelet counts in the layer that holds its centre, with the platelet volume of the run's
generation (solid_fraction x cylinder volume / platelets), and each layer also gets the weight of the platelets
above it over the cylinder's area (gravity x gravity_factor x platelet mass: the stress the layer carries at rest).

    /usr/bin/python3 scripts/layer_void_ratio.py RUN_DIR [RUN_DIR ...] [--snapshot snapshot_0000_settle] [--layer 1.0]

Needs RUN_DIR/analysis/<snapshot>.platelets.csv (claydem analyze RUN_DIR) and RUN_DIR/case.resolved.toml.
"""
import argparse
import bisect
import csv
import math
import os
import sys
import tomllib


def profile(run, snapshot="snapshot_0000_settle", layer=1.0):
    """The layers of RUN's analysed snapshot: {"rows": [(lo, hi, platelets, solid fraction, e, weight above kPa)],
    "weight": a platelet's weight nN, "gravity_factor", "diameter", "platelets", "top": the highest centre, "full": the
    index of the highest layer whose top lies at least a platelet diameter below the highest centre (the surface is
    rough: the layers above it are partly empty)}. Raises FileNotFoundError or ValueError with the file named."""
    table = os.path.join(run, "analysis", snapshot + ".platelets.csv")
    case_file = os.path.join(run, "case.resolved.toml")
    for f in (table, case_file):
        if not os.path.exists(f):
            raise FileNotFoundError(f"{f}: missing (run `claydem analyze {run}` for the analysis)")
    with open(case_file, "rb") as f:
        case = tomllib.load(f)
    cont = case["scene"]["container"]
    if cont.get("type") != "cylinder":
        raise ValueError(f"{case_file}: scene.container.type = {cont.get('type')!r}; needs a cylinder")
    area = math.pi * cont["diameter"] ** 2 / 4
    z = sorted(float(r["z"]) for r in csv.DictReader(open(table)))
    n = len(z)
    v_plate = case["scene"]["solid_fraction"] * area * cont["height"] / n
    g = case["physics"]["gravity"] * case["speed"]["gravity_factor"]
    mass = case["platelet"]["density"] * case["speed"]["density_scale"] * v_plate
    weight = mass * g  # nN: pg um/us^2 = 1e-15 kg * 1e-6 m / 1e-12 s^2 = 1e-9 N
    rows, k, lo, full = [], 0, 0.0, 0
    while lo <= z[-1]:
        hi = lo + layer
        below_hi = bisect.bisect_left(z, hi)  # z is sorted
        count, above = below_hi - bisect.bisect_left(z, lo), n - below_hi
        phi = count * v_plate / (area * layer)
        rows.append((lo, hi, count, phi, 1 / phi - 1 if phi > 0 else math.inf, above * weight / area))
        if hi <= z[-1] - case["platelet"]["diameter"]:
            full = k
        k += 1
        lo = k * layer
    return {"rows": rows, "weight": weight, "gravity_factor": case["speed"]["gravity_factor"],
            "diameter": cont["diameter"], "platelets": n, "top": z[-1], "full": full}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--snapshot", default="snapshot_0000_settle")
    ap.add_argument("--layer", type=float, default=1.0, help="layer thickness, um (default 1)")
    a = ap.parse_args()
    if not a.layer > 0:
        sys.exit(f"layer_void_ratio.py: --layer must be > 0 um, got {a.layer}")
    for run in a.runs:
        try:
            p = profile(run, a.snapshot, a.layer)
        except (FileNotFoundError, ValueError) as e:
            sys.exit(f"layer_void_ratio.py: {e}")
        print(f"{run} ({a.snapshot}): {p['platelets']} platelets, cylinder {p['diameter']} um across; platelet weight "
              f"{p['weight']:.3g} nN (gravity x {p['gravity_factor']:g}); highest centre {p['top']:.2f} um")
        print("| layer (centres), um | platelets | solid fraction | e | weight above, kPa |")
        print("| --- | --- | --- | --- | --- |")
        for i, (lo, hi, count, phi, e, w) in enumerate(p["rows"]):
            mark = " (top full layer)" if i == p["full"] else ""
            print(f"| {lo:.1f}–{hi:.1f}{mark} | {count} | {phi:.4f} | {e:.2f} | {w:.4f} |")
        print()


if __name__ == "__main__":
    main()
