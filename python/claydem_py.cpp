// Python access to claydem's core (pybind11): read a case with overrides, the template and the scene as numpy
// arrays, snapshots and series of a run directory, and the structure analysis of a configuration.
//
//   import claydem
//   case = claydem.load_case("cases/ci/A.toml", ["scene.platelets=20"])
//   scene = claydem.build_scene(case)          # dict of numpy arrays (id, pos, quat, vel, ...)
//   snap = claydem.read_snapshot("runs/x/snapshot_0000_settle.h5")
//   series = claydem.read_series("runs/x")     # dict column -> numpy array
//   result = claydem.analyze_snapshot("runs/x", "runs/x/snapshot_0000_settle.h5")
//   out = claydem.run(case, out="runs/y", threads=1, on_check=lambda c: c.step < 20000)
//                                              # c: step, time_us, stage, criterion quantities, c.state()
//   stages = claydem.read_stages("runs/y")     # stages.csv as a list of dicts
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <fstream>
#include <memory>
#include <sstream>

#include "analysis/analysis.hpp"
#include "analysis/analysis_io.hpp"
#include "build_info.hpp"
#include "case.hpp"
#include "case_reader.hpp"
#include "branch.hpp"
#include "checkpoint.hpp"
#include "config_io.hpp"
#include "output.hpp"
#include "scene.hpp"
#include "simulation.hpp"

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

// What a Python check callback receives: the check's quantities (copied), and the state of the run while the
// callback runs (state(), walls(); afterwards they raise, the run having moved on).
struct PyCheck {
  CheckInfo info;
  const Simulation* sim = nullptr;
  const Simulation& live() const {
    if (!sim) throw std::runtime_error("claydem check: state() and walls() are only available inside the callback");
    return *sim;
  }
};

py::list results_list(const std::vector<StageResult>& results) {
  py::list out;
  for (const auto& r : results) {
    py::dict d;
    d["name"] = r.name;
    d["type"] = r.type;
    d["target_kPa"] = r.target;
    d["criterion_met"] = r.criterion_met;
    d["steps"] = r.steps;
    d["sim_time_us"] = r.sim_time;
    d["wall_seconds"] = r.wall_seconds;
    d["sigma_top_kPa"] = r.sigma_top;
    d["void_ratio"] = r.void_ratio;
    out.append(d);
  }
  return out;
}

}  // namespace

