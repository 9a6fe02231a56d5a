#include "simulation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <fmt/format.h>

#include "case_reader.hpp"
#include "config_io.hpp"

namespace claydem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::unique_ptr<Backend> make_backend(const std::string& which) {
  if (which == "cpu") return make_cpu_backend();
  if (which == "cuda") {
    auto b = make_cuda_backend();
    if (!b) throw std::runtime_error("--backend cuda: this claydem was built without CUDA or no GPU is visible");
    return b;
  }
  if (which == "auto") {
    if (auto b = make_cuda_backend()) return b;
    return make_cpu_backend();
  }
  throw std::runtime_error("--backend must be cpu, cuda or auto, got '" + which + "'");
}

std::vector<std::string> series_columns() {
  return {"step", "time_us", "stage", "kinetic_energy_fJ", "max_speed_um_per_us", "unbalanced_ratio",
          "interacting_pairs", "wall_pairs", "active_platelets", "sediment_height_um", "void_ratio_sediment",
          "void_ratio_platens", "sigma_top_kPa", "sigma_bottom_kPa", "sigma_h_kPa", "K0", "rebuilds"};
}

Simulation::Simulation(Case c, RunOptions o) : case_(std::move(c)), opt_(std::move(o)) {
  tmpl_ = make_template(case_);
  law_ = make_law_table(case_);
  scene_ = build_scene(case_, tmpl_);
  dt_ = estimate_time_step(case_, tmpl_, law_);
  if (!(dt_.dt > 0) || !std::isfinite(dt_.dt))
    throw CaseError(case_.file + ": time.dt: the automatic step is not positive (FF stiffness " +
                    fmt_num(dt_.stiffness) + " nN/um); set time.dt explicitly");
  backend_ = make_backend(opt_.backend);
  BackendSetup setup;
  setup.tmpl = tmpl_;
  setup.law = law_;
  setup.box = scene_.box;
  setup.walls = scene_.walls;
  setup.neighbours = case_.neighbours;
  setup.threads = opt_.threads;
  backend_->initialize(setup, scene_.state);
  out_dir_ = opt_.out_dir.empty() ? "runs/" + case_.name : opt_.out_dir;
}

Dynamics Simulation::dynamics(const StageConfig& st) const {
  Dynamics d;
  d.dt = dt_.dt;
  if (st.gravity) d.gravity = {0, 0, -case_.gravity * case_.speed.gravity_factor};
  d.damping.local = st.local_damping;
  d.damping.viscous = st.viscous_damping;
  return d;
}

void Simulation::open_output() {
  if (!opt_.write_outputs) return;
  if (fs::exists(out_dir_ / fs::path("series.csv")))
    throw std::runtime_error(out_dir_ + ": holds a run already (series.csv); choose another --out or remove it");
  fs::create_directories(out_dir_);
  std::ostringstream head;
  head << "# claydem resolved case: " << case_.file << "\n"
       << "# units: um, pg, us, nN, kPa, fJ\n"
       << "# derived: spheres per platelet " << tmpl_.count() << " (face " << tmpl_.count_kind(kFace) << ", edge "
       << tmpl_.count_kind(kEdge) << "), mass " << tmpl_.mass << " pg (density_scale " << case_.speed.density_scale
       << "), inertia " << tmpl_.inertia.x << " " << tmpl_.inertia.y << " " << tmpl_.inertia.z << " pg um^2\n"
       << "# derived: dt " << dt_.dt << " us (" << (dt_.automatic ? "automatic" : "explicit") << "; FF equilibrium "
       << dt_.s0 << " um, FF stiffness " << dt_.stiffness << " nN/um, critical " << dt_.critical << " us)\n"
       << "# speed options: density_scale " << case_.speed.density_scale << ", gravity_factor "
       << case_.speed.gravity_factor << ", time.factor " << case_.time.factor << "\n"
       << "# scene: " << scene_.summary << "\n\n";
  write_file_atomic(out_dir_ + "/case.resolved.toml", head.str() + case_.resolved_toml + "\n");
  write_template_csv(out_dir_ + "/template.csv", tmpl_);
  if (case_.output.hdf5) write_template_h5(out_dir_ + "/template.h5", tmpl_);
  write_poses_csv(out_dir_ + "/initial_poses.csv", scene_.state, scene_.box.any_periodic() ? &scene_.box : nullptr);
  series_ = std::make_unique<SeriesWriter>(out_dir_ + "/series.csv", case_.output.hdf5 ? out_dir_ + "/series.h5" : "",
                                           series_columns());
}

