#include "simulation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <fmt/format.h>

#include "analysis/analysis_io.hpp"
#include "build_info.hpp"
#include "case_reader.hpp"
#include "config_io.hpp"
#include "stages/presets.hpp"
#include "stages/stage_type.hpp"
#include "stages/stage_util.hpp"

namespace claydem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {
std::atomic<int> g_stop{0};
// First signal: stop at the next check with a checkpoint (checkpoints fall on checks so that a resume is
// exact; on a slow machine the next check can be minutes away, so say so). Second signal: quit at once; the
// last checkpoint on disk is intact (written atomically). Only async-signal-safe calls here.
extern "C" void claydem_stop_handler(int sig) {
  if (g_stop.exchange(sig) != 0) {
    static const char quit[] = "\nclaydem: second stop signal: quitting now without a new checkpoint (the last one "
                               "on disk, if any, is intact)\n";
    (void)!write(2, quit, sizeof(quit) - 1);
    _exit(130);
  }
  static const char note[] = "\nclaydem: stop requested: a checkpoint is written at the next check; send the "
                             "signal again (Ctrl-C) to quit at once\n";
  (void)!write(2, note, sizeof(note) - 1);
}
}  // namespace

void install_stop_handlers() {
  std::signal(SIGINT, claydem_stop_handler);
  std::signal(SIGTERM, claydem_stop_handler);
}
void request_stop(int sig) { g_stop.store(sig); }
void clear_stop_request() { g_stop.store(0); }
int stop_request() { return g_stop.load(); }

std::vector<std::string> series_columns() {
  return {"step", "time_us", "stage", "kinetic_energy_fJ", "max_speed_um_per_us", "unbalanced_ratio",
          "interacting_pairs", "wall_pairs", "active_platelets", "sediment_height_um", "void_ratio_sediment",
          "void_ratio_platens", "sigma_top_kPa", "sigma_bottom_kPa", "sigma_h_kPa", "K0", "rebuilds",
          "target_kPa", "servo_speed_um_per_us", "servo_stiffness_nN_per_um", "inertial_number", "stage_end",
          "top_platen_z_um"};
}

Simulation::Simulation(Case c, RunOptions o) : case_(std::move(c)), opt_(std::move(o)) {
  tmpl_ = make_template(case_);
  law_ = make_law_table(case_);
  scene_ = build_scene(case_, tmpl_);
  dt_ = estimate_time_step(case_, tmpl_, law_);
  if (!(dt_.dt > 0) || !std::isfinite(dt_.dt))
    throw CaseError(case_.file + ": time.dt: the automatic step is not positive (FF stiffness " +
                    fmt_num(dt_.stiffness) + " nN/um); set time.dt explicitly");
  bool has_top = false;
  for (const auto& w : scene_.walls) has_top = has_top || w.name == "top";
  for (size_t i = 0; i < case_.stages.size(); ++i)
    if (stage_type(case_.stages[i].type).needs_top_platen() && !has_top)
      throw CaseError(case_.file + " [[stages]] #" + std::to_string(i + 1) + " (\"" + case_.stages[i].name + "\"): a " +
                      case_.stages[i].type + " stage needs a top platen: a container with scene.container.top_platen = true");
  if (!opt_.backend.empty()) set_backend_name(case_, opt_.backend);
  backend_ = opt_.make_backend ? opt_.make_backend(case_.backend) : make_backend(case_.backend);
  backend_->initialize(backend_setup(case_, tmpl_, law_, scene_, opt_.threads), scene_.state);
  if (!opt_.resume_dir.empty()) {
    if (!opt_.out_dir.empty() && fs::path(opt_.out_dir).lexically_normal() != fs::path(opt_.resume_dir).lexically_normal())
      throw std::runtime_error("--resume " + opt_.resume_dir + " continues the run in that directory; drop --out " + opt_.out_dir);
    out_dir_ = opt_.resume_dir;
  } else {
    out_dir_ = opt_.out_dir.empty() ? "runs/" + case_.name : opt_.out_dir;
  }
  case_hash_ = hash_text(case_.resolved_physics_toml);  // without [backend]: a run may resume on another backend
  template_hash_ = hash_template(tmpl_);
  if (scene_.branch) {
    // A branch continues the source run's clock and servo memory (host/branch.hpp), so that it computes what
    // the source run would have for the same following stages.
    const BranchStart& b = *scene_.branch;
    progress_.step = b.step;
    progress_.time = b.time;
    progress_.servo = b.servo;
    progress_.last_sigma = b.last_sigma;
  }
  bool need_barriers = false;
  for (const auto& st : case_.stages) need_barriers = need_barriers || stage_type(st.type).needs_barriers();
  if (need_barriers && case_.fidelity.barriers) barriers_ = law_barriers(tmpl_, law_);
}