PYBIND11_MODULE(claydem, m) {
  m.doc() = "claydem: the case reader, scene builder, snapshot and series readers and the structure analysis";
  m.attr("__version__") = build_summary();
  py::register_exception<CaseError>(m, "CaseError", PyExc_ValueError);
  py::register_exception<SceneError>(m, "SceneError", PyExc_ValueError);
  py::register_exception<CheckpointError>(m, "CheckpointError", PyExc_RuntimeError);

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

  m.def("read_stages", [](const std::string& run_dir) {
    // stages.csv: one row per settle stage and per compression target (comment lines skipped).
    std::ifstream in(run_dir + "/stages.csv");
    if (!in) throw std::runtime_error(run_dir + "/stages.csv: cannot open it (the run has not ended a stage yet?)");
    std::vector<std::string> head;
    py::list out;
    for (std::string line; std::getline(in, line);) {
      if (line.empty() || line[0] == '#') continue;
      std::vector<std::string> cells;
      std::stringstream ss(line);
      for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
      if (head.empty()) {
        head = cells;
        continue;
      }
      py::dict d;
      for (size_t i = 0; i < head.size() && i < cells.size(); ++i) {
        if (head[i] == "stage" || head[i] == "type") d[py::str(head[i])] = cells[i];
        else if (head[i] == "criterion_met") d[py::str(head[i])] = cells[i] == "1";
        else d[py::str(head[i])] = std::stod(cells[i]);
      }
      out.append(d);
    }
    return out;
  }, "stages.csv of a run directory: a list of dicts (stage, type, target_kPa, criterion_met, steps, ...)");
  m.def("restart_points", &restart_points,
        "The restart points of a run directory (stage and target ends, then 'checkpoint'), for scene.from_point");

  py::class_<PyCheck, std::shared_ptr<PyCheck>>(m, "Check", "What one check of a running case saw (the argument of run()'s on_check)")
      .def_property_readonly("stage", [](const PyCheck& c) { return c.info.stage; })
      .def_property_readonly("stage_index", [](const PyCheck& c) { return c.info.stage_index; })
      .def_property_readonly("type", [](const PyCheck& c) { return c.info.type; })
      .def_property_readonly("step", [](const PyCheck& c) { return c.info.step; })
      .def_property_readonly("time_us", [](const PyCheck& c) { return c.info.time; })
      .def_property_readonly("target_index", [](const PyCheck& c) { return c.info.target_index; })
      .def_property_readonly("target_kPa", [](const PyCheck& c) { return c.info.target; })
      .def_property_readonly("kinetic_energy_fJ", [](const PyCheck& c) { return c.info.kinetic_energy; })
      .def_property_readonly("ke_per_platelet_fJ", [](const PyCheck& c) { return c.info.ke_per_platelet; })
      .def_property_readonly("ke_limit_fJ", [](const PyCheck& c) { return c.info.ke_limit; })
      .def_property_readonly("max_speed", [](const PyCheck& c) { return c.info.max_speed; })
      .def_property_readonly("speed_limit", [](const PyCheck& c) { return c.info.speed_limit; })
      .def_property_readonly("unbalanced", [](const PyCheck& c) { return c.info.unbalanced; })
      .def_property_readonly("unbalanced_limit", [](const PyCheck& c) { return c.info.unbalanced_limit; })
      .def_property_readonly("sigma_top_kPa", [](const PyCheck& c) { return c.info.sigma_top; })
      .def_property_readonly("tolerance", [](const PyCheck& c) { return c.info.tolerance; })
      .def_property_readonly("calm_checks", [](const PyCheck& c) { return c.info.calm_checks; })
      .def_property_readonly("calm_needed", [](const PyCheck& c) { return c.info.calm_needed; })
      .def("state", [](const PyCheck& c) {
        PlateletState s;
        const_cast<Simulation&>(c.live()).backend().download(s);
        return state_dict(s);
      }, "The platelets now (numpy arrays id, pos, quat, vel, angmom, force, torque); only inside the callback")
      .def("walls", [](const PyCheck& c) {
        return walls_list(const_cast<Simulation&>(c.live()).backend().walls());
      }, "The walls now (name, type, point, normal, radius, speed); only inside the callback")
      .def("__repr__", [](const PyCheck& c) {
        return "<claydem.Check stage " + c.info.stage + " step " + std::to_string(c.info.step) + ">";
      });

  m.def("run", [](const Case& c, const std::string& out, int threads, const std::string& backend, py::object on_check,
                  const std::string& resume, bool quiet, bool write_outputs) {
    if (c.stages.empty()) throw CaseError(c.file + ": declares no [[stages]]; there is nothing to run");
    RunOptions o;
    o.out_dir = out;
    o.threads = threads;
    o.backend = backend;
    o.resume_dir = resume;
    o.quiet = quiet;
    o.write_outputs = write_outputs;
    if (!on_check.is_none()) {
      if (!PyCallable_Check(on_check.ptr())) throw py::type_error("run(on_check=...): must be callable (or None)");
      o.check_callback = [on_check](const Simulation& sim, const CheckInfo& info) {
        py::gil_scoped_acquire gil;
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();  // Ctrl-C in Python stops the run
        auto check = std::make_shared<PyCheck>();
        check->info = info;
        check->sim = &sim;
        py::object obj = py::cast(check);
        py::object ret;
        try {
          ret = on_check(obj);
        } catch (...) {
          check->sim = nullptr;
          throw;
        }
        check->sim = nullptr;
        // None (no return statement) goes on; anything false stops.
        return ret.is_none() || ret.cast<bool>();
      };
    }
    Simulation sim(c, o);
    sim.open_output();
    {
      py::gil_scoped_release nogil;
      sim.run();
    }
    py::dict d;
    d["finished"] = sim.finished();
    d["stopped"] = sim.stopped();
    d["step"] = sim.step();
    d["time_us"] = sim.time();
    d["out_dir"] = write_outputs ? py::object(py::str(sim.out_dir())) : py::object(py::none());
    d["results"] = results_list(sim.results());
    PlateletState s;
    sim.backend().download(s);
    d["state"] = state_dict(s);
    d["walls"] = walls_list(sim.backend().walls());
    return d;
  }, py::arg("case"), py::arg("out") = "", py::arg("threads") = 0, py::arg("backend") = "cpu",
        py::arg("on_check") = py::none(), py::arg("resume") = "", py::arg("quiet") = true, py::arg("write_outputs") = true,
        "Runs a case (as claydem run): out the run directory (default runs/<case name>), threads (0: all), backend "
        "cpu/cuda/auto, resume a run directory to continue. on_check(check) is called at every check that does not "
        "end its stage with a claydem.Check (step, time_us, stage, the criterion quantities and their limits, "
        "state(), walls()); returning False stops the run with a checkpoint (result 'stopped', resumable). Returns "
        "a dict: finished, stopped, step, time_us, out_dir, results (one dict per stage or target end), the final "
        "state and walls.");
}