double Simulation::sediment_height(const PlateletState& s) const {
  double top = 0;
  for (int i = 0; i < s.count(); ++i) {
    const Vec3 n = body_normal(s.quat[i]);
    // Highest point of a disc of radius R and half thickness t/2 with normal n.
    const double ext = tmpl_.bounding_radius * std::sqrt(std::max(0.0, 1 - n.z * n.z)) + 0.5 * tmpl_.thickness * std::fabs(n.z);
    top = std::max(top, s.pos[i].z + ext);
  }
  return top;
}

double Simulation::void_ratio(double h) const {
  const auto& k = case_.scene.container;
  double area = 0;
  if (k.type == "cylinder") area = M_PI * 0.25 * k.diameter * k.diameter;
  if (k.type == "box") area = k.width * k.width;
  const double vs = scene_.state.count() * hexagon_prism_volume(case_.platelet.diameter, case_.platelet.thickness);
  if (area <= 0 || vs <= 0) return 0;
  return area * h / vs - 1.0;
}

double Simulation::platen_gap() const {
  double top = 0, bottom = 0;
  bool ht = false, hb = false;
  for (const auto& w : backend_->walls()) {
    if (w.name == "top") { top = w.point.z; ht = true; }
    if (w.name == "bottom") { bottom = w.point.z; hb = true; }
  }
  return ht && hb ? top - bottom : 0;
}

std::vector<double> Simulation::series_row(int stage_index, const StepReport& r) {
  PlateletState s;
  backend_->download(s);
  const double h = sediment_height(s);
  const auto walls = backend_->walls();
  const auto& k = case_.scene.container;
  double area = k.type == "cylinder" ? M_PI * 0.25 * k.diameter * k.diameter : k.width * k.width;
  double sig_top = 0, sig_bot = 0, sig_h = 0;
  const double gap = platen_gap();
  double side_area = 0, side_force = 0;
  for (size_t w = 0; w < walls.size(); ++w) {
    const double fn = r.wall_normal_mean.empty() ? 0 : r.wall_normal_mean[w];
    if (walls[w].name == "top") sig_top = fn / area;
    else if (walls[w].name == "bottom") sig_bot = fn / area;
    else {
      side_force += fn;
      side_area += walls[w].type == WallType::CylinderInside ? 2 * M_PI * walls[w].radius * gap : k.width * gap;
    }
  }
  if (side_area > 0) sig_h = side_force / side_area;
  const double sv = 0.5 * (sig_top + sig_bot);
  return {static_cast<double>(step_), time_, static_cast<double>(stage_index), r.kinetic_energy, r.max_speed,
          r.unbalanced_ratio(), static_cast<double>(r.interacting_pairs), static_cast<double>(r.wall_pairs),
          static_cast<double>(r.active_platelets), h, void_ratio(h), gap > 0 ? void_ratio(gap) : 0.0, sig_top, sig_bot,
          sig_h, sv > 0 ? sig_h / sv : 0.0, static_cast<double>(r.rebuilds)};
}

void Simulation::record_row(int stage_index, const StepReport& r) {
  if (!series_) return;
  series_->add_row(series_row(stage_index, r));
  last_series_time_ = time_;
}

void Simulation::write_snapshot(const std::string& tag) {
  if (!opt_.write_outputs || !case_.output.hdf5) return;
  Snapshot snap;
  backend_->download(snap.state);
  snap.walls = backend_->walls();
  snap.box = scene_.box;
  snap.step = step_;
  snap.time = time_;
  snap.stage = tag;
  snap.case_name = case_.name;
  write_snapshot_h5(fmt::format("{}/snapshot_{:04d}_{}.h5", out_dir_, snapshot_count_++, tag), snap);
  if (series_) series_->flush_h5();
}