void Simulation::start_check_clock() { last_check_wall_ = wall_now(); }

Dynamics Simulation::dynamics(const StageConfig& st) const {
  Dynamics d;
  d.dt = dt_.dt * st.dt_scale;
  if (st.gravity) d.gravity = {0, 0, -case_.gravity * case_.speed.gravity_factor};
  d.damping.local = st.local_damping;
  d.damping.viscous = st.viscous_damping;
  return d;
}

void Simulation::open_output() {
  if (!opt_.write_outputs) return;
  if (!opt_.resume_dir.empty()) {
    if (fs::is_directory(out_dir_)) run_lock_ = std::make_unique<RunDirLock>(out_dir_);  // else: refused below
    restore_checkpoint();
    return;
  }
  // Locked before the test for an earlier run, so that a directory a live run is writing says so.
  fs::create_directories(out_dir_);
  run_lock_ = std::make_unique<RunDirLock>(out_dir_);
  if (fs::exists(out_dir_ / fs::path("series.csv")))
    throw std::runtime_error(out_dir_ + ": holds a run already (series.csv); resume it with --resume " + out_dir_ +
                             ", or choose another --out");
  write_file_atomic(out_dir_ + "/case.resolved.toml", resolved_case_header() + case_.resolved_toml + "\n");
  write_template_csv(out_dir_ + "/template.csv", tmpl_);
  if (case_.output.hdf5) write_template_h5(out_dir_ + "/template.h5", tmpl_);
  write_poses_csv(out_dir_ + "/initial_poses.csv", scene_.state, scene_.box.any_periodic() ? &scene_.box : nullptr);
  series_ = std::make_unique<SeriesWriter>(out_dir_ + "/series.csv", case_.output.hdf5 ? out_dir_ + "/series.h5" : "",
                                           series_columns(), false,
                                           "# produced by: " + run_provenance(*backend_, opt_.threads));
}

