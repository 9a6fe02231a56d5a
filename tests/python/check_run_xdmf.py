#!/usr/bin/env python3
"""Runs a small claydem case with snapshots and checks RUN_DIR/run.xdmf against the XDMF 3 schema as ParaView
reads it: a temporal collection of spatial collections, one per snapshot, at the snapshot's simulated time;
every DataItem names an HDF5 dataset that exists with the stated dimensions, number type and precision;
topologies agree with their geometry; the wall meshes sit where the snapshot's walls are.

    check_run_xdmf.py CLAYDEM_BINARY WORK_DIR [--paraview]

--paraview: also open the series with ParaView's own XDMF reader (exit 77, a skip, when ParaView's Python
module is not installed)."""
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

try:
    import h5py
    import numpy as np
except ImportError as e:  # a bare machine (the GPU one) may lack python3-h5py: a skip, not a failure
    print(f"SKIP: {e}")
    sys.exit(77)

CASE = """[run]
name = "xdmf"
[law.FF]
A = 0.45
ell = 0.0024
[law.EF]
A = 0.05
ell = 0.0024
[law.EE]
A = 0.05
ell = 0.0024
[law.FW]
A = 0.45
ell = 0.0024
[law.EW]
A = 0.05
ell = 0.0024
[scene]
source = "random"
platelets = 4
[scene.container]
type = "cylinder"
diameter = 3.0
height = 3.0
[time]
dt = 1e-4
[[stages]]
type = "settle"
name = "drop"
max_time = 0.006
check_interval = 0.001
ke_per_platelet = 0.0
[output]
series_interval = 0.001
snapshot_interval = 0.001
xdmf_spheres = SPHERES
[fidelity]
barriers = false
"""

failures = []


def expect(cond, what):
    if not cond:
        failures.append(what)


def data_item(item, run_dir, h5cache):
    """The dataset a DataItem names, checked against its Dimensions, NumberType and Precision."""
    expect(item.get("Format") == "HDF", f"DataItem format {item.get('Format')}")
    file, path = item.text.strip().split(":", 1)
    full = os.path.join(run_dir, file)
    expect(os.path.exists(full), f"{file}: referenced file missing")
    f = h5cache.setdefault(full, h5py.File(full, "r"))
    expect(path in f, f"{file}:{path}: no such dataset")
    ds = f[path]
    dims = tuple(int(v) for v in item.get("Dimensions").split())
    expect(ds.shape == dims, f"{file}:{path}: shape {ds.shape}, XDMF says {dims}")
    kind = {"Float": "f", "Int": "i", "UInt": "u"}[item.get("NumberType", "Float")]
    expect(ds.dtype.kind == kind, f"{file}:{path}: dtype {ds.dtype}, XDMF says {item.get('NumberType')}")
    expect(ds.dtype.itemsize == int(item.get("Precision", "4")), f"{file}:{path}: precision {ds.dtype.itemsize}")
    return f, np.asarray(ds)