Simulation::StageResult Simulation::run_settle(const StageConfig& st, int index) {
  StageResult res;
  res.name = st.name;
  const Dynamics dyn = dynamics(st);
  const auto wall0 = Clock::now();
  auto last_progress = wall0;
  const double t0 = time_;
  const long long step0 = step_;
  const long long check_steps = std::max<long long>(1, std::llround(st.check_interval / dyn.dt));
  const long long scale_steps = std::max<long long>(1, std::llround(st.scale_interval / dyn.dt));
  const long long max_steps = std::max<long long>(1, std::llround(st.max_time / dyn.dt));
  long long since_scale = 0;
  int calm_checks = 0;
  const int nP = scene_.state.count();
  if (!opt_.quiet)
    std::cout << fmt::format("[{}] settle: dt {:.3e} us, up to {} steps ({} us), check every {} steps; settled when "
                             "KE/platelet < {:.1e} fJ and max speed < {:.1e} um/us for {} checks\n",
                             st.name, dyn.dt, max_steps, st.max_time, check_steps, st.ke_per_platelet, st.max_speed,
                             st.window)
              << std::flush;
  StepReport r = backend_->report();
  record_row(index, r);
  while (step_ - step0 < max_steps) {
    const long long n = std::min<long long>({check_steps, scale_steps - since_scale, max_steps - (step_ - step0)});
    backend_->advance(static_cast<int>(n), dyn);
    step_ += n;
    time_ += n * dyn.dt;
    since_scale += n;
    if (since_scale >= scale_steps) {
      backend_->scale_velocities(st.scale_factor);
      since_scale = 0;
    }
    r = backend_->report();
    if (!std::isfinite(r.kinetic_energy))
      throw std::runtime_error(fmt::format("[{}] step {}: kinetic energy is not finite; the run diverged. "
                                           "Reduce time.factor or set a smaller time.dt", st.name, step_));
    const bool calm = r.kinetic_energy / std::max(nP, 1) < st.ke_per_platelet && r.max_speed < st.max_speed;
    calm_checks = calm ? calm_checks + 1 : 0;
    if (time_ - last_series_time_ >= case_.output.series_interval - 1e-12) record_row(index, r);
    if (case_.output.snapshot_interval > 0 && time_ - last_snapshot_time_ >= case_.output.snapshot_interval) {
      write_snapshot(st.name);
      last_snapshot_time_ = time_;
    }
    const auto now = Clock::now();
    if (!opt_.quiet && std::chrono::duration<double>(now - last_progress).count() >= case_.output.progress_seconds) {
      const double el = std::chrono::duration<double>(now - wall0).count();
      const double rate = (step_ - step0) / std::max(el, 1e-9);
      std::cout << fmt::format("[{}] step {} t {:.4g} us  KE {:.3e} fJ  vmax {:.3e} um/us  unbal {:.3f}  "
                               "h {:.3f} um  e {:.3f}  pairs {}  {:.0f} steps/s  <= {:.0f} s left\n",
                               st.name, step_, time_, r.kinetic_energy, r.max_speed, r.unbalanced_ratio(),
                               series_ ? series_->column("sediment_height_um").back() : 0.0,
                               series_ ? series_->column("void_ratio_sediment").back() : 0.0, r.interacting_pairs,
                               rate, (max_steps - (step_ - step0)) / std::max(rate, 1e-9))
                << std::flush;
      last_progress = now;
    }
    if (calm_checks >= st.window) {
      res.criterion_met = true;
      break;
    }
  }
  if (last_series_time_ != time_) record_row(index, r);
  res.steps = step_ - step0;
  res.sim_time = time_ - t0;
  res.wall_seconds = std::chrono::duration<double>(Clock::now() - wall0).count();
  write_snapshot(st.name);
  return res;
}

void Simulation::run() {
  if (!opt_.quiet) {
    std::cout << fmt::format("claydem: case '{}' ({}), backend {}, {}\n", case_.name, case_.file, backend_->name(),
                             scene_.summary)
              << fmt::format("claydem: template {} spheres ({} face, {} edge), mass {:.4g} pg; dt {:.3e} us ({}; "
                             "FF equilibrium {:.4g} um, stiffness {:.3e} nN/um)\n",
                             tmpl_.count(), tmpl_.count_kind(kFace), tmpl_.count_kind(kEdge), tmpl_.mass, dt_.dt,
                             dt_.automatic ? "automatic" : "explicit", dt_.s0, dt_.stiffness)
              << fmt::format("claydem: speed options: density_scale {}, gravity_factor {}, time.factor {}\n",
                             case_.speed.density_scale, case_.speed.gravity_factor, case_.time.factor)
              << std::flush;
  }
  if (opt_.write_outputs && !series_) open_output();
  for (size_t i = 0; i < case_.stages.size(); ++i) {
    const StageConfig& st = case_.stages[i];
    StageResult r = run_settle(st, static_cast<int>(i));
    results_.push_back(r);
    if (!opt_.quiet)
      std::cout << fmt::format("[{}] {} after {} steps, {:.4g} us simulated, {:.1f} s wall\n", st.name,
                               r.criterion_met ? "settled" : "stopped at max_time (criterion NOT met)", r.steps,
                               r.sim_time, r.wall_seconds)
                << std::flush;
  }
  if (series_) series_->flush_h5();
  if (opt_.write_outputs) {
    std::ostringstream o;
    o << "stage,criterion_met,steps,sim_time_us,wall_seconds\n";
    for (const auto& r : results_)
      o << r.name << "," << (r.criterion_met ? 1 : 0) << "," << r.steps << "," << r.sim_time << "," << r.wall_seconds << "\n";
    write_file_atomic(out_dir_ + "/stages.csv", o.str());
    PlateletState s;
    backend_->download(s);
    write_poses_csv(out_dir_ + "/final_poses.csv", s, scene_.box.any_periodic() ? &scene_.box : nullptr);
  }
}

}  // namespace claydem
