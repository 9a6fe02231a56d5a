#!/usr/bin/env python3
"""scripts/layer_void_ratio.py on a run directory written here with known numbers: the layer counts, solid
fractions, void ratios and the weight each layer carries, the top full layer, and the errors for a missing analysis
and a box container. Exit 0 when every check holds."""
import math
import os
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts"))
import layer_void_ratio as lvr  # noqa: E402

CASE = """[run]
name = "reduced_B"
[platelet]
density = 2.6
diameter = 1.0
[scene]
solid_fraction = 0.06
[scene.container]
type = "{kind}"
diameter = 2.0
height = 10.0
[physics]
gravity = 1e-5
[speed]
gravity_factor = 1000.0
density_scale = 1.0
"""


def write_run(root, kind, z):
    os.makedirs(os.path.join(root, "analysis"))
    open(os.path.join(root, "case.resolved.toml"), "w").write(CASE.format(kind=kind))
    with open(os.path.join(root, "analysis", "snapshot_0000_settle.platelets.csv"), "w") as f:
        f.write("index,id,x,y,z\n")
        for i, v in enumerate(z):
            f.write(f"{i},{i},0,0,{v}\n")


def near(a, b, what):
    if not math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15):
        sys.exit(f"check_layer_void_ratio: {what}: {a} != {b}")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        z = [0.1 * k for k in range(10)] + [1.1, 1.3, 1.5, 1.7, 1.9] + [2.5]  # 10, 5, 1 per layer
        run = os.path.join(tmp, "run")
        write_run(run, "cylinder", z)
        p = lvr.profile(run)
        area = math.pi  # diameter 2
        v = 0.06 * area * 10.0 / len(z)
        w = 2.6 * v * 1e-5 * 1000.0
        near(p["weight"], w, "platelet weight")
        rows = p["rows"]
        if [r[2] for r in rows] != [10, 5, 1]:
            sys.exit(f"check_layer_void_ratio: layer counts {[r[2] for r in rows]}, expected [10, 5, 1]")
        for r, count, above in zip(rows, (10, 5, 1), (6, 1, 0)):
            near(r[3], count * v / area, f"solid fraction of layer {r[0]}")
            near(r[4], 1 / (count * v / area) - 1, f"e of layer {r[0]}")
            near(r[5], above * w / area, f"weight above layer {r[0]}")
        # The highest centre is 2.5 um: a layer is full when its top lies a diameter (1 um) below it, i.e. <= 1.5.
        if p["full"] != 0:
            sys.exit(f"check_layer_void_ratio: top full layer {p['full']}, expected 0")
        # Errors name the file.
        try:
            lvr.profile(os.path.join(tmp, "nothing"))
            sys.exit("check_layer_void_ratio: a missing run directory raised nothing")
        except FileNotFoundError as e:
            if "platelets.csv" not in str(e):
                sys.exit(f"check_layer_void_ratio: the missing-file error does not name the file: {e}")
        box = os.path.join(tmp, "box")
        write_run(box, "box", z)
        try:
            lvr.profile(box)
            sys.exit("check_layer_void_ratio: a box container raised nothing")
        except ValueError as e:
            if "case.resolved.toml" not in str(e) or "cylinder" not in str(e):
                sys.exit(f"check_layer_void_ratio: the container error does not say which file and what: {e}")
    print("check_layer_void_ratio: layers, weights, top full layer and errors as expected")
    return 0


if __name__ == "__main__":
    sys.exit(main())
