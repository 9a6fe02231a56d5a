// Python access to claydem's core (pybind11): read a case with overrides, the template and the scene as numpy
// arrays, snapshots and series of a run directory, and the structure analysis of a configuration.
//
//   import claydem
//   case = claydem.load_case("cases/ci/A.toml", ["scene.platelets=20"])
//   scene = claydem.build_scene(case)          # dict of numpy arrays (id, pos, quat, vel, ...)
//   snap = claydem.read_snapshot("runs/x/snapshot_0000_settle.h5")
//   series = claydem.read_series("runs/x")     # dict column -> numpy array
//   result = claydem.analyze_snapshot("runs/x", "runs/x/snapshot_0000_settle.h5")
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "analysis/analysis.hpp"
#include "analysis/analysis_io.hpp"
#include "build_info.hpp"
#include "case.hpp"
#include "case_reader.hpp"
#include "output.hpp"
#include "scene.hpp"

namespace py = pybind11;
using namespace claydem;

namespace {

py::array_t<double> rows3(const std::vector<Vec3>& v) {
  py::array_t<double> a({static_cast<py::ssize_t>(v.size()), py::ssize_t{3}});
  auto m = a.mutable_unchecked<2>();
  for (size_t i = 0; i < v.size(); ++i) {
    m(i, 0) = v[i].x;
    m(i, 1) = v[i].y;
    m(i, 2) = v[i].z;
  }
  return a;
}

py::array_t<double> rows4(const std::vector<Quat>& v) {
  py::array_t<double> a({static_cast<py::ssize_t>(v.size()), py::ssize_t{4}});
  auto m = a.mutable_unchecked<2>();
  for (size_t i = 0; i < v.size(); ++i) {
    m(i, 0) = v[i].w;
    m(i, 1) = v[i].x;
    m(i, 2) = v[i].y;
    m(i, 3) = v[i].z;
  }
  return a;
}

template <class T>
py::array_t<T> column(const std::vector<T>& v) {
  py::array_t<T> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

py::dict state_dict(const PlateletState& s) {
  py::dict d;
  d["id"] = column(s.id);
  d["pos"] = rows3(s.pos);
  d["quat"] = rows4(s.quat);
  d["vel"] = rows3(s.vel);
  d["angmom"] = rows3(s.angmom);
  d["force"] = rows3(s.force);
  d["torque"] = rows3(s.torque);
  return d;
}

py::list walls_list(const std::vector<Wall>& walls) {
  py::list out;
  for (const auto& w : walls) {
    py::dict d;
    d["name"] = w.name;
    d["type"] = w.type == WallType::CylinderInside ? "cylinder" : "plane";
    d["point"] = py::make_tuple(w.point.x, w.point.y, w.point.z);
    d["normal"] = py::make_tuple(w.normal.x, w.normal.y, w.normal.z);
    d["radius"] = w.radius;
    d["speed"] = w.speed;
    out.append(d);
  }
  return out;
}

py::dict template_dict(const PlateletTemplate& t) {
  py::dict d;
  d["offset"] = rows3(t.offset);  // every variant, variant v's sphere i at row v * count + i
  d["radius"] = column(t.radius);
  std::vector<int> kind(t.kind.begin(), t.kind.end());
  d["kind"] = column(kind);  // 0 face, 1 edge
  d["variants"] = t.variants;
  d["spheres_per_platelet"] = t.count();
  d["mass_pg"] = t.mass;
  d["inertia_pg_um2"] = py::make_tuple(t.inertia.x, t.inertia.y, t.inertia.z);
  return d;
}

py::dict result_dict(const AnalysisResult& r) {
  py::dict d;
  py::dict counts;
  for (int k = 0; k < kNumLawClasses; ++k) counts[kLawClassNames[k]] = r.count[k];
  d["contacts"] = counts;
  d["platelet_contacts"] = r.contacts.size();
  d["wall_contacts"] = r.wall_contacts.size();
  d["cohesive_FF"] = r.cohesive_ff;
  d["stack_id"] = column(r.stack_id);
  d["degree"] = column(r.degree);
  d["stack_size"] = column(r.stack_size);
  d["stacks"] = r.stacks;
  d["free_platelets"] = r.free_platelets;
  d["bodies"] = r.bodies;
  d["coordination"] = r.coordination;
  d["body_coordination"] = r.body_coordination;
  d["ff_separations"] = column(r.ff_separations);
  d["fractal_D"] = r.fractal.has_fit() ? py::object(py::float_(r.fractal.D)) : py::object(py::none());
  return d;
}

}  // namespace

PYBIND11_MODULE(claydem, m) {
  m.doc() = "claydem: the case reader, scene builder, snapshot and series readers and the structure analysis";
  m.attr("__version__") = build_summary();
  py::register_exception<CaseError>(m, "CaseError", PyExc_ValueError);
  py::register_exception<SceneError>(m, "SceneError", PyExc_ValueError);

  py::class_<Case>(m, "Case")
      .def_readonly("name", &Case::name)
      .def_readonly("file", &Case::file)
      .def_readonly("resolved_toml", &Case::resolved_toml, "the case as understood, every default filled in")
      .def_property_readonly("stages", [](const Case& c) {
        py::list out;
        for (const auto& st : c.stages) out.append(py::make_tuple(st.name, st.type));
        return out;
      });
  m.def("load_case", [](const std::string& path, const std::vector<std::string>& overrides) {
    return read_case_file(path, overrides);
  }, py::arg("path"), py::arg("overrides") = std::vector<std::string>{},
        "Reads and validates a case file; overrides are 'section.key=value' as with --set");
  m.def("demo_case", [] { return read_case_string(demo_case_text(), "<embedded demo case>"); });
  m.def("platelet_template", [](const Case& c) { return template_dict(make_template(c)); },
        "The case's platelet template (body frame) as numpy arrays");
  m.def("build_scene", [](const Case& c) {
    const PlateletTemplate t = make_template(c);
    const Scene s = build_scene(c, t);
    py::dict d = state_dict(s.state);
    d["walls"] = walls_list(s.walls);
    d["summary"] = s.summary;
    return d;
  }, "The case's initial scene: platelet state as numpy arrays, walls, summary");
  m.def("read_snapshot", [](const std::string& path) {
    const Snapshot s = read_snapshot_h5(path);
    py::dict d = state_dict(s.state);
    d["walls"] = walls_list(s.walls);
    d["step"] = s.step;
    d["time_us"] = s.time;
    d["stage"] = s.stage;
    d["case"] = s.case_name;
    return d;
  });
  m.def("list_snapshots", &list_snapshots);
  m.def("read_series", [](const std::string& run_dir) {
    const RunInputs in = load_run_inputs(run_dir);
    py::dict d;
    for (size_t c = 0; c < in.series_columns.size(); ++c) {
      std::vector<double> col;
      for (const auto& row : in.series_rows) col.push_back(c < row.size() ? row[c] : NAN);
      d[py::str(in.series_columns[c])] = column(col);
    }
    return d;
  }, "series.csv of a run directory: column name -> numpy array");
  m.def("analyze_snapshot", [](const std::string& run_dir, const std::string& snapshot) {
    const RunInputs in = load_run_inputs(run_dir);
    const Snapshot s = read_snapshot_h5(snapshot);
    return result_dict(analyze(in.tmpl, in.options, s.state, s.walls, s.box));
  }, "Structure analysis (contacts per class, stacks, coordination, fractal D) of one snapshot of a run");
}