std::string Simulation::resolved_case_header() const {
  std::ostringstream head;
  head << "# claydem resolved case: " << case_.file << "\n"
       << "# produced by: " << run_provenance(*backend_, opt_.threads) << "\n"
       << "# units: um, pg, us, nN, kPa, fJ\n"
       << "# derived: spheres per platelet " << tmpl_.count() << " (face " << tmpl_.count_kind(kFace) << ", edge "
       << tmpl_.count_kind(kEdge) << "), mass " << tmpl_.mass << " pg (density_scale " << case_.speed.density_scale
       << "), inertia " << tmpl_.inertia.x << " " << tmpl_.inertia.y << " " << tmpl_.inertia.z << " pg um^2\n"
       << "# derived: dt " << dt_.dt << " us (" << (dt_.automatic ? "automatic" : "explicit") << "; FF equilibrium "
       << dt_.s0 << " um, FF stiffness " << dt_.stiffness << " nN/um, critical " << dt_.critical << " us)\n"
       << "# speed options: density_scale " << case_.speed.density_scale << ", gravity_factor "
       << case_.speed.gravity_factor << ", time.factor " << case_.time.factor << ", time.contacts " << case_.time.contacts;
  for (const auto& st : case_.stages) {
    head << "; stage " << st.name << ": dt_scale " << st.dt_scale << ", local_damping " << st.local_damping
         << ", viscous_damping " << st.viscous_damping;
    head << stage_type(st.type).header_options(st);
  }
  head << "\n# case hash " << fmt::format("{:016x}", case_hash_) << ", template hash " << fmt::format("{:016x}", template_hash_)
       << "\n# scene: " << scene_.summary << "\n";
  if (!resume_note_.empty()) head << "# " << resume_note_ << "\n";
  head << "\n";
  return head.str();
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

double Simulation::platen_area() const {
  const auto& k = case_.scene.container;
  if (k.type == "cylinder") return M_PI * 0.25 * k.diameter * k.diameter;
  if (k.type == "box") return k.width * k.width;
  return 0;
}

double Simulation::void_ratio(double h) const {
  const double area = platen_area();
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

double Simulation::sigma_top(const StepReport& r) const {
  const auto walls = backend_->walls();
  const double area = platen_area();
  for (size_t w = 0; w < walls.size(); ++w)
    if (walls[w].name == "top" && area > 0 && w < r.wall_normal_mean.size()) return r.wall_normal_mean[w] / area;
  return 0;
}

std::vector<double> Simulation::series_row(int stage_index, const StepReport& r, bool stage_end) {
  PlateletState s;
  backend_->download(s);
  const double h = sediment_height(s);
  const auto walls = backend_->walls();
  const auto& k = case_.scene.container;
  const double area = platen_area();
  double sig_top = 0, sig_bot = 0, sig_h = 0, top_z = 0;
  const double gap = platen_gap();
  double side_area = 0, side_force = 0;
  for (size_t w = 0; w < walls.size(); ++w) {
    const double fn = r.wall_normal_mean.empty() ? 0 : r.wall_normal_mean[w];
    if (walls[w].name == "top") {
      sig_top = fn / area;
      top_z = walls[w].point.z;
    } else if (walls[w].name == "bottom") {
      sig_bot = fn / area;
    } else {
      side_force += fn;
      side_area += walls[w].type == WallType::CylinderInside ? 2 * M_PI * walls[w].radius * gap : k.width * gap;
    }
  }
  if (side_area > 0) sig_h = side_force / side_area;
  const double sv = 0.5 * (sig_top + sig_bot);
  const double rho = case_.platelet.density * case_.speed.density_scale;
  const double inertial = current_target_ > 0 ? inertial_number(progress_.servo.speed, gap, case_.platelet.diameter, rho, current_target_) : 0.0;
  return {static_cast<double>(progress_.step), progress_.time, static_cast<double>(stage_index), r.kinetic_energy, r.max_speed,
          r.unbalanced_ratio(), static_cast<double>(r.interacting_pairs), static_cast<double>(r.wall_pairs),
          static_cast<double>(r.active_platelets), h, void_ratio(h), gap > 0 ? void_ratio(gap) : 0.0, sig_top, sig_bot,
          sig_h, sv > 0 ? sig_h / sv : 0.0, static_cast<double>(r.rebuilds + rebuild_offset_), current_target_,
          progress_.servo.speed, progress_.servo.stiffness, inertial, stage_end ? 1.0 : 0.0, top_z};
}

void Simulation::record_row(int stage_index, const StepReport& r, bool stage_end) {
  if (!series_) return;
  try {
    series_->add_row(series_row(stage_index, r, stage_end));
  } catch (const std::runtime_error& e) {
    output_failed(fmt::format("cannot write the series row of step {}", progress_.step), e);
  }
  progress_.series_rows = static_cast<long long>(series_->rows());
  progress_.last_series_time = progress_.time;
  // Contact counts per class, only when the case asks for analysis, every interval_rows-th series row.
  if (case_.analysis.enabled && (series_->rows() - 1) % case_.analysis.interval_rows == 0) {
    PlateletState s;
    backend_->download(s);
    append_contacts_row(out_dir_ + "/contacts.csv", case_, tmpl_, s, backend_->walls(), scene_.box, progress_.step,
                        progress_.time, stage_index);
  }
}

void Simulation::write_snapshot(const std::string& tag) {
  if (!opt_.write_outputs || !case_.output.hdf5) return;
  Snapshot snap;
  backend_->download(snap.state);
  snap.walls = backend_->walls();
  snap.box = scene_.box;
  snap.step = progress_.step;
  snap.time = progress_.time;
  snap.stage = tag;
  snap.case_name = case_.name;
  try {
    write_snapshot_h5(fmt::format("{}/snapshot_{:04d}_{}.h5", out_dir_, progress_.snapshot_count++, tag), snap,
                      case_.output.xdmf_spheres ? &tmpl_ : nullptr);
    write_run_xdmf(out_dir_);  // the ParaView time series over every snapshot so far
    if (series_) series_->flush_h5();
  } catch (const std::runtime_error& e) {
    output_failed(fmt::format("cannot write the snapshot of step {}", progress_.step), e);
  }
}

std::string Simulation::fidelity_report() const {
  std::ostringstream o;
  o << "claydem fidelity report: case '" << case_.name << "'\n"
    << "produced by: " << run_provenance(*backend_, opt_.threads) << "\n"
    << fmt::format("speed preset: {}\n", case_.speed.preset.empty() ? "none (every option from the case)"
                                                                     : case_.speed.preset + " (keys the case gives win)")
    << fmt::format("speed options: density_scale {}, gravity_factor {}, time.factor {}, time.contacts {}, dt {:.4e} us ({})\n",
                   case_.speed.density_scale, case_.speed.gravity_factor, case_.time.factor, case_.time.contacts, dt_.dt,
                   dt_.automatic ? "automatic" : "explicit");
  for (const auto& st : case_.stages) {
    o << fmt::format("  stage {} ({}): dt_scale {}, local_damping {}, viscous_damping {} 1/us, gravity {}", st.name, st.type,
                     st.dt_scale, st.local_damping, st.viscous_damping, st.gravity ? "on" : "off");
    o << stage_type(st.type).summary(st);
  }
  for (const auto& st : case_.stages)
    o << stage_type(st.type).criterion_report(case_, st, scene_.state.count(), static_cast<int>(scene_.walls.size()),
                                              progress_.results);
  const auto unvalidated = unvalidated_options(case_);
  o << fmt::format("speed options outside the range the speed-accuracy study validated: {}\n",
                   unvalidated.empty() ? std::string("none") : std::to_string(unvalidated.size()));
  for (const auto& w : unvalidated) o << "  WARNING: " << w << "\n";
  // Each type's run-wide lines, once per type the case has, in the registry's order.
  for (const auto& name : stage_type_names()) {
    const bool present = std::any_of(case_.stages.begin(), case_.stages.end(),
                                     [&](const StageConfig& st) { return st.type == name; });
    if (present) o << stage_type(name).run_fidelity(case_, progress_, barriers_);
  }
  for (const auto& w : warnings_) o << "warning: " << w << "\n";
  return o.str();
}

void Simulation::write_stage_table() const {
  if (!opt_.write_outputs) return;
  std::ostringstream o;
  o << "# produced by: " << run_provenance(*backend_, opt_.threads) << "\n";
  o << "# speed preset: " << (case_.speed.preset.empty() ? std::string("none") : case_.speed.preset)
    << "; speed options: density_scale " << case_.speed.density_scale << ", gravity_factor " << case_.speed.gravity_factor
    << ", time.factor " << case_.time.factor << ", dt " << dt_.dt << " us; wall seconds on this machine\n";
  o << "stage,type,target_kPa,criterion_met,steps,sim_time_us,wall_seconds,sigma_top_kPa,void_ratio\n";
  for (const auto& r : progress_.results)
    o << r.name << "," << r.type << "," << r.target << "," << (r.criterion_met ? 1 : 0) << "," << r.steps << "," << r.sim_time
      << "," << r.wall_seconds << "," << r.sigma_top << "," << r.void_ratio << "\n";
  write_file_atomic(out_dir_ + "/stages.csv", o.str());
}

// The rate a user sees: the stage loops' steps over their wall time, every host step included.
std::string Simulation::loop_clock_line() const {
  const LoopClock& l = loop_clock_;
  if (l.steps <= 0 || !(l.seconds > 0)) return {};
  return fmt::format("claydem: the stage loops (this process): {} steps in {:.3f} s = {:.0f} steps/s; between advances "
                     "(servo updates, checks, output) {:.3f} s over {} gaps, {:.4f} ms each\n",
                     l.steps, l.seconds, l.steps / l.seconds, l.gap_seconds, l.gaps,
                     l.gaps > 0 ? 1e3 * l.gap_seconds / l.gaps : 0.0);
}

void Simulation::run() {
  stopped_ = false;
  if (!opt_.quiet) {
    std::cout << fmt::format("claydem: case '{}' ({}), backend {}, {}\n", case_.name, case_.file, backend_->name(),
                             scene_.summary)
              << fmt::format("claydem: template {} spheres ({} face, {} edge), mass {:.4g} pg; dt {:.3e} us ({}; "
                             "FF equilibrium {:.4g} um, stiffness {:.3e} nN/um)\n",
                             tmpl_.count(), tmpl_.count_kind(kFace), tmpl_.count_kind(kEdge), tmpl_.mass, dt_.dt,
                             dt_.automatic ? "automatic" : "explicit", dt_.s0, dt_.stiffness)
              << fmt::format("claydem: speed options: density_scale {}, gravity_factor {}, time.factor {}\n",
                             case_.speed.density_scale, case_.speed.gravity_factor, case_.time.factor);
    if (!barriers_.classes.empty()) std::cout << "claydem: long-range barriers of the law:\n" << barriers_.describe();
    std::cout << std::flush;
  }
  if (opt_.write_outputs && !series_) open_output();
  const double now = std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
  run_wall0_ = last_checkpoint_wall_ = last_check_wall_ = now;
  check_wall_dt_ = 0;
  for (int i = progress_.stage; i < static_cast<int>(case_.stages.size()); i = progress_.stage) {
    const StageConfig& st = case_.stages[i];
    const double loop0 = wall_now();
    const long long step0 = progress_.step;
    loop_clock_.last_advance_end = -1;  // the stage's own preparation is not a gap between advances
    const bool done = stage_type(st.type).run(*this, st, i);
    loop_clock_.seconds += wall_now() - loop0;
    loop_clock_.steps += progress_.step - step0;
    loop_clock_.last_advance_end = -1;
    if (!done) {
      stopped_ = true;
      break;
    }
    if (stop_request() || stopped_) {
      stopped_ = progress_.stage < static_cast<int>(case_.stages.size());
      if (stopped_ && !opt_.quiet)
        std::cout << fmt::format("claydem: stopped (signal {}) after a stage end; resume with --resume {}\n", stop_request(), out_dir_);
      break;
    }
  }
  try {
    if (series_) series_->flush_h5();
    write_stage_table();
    if (opt_.write_outputs) {
      write_file_atomic(out_dir_ + "/fidelity.txt", fidelity_report());
      if (finished()) {
        PlateletState s;
        backend_->download(s);
        write_poses_csv(out_dir_ + "/final_poses.csv", s, scene_.box.any_periodic() ? &scene_.box : nullptr);
      }
    }
  } catch (const std::runtime_error& e) {
    output_failed("cannot write the run's final outputs", e);
  }
  run_lock_.reset();  // finished or stopped: nothing more is written, another Simulation may resume the directory
  if (!opt_.quiet) {
    std::cout << "claydem: stage times (this machine):\n";
    for (const auto& r : progress_.results)
      std::cout << fmt::format("  {:<24} {:>10} steps {:>10.4g} us {:>9.1f} s  {}  e {:.3f}  sigma_top {:.4g} kPa\n", r.name,
                               r.steps, r.sim_time, r.wall_seconds, r.criterion_met ? "criterion met" : "max_time reached",
                               r.void_ratio, r.sigma_top);
    std::cout << fidelity_report() << std::flush;
    const std::string ledger = backend_->time_ledger();
    if (!ledger.empty()) std::cout << "claydem: where the backend's wall time went (this process):\n" << ledger << std::flush;
    std::cout << loop_clock_line() << std::flush;
  }
}

}  // namespace claydem