def check_series(run_dir, spheres):
    root = ET.parse(os.path.join(run_dir, "run.xdmf")).getroot()
    expect(root.tag == "Xdmf" and root.get("Version") == "3.0", "root is not <Xdmf Version=3.0>")
    domain = root.find("Domain")
    series = domain.find("Grid")
    expect(series.get("GridType") == "Collection" and series.get("CollectionType") == "Temporal",
           "the run grid is not a temporal collection")
    snapshots = sorted(n for n in os.listdir(run_dir) if n.startswith("snapshot_") and n.endswith(".h5"))
    steps = series.findall("Grid")
    expect(len(steps) == len(snapshots) and len(snapshots) >= 4, f"{len(steps)} time steps for {len(snapshots)} snapshots")
    h5cache = {}
    times = []
    for step, name in zip(steps, snapshots):
        expect(step.get("CollectionType") == "Spatial", f"{name}: not a spatial collection")
        t = float(step.find("Time").get("Value"))
        times.append(t)
        with h5py.File(os.path.join(run_dir, name), "r") as snap:
            expect(math.isclose(t, snap.attrs["time_us"], rel_tol=1e-12), f"{name}: time {t} != {snap.attrs['time_us']}")
            walls = snap["walls"]
            wall_names = walls.attrs["names"].decode() if isinstance(walls.attrs["names"], bytes) else walls.attrs["names"]
            wall_names = wall_names.split(",")
            wall_point = np.asarray(walls["point"])
            wall_radius = np.asarray(walls["radius"])
        grids = {g.get("Name"): g for g in step.findall("Grid")}
        expect({"platelets", "wall_bottom", "wall_top", "wall_cylinder"} <= set(grids), f"{name}: grids {sorted(grids)}")
        expect(("spheres" in grids) == spheres, f"{name}: spheres grid present = {'spheres' in grids}")
        for gname, g in grids.items():
            topo, geo = g.find("Topology"), g.find("Geometry")
            expect(geo.get("GeometryType") == "XYZ", f"{name}/{gname}: geometry type")
            _, pts = data_item(geo.find("DataItem"), run_dir, h5cache)
            expect(pts.ndim == 2 and pts.shape[1] == 3, f"{name}/{gname}: points not n x 3")
            n_el = int(topo.get("NumberOfElements"))
            if topo.get("TopologyType") == "Polyvertex":
                expect(n_el == pts.shape[0], f"{name}/{gname}: {n_el} vertices for {pts.shape[0]} points")
            else:
                expect(topo.get("TopologyType") == "Quadrilateral", f"{name}/{gname}: topology {topo.get('TopologyType')}")
                _, quads = data_item(topo.find("DataItem"), run_dir, h5cache)
                expect(quads.shape == (n_el, 4), f"{name}/{gname}: connectivity {quads.shape}")
                expect(quads.min() >= 0 and quads.max() < pts.shape[0], f"{name}/{gname}: index out of range")
            for a in g.findall("Attribute"):
                _, v = data_item(a.find("DataItem"), run_dir, h5cache)
                expect(v.shape[0] == pts.shape[0], f"{name}/{gname}/{a.get('Name')}: {v.shape[0]} values, {pts.shape[0]} points")
                expect(a.get("Center") == "Node", f"{name}/{gname}/{a.get('Name')}: not node-centred")
                expect(a.get("AttributeType") == ("Vector" if v.ndim == 2 else "Scalar"), f"{a.get('Name')}: type")
            if gname == "platelets":
                names = {a.get("Name") for a in g.findall("Attribute")}
                expect({"id", "velocity", "force", "normal"} <= names, f"{name}: platelet attributes {sorted(names)}")
        # The wall meshes lie on the snapshot's walls: the top platen at its z, the cylinder at its radius.
        _, top = data_item(grids["wall_top"].find("Geometry/DataItem"), run_dir, h5cache)
        zt = wall_point[wall_names.index("top")][2]
        expect(np.allclose(top[:, 2], zt), f"{name}: top platen mesh at z {top[:, 2]}, wall at {zt}")
        _, cyl = data_item(grids["wall_cylinder"].find("Geometry/DataItem"), run_dir, h5cache)
        k = wall_names.index("cylinder")
        r = np.hypot(cyl[:, 0] - wall_point[k][0], cyl[:, 1] - wall_point[k][1])
        expect(np.allclose(r, wall_radius[k]), f"{name}: cylinder mesh radius {r.min()}..{r.max()}, wall {wall_radius[k]}")
        expect(math.isclose(cyl[:, 2].max(), zt) and math.isclose(cyl[:, 2].min(), wall_point[wall_names.index('bottom')][2]),
               f"{name}: cylinder mesh does not span the platens")
    expect(all(b > a for a, b in zip(times, times[1:])), f"times not increasing: {times}")
    for f in h5cache.values():
        f.close()
    return times


def check_paraview(run_dir, times):
    try:
        from paraview import servermanager  # noqa: F401
        import paraview.simple as pv
    except Exception as e:  # ParaView's Python is optional
        print(f"SKIP: ParaView's Python module is not available ({e})")
        sys.exit(77)
    reader = pv.XDMFReader(FileNames=[os.path.join(run_dir, "run.xdmf")])
    reader.UpdatePipelineInformation()
    got = list(reader.TimestepValues)
    expect(len(got) == len(times) and np.allclose(got, times), f"ParaView time steps {got}, snapshots {times}")
    points = []
    for t in times:
        reader.UpdatePipeline(t)
        info = reader.GetDataInformation()
        points.append(info.GetNumberOfPoints())
        # 4 platelets + 4 + 4 + 96 wall mesh points (+ spheres when written).
        expect(info.GetNumberOfPoints() >= 4 + 4 + 4 + 96, f"ParaView at t={t}: {info.GetNumberOfPoints()} points")
        names = [reader.PointData[i].Name for i in range(len(reader.PointData))]
        expect("velocity" in names and "force" in names, f"ParaView point arrays {names}")
    print(f"ParaView {pv.GetParaViewVersion()} XDMFReader: {len(got)} time steps {got}, points {points}")


def main():
    binary, work = sys.argv[1], sys.argv[2]
    paraview = "--paraview" in sys.argv[3:]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    for spheres in ([False, True] if not paraview else [True]):
        case = os.path.join(work, f"xdmf_{spheres}.toml")
        with open(case, "w") as f:
            f.write(CASE.replace("SPHERES", "true" if spheres else "false"))
        run_dir = os.path.join(work, f"run_{spheres}")
        p = subprocess.run([binary, "run", case, "--out", run_dir, "--threads", "1", "--backend", "cpu"],
                           capture_output=True, text=True)
        if p.returncode != 0:
            print(p.stdout, p.stderr)
            sys.exit(f"claydem run failed ({p.returncode})")
        times = check_series(run_dir, spheres)
        if paraview:
            check_paraview(run_dir, times)
    for f in failures:
        print("FAIL:", f)
    print(f"run.xdmf: {len(failures)} failure(s)")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
