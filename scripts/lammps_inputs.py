#!/usr/bin/env python3
"""Writes a LAMMPS data file and input script that run the same work as a claydem bench configuration.

Input: a directory written by `bench_cpu --write-config DIR` (template.csv, <config>_poses.csv,
<config>_info.txt, lammps_table.txt). Output: DIR/<config>.data and DIR/<config>.in.

The LAMMPS model: one atom per template sphere (atom_style molecular, molecule = platelet, type 1 = face,
type 2 = edge), rigid bodies by fix rigid/small (molecule), the claydem law as pair_style table between the
three type pairs (tabulated by bench_cpu from claydem's law_force / law_energy against the centre distance),
intra-platelet pairs excluded from the neighbour list, the same skin and time step, units as in claydem
(um, pg, us, nN: `units lj` is just a consistent system). The platelet mass is spread evenly over its
spheres, so LAMMPS's point-mass inertia differs from claydem's prism inertia: it does not change the work.
"""
import argparse
import math
import os


def read_csv_rows(path):
    rows, box = [], None
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            if line.startswith("#"):
                if "box" in line and ":" in line:
                    box = [float(v) for v in line.split(":", 1)[1].split()]
                continue
            rows.append(line.split(","))
    return rows, box


def quat_matrix(w, x, y, z):
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", help="directory written by bench_cpu --write-config")
    ap.add_argument("--config", default="dense", help="configuration name (default dense)")
    ap.add_argument("--steps", type=int, default=200, help="steps to run (default 200)")
    ap.add_argument("--fix", choices=["rigid/small", "rigid"], default="rigid/small",
                    help="LAMMPS rigid-body fix: rigid/small (default; needs the body extent as ghost cutoff) or the "
                         "global rigid (bodies reduced over all ranks, no ghost requirement)")
    args = ap.parse_args()
    d = args.dir

    tmpl_rows, _ = read_csv_rows(os.path.join(d, "template.csv"))
    spheres = [(float(r[0]), float(r[1]), float(r[2]), float(r[3]), r[4].strip()) for r in tmpl_rows if r[0] != "x"]
    pose_rows, box = read_csv_rows(os.path.join(d, args.config + "_poses.csv"))
    poses = [[float(v) for v in r] for r in pose_rows if r[0] != "id"]
    if box is None:
        raise SystemExit("the poses file has no '# box' line: LAMMPS needs a periodic box here")
    info = {}
    with open(os.path.join(d, args.config + "_info.txt")) as f:
        for line in f:
            k, *v = line.split()
            info[k] = [float(x) for x in v]
    mass_atom = info["mass_pg"][0] / len(spheres)
    lo = [box[0], box[2], box[4]]
    L = [box[1] - box[0], box[3] - box[2], box[5] - box[4]]

    lines = ["LAMMPS data file written by claydem scripts/lammps_inputs.py", "",
             f"{len(poses) * len(spheres)} atoms", "2 atom types", "",
             f"{box[0]!r} {box[1]!r} xlo xhi", f"{box[2]!r} {box[3]!r} ylo yhi", f"{box[4]!r} {box[5]!r} zlo zhi", "",
             "Masses", "", f"1 {mass_atom!r}", f"2 {mass_atom!r}", "", "Atoms # molecular", ""]
    atom = 0
    for p in poses:
        pid, cx, cy, cz, qw, qx, qy, qz = p
        R = quat_matrix(qw, qx, qy, qz)
        for (ox, oy, oz, _r, kind) in spheres:
            x = [cx + R[0][0] * ox + R[0][1] * oy + R[0][2] * oz,
                 cy + R[1][0] * ox + R[1][1] * oy + R[1][2] * oz,
                 cz + R[2][0] * ox + R[2][1] * oy + R[2][2] * oz]
            img = [math.floor((x[a] - lo[a]) / L[a]) for a in range(3)]
            w = [x[a] - img[a] * L[a] for a in range(3)]
            atom += 1
            lines.append(f"{atom} {int(pid) + 1} {1 if kind == 'face' else 2} {w[0]!r} {w[1]!r} {w[2]!r} "
                         f"{img[0]} {img[1]} {img[2]}")
    with open(os.path.join(d, args.config + ".data"), "w") as f:
        f.write("\n".join(lines) + "\n")

    rad = {"face": max(s[3] for s in spheres if s[4] == "face"), "edge": max(s[3] for s in spheres if s[4] == "edge")}
    cut = info["cutoff_um"][0]
    dt = info["dt_us"][0]
    skin = info["skin_um"][0]
    # fix rigid/small needs every atom of a body within the ghost cutoff of its owner: the body's extent.
    extent = max(math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2) + s[3] for s in spheres)
    comm_cut = round(extent + 0.05, 3)
    comm_line = f"comm_modify cutoff {comm_cut!r}\n" if args.fix == "rigid/small" else ""
    inp = f"""# LAMMPS input written by claydem scripts/lammps_inputs.py: the '{args.config}' configuration of bench_cpu
units lj
atom_style molecular
boundary p p p
read_data {args.config}.data
pair_style table linear 20000
pair_coeff 1 1 lammps_table.txt FF {2 * rad['face'] + cut!r}
pair_coeff 1 2 lammps_table.txt EF {rad['face'] + rad['edge'] + cut!r}
pair_coeff 2 2 lammps_table.txt EE {2 * rad['edge'] + cut!r}
neighbor {skin!r} bin
neigh_modify exclude molecule/intra all delay 0 every 1 check yes
{comm_line}fix rigid all {args.fix} molecule
timestep {dt!r}
thermo {args.steps}
run {args.steps}
"""
    with open(os.path.join(d, args.config + ".in"), "w") as f:
        f.write(inp)
    print(f"wrote {args.config}.data ({atom} atoms, {len(poses)} bodies) and {args.config}.in in {d}")


if __name__ == "__main__":
    main()
