// The stage loops of Simulation: settling and servo-controlled compression, with checks, checkpoints,
// progress lines and the stop conditions (signal, wall-clock limit).
//
// Determinism. Every event (check, velocity scaling, servo update, stage limit) falls on a multiple of its
// step count counted from the start of the stage (or target), so the chunks passed to advance() are the
// same however often the run was interrupted. With [checkpoint] exact_resume the neighbour lists are rebuilt
// (download + upload) at every check in every run, and checkpoints are written only at checks and stage
// ends, i.e. right after such a rebuild: a resumed run starts from exactly the backend state the
// uninterrupted run had at that point.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <fmt/format.h>

#include "analysis/analysis.hpp"
#include "config_io.hpp"
#include "simulation.hpp"
#include "stages/servo.hpp"
#include "stages/settle_criterion.hpp"

namespace claydem {

namespace {

double wall_now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

long long steps_for(double interval, double dt) { return std::max<long long>(1, std::llround(interval / dt)); }

int wall_index(const std::vector<Wall>& walls, const std::string& name) {
  for (size_t i = 0; i < walls.size(); ++i)
    if (walls[i].name == name) return static_cast<int>(i);
  return -1;
}

}  // namespace

void Simulation::refresh_lists() {
  PlateletState s;
  backend_->download(s);
  backend_->upload(s);
}

void Simulation::save_checkpoint(const std::string& why, const std::string& restart_point,
                                 const std::string& stage_end_name) {
  if (!opt_.write_outputs) return;
  Checkpoint c;
  c.case_hash = case_hash_;
  c.case_text = case_.resolved_toml;
  c.box = scene_.box;
  c.template_hash = template_hash_;
  c.case_name = case_.name;
  c.threads = opt_.threads;
  c.backend = backend_->name();
  c.progress = progress_;
  c.progress.rebuilds = backend_->report().rebuilds + rebuild_offset_;
  backend_->download(c.state);
  c.walls = backend_->walls();
  try {
    if (series_) series_->flush_h5();
    const std::string bytes = encode_checkpoint(c);
    // The restart points first: checkpoint.bin, the file a resume trusts, is replaced last.
    if (!restart_point.empty() || !stage_end_name.empty()) std::filesystem::create_directories(out_dir_ + "/stage_ends");
    if (!restart_point.empty()) write_file_atomic(stage_end_path(out_dir_, restart_point), bytes);
    if (!stage_end_name.empty() && stage_end_name != restart_point)
      write_file_atomic(stage_end_path(out_dir_, stage_end_name), bytes);
    write_file_atomic(out_dir_ + "/checkpoint.bin", bytes);
  } catch (const std::exception& e) {
    output_failed(fmt::format("cannot write the checkpoint at step {}", progress_.step), e);
  }
  last_checkpoint_wall_ = wall_now();
  last_checkpoint_step_ = progress_.step;
  if (!opt_.quiet && why != "interval" && why != "target end" && why != "stage end")
    std::cout << fmt::format("claydem: checkpoint written ({}) at step {}, t {:.6g} us -> {}/checkpoint.bin\n", why,
                             progress_.step, progress_.time, out_dir_)
              << std::flush;
}

void Simulation::output_failed(const std::string& what, const std::exception& e) const {
  throw std::runtime_error(fmt::format(
      "{}: {}. {}; free space (or fix the directory) and continue with --resume {}", what, e.what(),
      last_checkpoint_step_ >= 0 ? fmt::format("The last checkpoint, of step {}, is intact", last_checkpoint_step_)
                                 : std::string("No checkpoint had been written yet"),
      out_dir_));
}

void Simulation::restore_checkpoint() {
  const std::string path = out_dir_ + "/checkpoint.bin";
  if (!std::filesystem::exists(out_dir_))
    throw CheckpointError("--resume " + out_dir_ + ": no such run directory");
  Checkpoint c = read_checkpoint(path);  // throws on damage, nothing written
  // What the stages run so far depended on must be unchanged; later stages and output-only keys may change.
  const int fixed = started_stages(c.progress);
  const auto conflicts = resume_conflicts(c.case_text, case_.resolved_toml, fixed);
  if (!conflicts.empty()) {
    std::string names;
    for (int i = 0; i < fixed; ++i)
      names += (names.empty() ? "" : ", ") +
               (i < static_cast<int>(case_.stages.size()) ? case_.stages[i].name : "#" + std::to_string(i + 1));
    std::string list;
    for (const auto& k : conflicts) list += "\n  " + k;
    throw CheckpointError(fmt::format(
        "{}: the run has started stage(s) #1..#{} ({}; {}), and this case changes what they ran with:{}\nOnly later "
        "stages, output cadences and warning thresholds may change on a resume; to run another programme from a "
        "state of this run, start a new case from it (scene.source = \"run\", or claydem run CASE --from {}:POINT). "
        "Nothing was changed",
        path, fixed, names,
        c.progress.stage_started ? fmt::format("#{} is running", c.progress.stage + 1) : std::string("all completed"),
        list, out_dir_));
  }
  if (c.template_hash != template_hash_)
    throw CheckpointError(fmt::format("{}: written with another platelet template (hash {:016x}, this {:016x}); nothing "
                                      "was changed", path, c.template_hash, template_hash_));
  if (c.state.count() != scene_.state.count())
    throw CheckpointError(fmt::format("{}: holds {} platelets, this case has {}; nothing was changed", path, c.state.count(),
                                      scene_.state.count()));
  if (c.walls.size() != backend_->walls().size())
    throw CheckpointError(fmt::format("{}: holds {} walls, this case has {}; nothing was changed", path, c.walls.size(),
                                      backend_->walls().size()));
  const std::string csv = out_dir_ + "/series.csv";
  std::vector<std::string> lines;
  {
    std::ifstream in(csv);
    if (!in) throw CheckpointError(csv + ": missing; cannot resume the series of this run");
    for (std::string l; std::getline(in, l);) lines.push_back(l);
  }
  // Comment lines (the provenance) stand above the header row.
  long long comments = 0;
  while (comments < static_cast<long long>(lines.size()) && !lines[comments].empty() && lines[comments][0] == '#') ++comments;
  if (static_cast<long long>(lines.size()) < comments + c.progress.series_rows + 1)
    throw CheckpointError(fmt::format("{}: has {} rows but the checkpoint counted {}; the run directory is inconsistent",
                                      csv, static_cast<long long>(lines.size()) > comments ? static_cast<long long>(lines.size()) - comments - 1 : 0, c.progress.series_rows));
  if (c.threads != opt_.threads)
    warnings_.push_back(fmt::format("resumed with --threads {} (checkpoint written with {}): the continuation is exact "
                                    "physics but not bitwise identical to an uninterrupted run", opt_.threads, c.threads));
  // Accepted: from here on the run directory is ours to continue. Temporaries of atomic writes that a kill
  // interrupted (NAME.tmp.PID) are debris: the files they were to replace are intact.
  for (const auto& e : std::filesystem::directory_iterator(out_dir_))
    if (e.is_regular_file() && e.path().filename().string().find(".tmp.") != std::string::npos)
      std::filesystem::remove(e.path());
  if (c.case_text != case_.resolved_toml) {
    // Accepted with changed later stages or outputs: the resolved case on disk becomes this one, saying so.
    const auto changed = case_changes(c.case_text, case_.resolved_toml);
    std::string keys;
    for (const auto& k : changed) keys += (keys.empty() ? "" : "; ") + k;
    resume_note_ = fmt::format("resumed at step {} with a changed case (stages #{}.. and outputs may change): {}",
                               c.progress.step, fixed + 1, keys.empty() ? std::string("output keys only") : keys);
    write_file_atomic(out_dir_ + "/case.resolved.toml", resolved_case_header() + case_.resolved_toml + "\n");
    if (!opt_.quiet) std::cout << "claydem: " << resume_note_ << "\n";
  }
  backend_->set_walls(c.walls);
  backend_->upload(c.state);
  progress_ = c.progress;
  last_checkpoint_step_ = progress_.step;
  rebuild_offset_ = progress_.rebuilds - backend_->report().rebuilds;
  // Drop series rows written after the checkpoint (they will be written again).
  std::string keep;
  for (long long i = 0; i <= comments + progress_.series_rows; ++i) keep += lines[i] + "\n";
  write_file_atomic(csv, keep);
  series_ = std::make_unique<SeriesWriter>(csv, case_.output.hdf5 ? out_dir_ + "/series.h5" : "", series_columns(), true);
  if (!opt_.quiet)
    std::cout << fmt::format("claydem: resuming {} at step {}, t {:.6g} us, stage {} of {}{}\n", out_dir_, progress_.step,
                             progress_.time, progress_.stage + 1, case_.stages.size(),
                             progress_.stage < static_cast<int>(case_.stages.size()) &&
                                     case_.stages[progress_.stage].type == "compress"
                                 ? fmt::format(", target {}", progress_.target + 1)
                                 : std::string())
              << std::flush;
}

namespace {

// What the progress lines compare between two of them: the rate (simulated us per wall hour) and, for a
// settle stage, the trend of its criterion quantities.
struct ProgressMemo {
  const void* run = nullptr;
  long long step = -1;
  double sim_time = 0, wall = 0;
  double ke = 0, vmax = 0, trend_time = 0;  // at the last check line (settle)
};
ProgressMemo& progress_memo(const void* run) {
  static thread_local ProgressMemo m;
  if (m.run != run) m = ProgressMemo{run};
  return m;
}

std::string fmt_seconds(double s) {
  if (s < 120) return fmt::format("{:.0f} s", s);
  if (s < 7200) return fmt::format("{:.1f} min", s / 60);
  return fmt::format("{:.1f} h", s / 3600);
}

// Simulated us per wall hour since the last line; 0 when there is no earlier line.
double sim_rate(ProgressMemo& m, long long step, double sim_time, double now) {
  const double rate = m.step >= 0 && now > m.wall && step > m.step ? (sim_time - m.sim_time) / (now - m.wall) * 3600 : 0;
  m.step = step;
  m.sim_time = sim_time;
  m.wall = now;
  return rate;
}

}  // namespace

// At checks: the stage criterion's quantities against their thresholds, the rate in simulated us per wall
// hour, and an ETA only where one can be estimated: settling, from the exponential trend of both criterion
// quantities since the last line (while both fall) plus the calm checks still needed; loading, from the wall
// time of this stage's completed targets. Never the stage's time cap (that is stated in the stage's first line).
void Simulation::progress_line(const StageConfig& st, const StepReport& r, double /*eta_steps*/) {
  if (opt_.quiet) return;
  const double now = wall_now();
  if (now - last_progress_wall_ < case_.output.progress_seconds) return;
  last_progress_wall_ = now;
  ProgressMemo& m = progress_memo(this);
  const double rate = sim_rate(m, progress_.step, progress_.time, now);
  const std::string rate_text = rate > 0 ? fmt::format("{:.4g} us/h", rate) : "- us/h";
  std::string eta = "ETA unknown";
  std::string line;
  if (st.type == "settle") {
    PlateletState state;
    backend_->download(state);
    const int nP = std::max(scene_.state.count(), 1);
    const double ke = r.kinetic_energy / nP, vmax = r.max_speed;
    const long long check_steps = std::max<long long>(1, std::llround(st.check_interval / (dt_.dt * st.dt_scale)));
    const double check_sim = check_steps * dt_.dt * st.dt_scale;
    const int checks_left = std::max(0, st.window - progress_.calm_checks);
    // Time (simulated us) for a quantity decaying exponentially from `prev` to `cur` over dt to reach `limit`.
    auto reach = [](double prev, double cur, double limit, double dt) {
      if (cur < limit) return 0.0;
      if (!(prev > cur) || !(cur > 0) || !(limit > 0) || !(dt > 0)) return -1.0;
      return std::log(cur / limit) / (std::log(prev / cur) / dt);
    };
    const double dt_trend = progress_.time - m.trend_time;
    const double t_ke = m.trend_time > 0 || m.ke > 0 ? reach(m.ke, ke, st.ke_per_platelet, dt_trend) : -1;
    const double t_v = m.trend_time > 0 || m.vmax > 0 ? reach(m.vmax, vmax, st.max_speed, dt_trend) : -1;
    if (t_ke >= 0 && t_v >= 0 && rate > 0) {
      const double sim_left = std::max(t_ke, t_v) + checks_left * check_sim;
      eta = fmt::format("ETA ~{} (trend)", fmt_seconds(sim_left / rate * 3600));
    }
    m.ke = ke;
    m.vmax = vmax;
    m.trend_time = progress_.time;
    line = fmt::format("[{}] step {} t {:.5g} us | KE/platelet {:.3e} fJ (< {:.1e}) | vmax {:.3e} um/us (< {:.1e}) | "
                       "calm {}/{} | unbal {:.3f} | e {:.3f}",
                       st.name, progress_.step, progress_.time, ke, st.ke_per_platelet, vmax, st.max_speed,
                       progress_.calm_checks, st.window, r.unbalanced_ratio(), void_ratio(sediment_height(state)));
  } else {
    const double target = current_target_, sigma = sigma_top(r);
    const double gap = platen_gap();
    long long n_done = 0;
    double wall_done = 0;
    for (const auto& res : progress_.results)
      if (res.type == "compress" && res.name.rfind(st.name + "@", 0) == 0) { ++n_done; wall_done += res.wall_seconds; }
    if (n_done > 0) {
      const double left = wall_done / n_done * (st.programme.size() - progress_.target) - progress_.target_wall;
      eta = fmt::format("ETA ~{} ({} targets done)", fmt_seconds(std::max(0.0, left)), n_done);
    }
    line = fmt::format("[{}] step {} t {:.5g} us | target {}/{} | sigma {:.4g} kPa (target {:.4g} +- {:.3g}) | "
                       "unbal {:.3f} (< {:.3g}) | in band {}/{} | v {:+.3e} um/us | e {:.3f}",
                       st.name, progress_.step, progress_.time, progress_.target + 1, st.programme.size(), sigma, target,
                       st.tolerance * target, r.unbalanced_ratio(), st.unbalanced, progress_.calm_checks, st.consecutive,
                       progress_.servo_speed, gap > 0 ? void_ratio(gap) : 0.0);
  }
  std::cout << line << " | " << rate_text << " | " << eta << "\n" << std::flush;
}

// Between chunks (servo updates, velocity scalings, heartbeat chunk ends): one short line every
// output.progress_seconds of wall time, so a run whose checks are minutes apart still shows it is moving.
void Simulation::heartbeat(const StageConfig& st) {
  if (opt_.quiet) return;
  const double now = wall_now();
  // Only while the checks (which print their own lines) are further apart than that.
  if (now - last_progress_wall_ < case_.output.progress_seconds || now - last_check_wall_ < case_.output.progress_seconds)
    return;
  last_progress_wall_ = now;
  const double rate = sim_rate(progress_memo(this), progress_.step, progress_.time, now);
  std::cout << fmt::format("[{}] step {} t {:.6g} us | {} | between checks (every {} us)\n", st.name, progress_.step,
                           progress_.time, rate > 0 ? fmt::format("{:.4g} us/h", rate) : "- us/h", st.check_interval)
            << std::flush;
}

// Everything done at a check that is not the stage's own criterion. Returns false when the run must stop.
bool Simulation::at_check(const StageConfig& st, int index, const StepReport& r, double eta_steps, double sigma_check) {
  const double now = wall_now();
  progress_.stage_wall += now - last_check_wall_;
  progress_.target_wall += now - last_check_wall_;
  check_wall_dt_ = now - last_check_wall_;
  last_check_wall_ = now;
  if (progress_.time - progress_.last_series_time >= case_.output.series_interval - 1e-12) record_row(index, r);
  if (case_.output.snapshot_interval > 0 && progress_.time - progress_.last_snapshot_time >= case_.output.snapshot_interval) {
    write_snapshot(st.name);
    progress_.last_snapshot_time = progress_.time;
  }
  progress_line(st, r, eta_steps);
  if (opt_.on_check) opt_.on_check(*this);
  bool go_on = true;
  if (opt_.check_callback) {
    CheckInfo c;
    c.stage_index = index;
    c.stage = st.name;
    c.type = st.type;
    c.step = progress_.step;
    c.time = progress_.time;
    c.kinetic_energy = r.kinetic_energy;
    c.ke_per_platelet = r.kinetic_energy / std::max(scene_.state.count(), 1);
    c.max_speed = r.max_speed;
    c.unbalanced = r.unbalanced_ratio();
    c.unbalanced_limit = st.unbalanced;
    c.calm_checks = progress_.calm_checks;
    if (st.type == "settle") {
      c.ke_limit = st.ke_per_platelet;
      c.speed_limit = st.max_speed;
      c.calm_needed = st.window;
    } else {
      c.target_index = progress_.target;
      c.target = current_target_;
      c.sigma_top = sigma_check;
      c.tolerance = st.tolerance;
      c.calm_needed = st.consecutive;
    }
    go_on = opt_.check_callback(*this, c);
  }
  if (case_.checkpoint.exact_resume) refresh_lists();
  if (!go_on) {
    if (!case_.checkpoint.exact_resume) refresh_lists();
    save_checkpoint("stopped by the check callback");
    if (!opt_.quiet)
      std::cout << fmt::format("claydem: stopped by the check callback at step {}; continue with --resume {}\n",
                               progress_.step, out_dir_);
    return false;
  }
  if (const int sig = stop_request()) {
    if (!case_.checkpoint.exact_resume) refresh_lists();
    save_checkpoint(fmt::format("signal {}", sig));
    if (!opt_.quiet)
      std::cout << fmt::format("claydem: stopped on signal {}; continue with: claydem run CASE --resume {}\n", sig, out_dir_);
    return false;
  }
  if (opt_.max_hours > 0) {
    // Stop when the next check (and a checkpoint) might not fit before the deadline.
    const double left = opt_.max_hours * 3600 - (now - run_wall0_);
    if (left < 2 * check_wall_dt_ + 5.0) {
      save_checkpoint("wall-clock limit");
      if (!opt_.quiet)
        std::cout << fmt::format("claydem: stopping before the --max-hours {} limit; continue with --resume {}\n",
                                 opt_.max_hours, out_dir_);
      return false;
    }
  }
  if (case_.checkpoint.interval_seconds > 0 && now - last_checkpoint_wall_ >= case_.checkpoint.interval_seconds)
    save_checkpoint("interval");
  return true;
}

void Simulation::begin_stage(const StageConfig& st, int index) {
  const Dynamics dyn = dynamics(st);
  progress_.stage_step0 = progress_.step;
  progress_.stage_time0 = progress_.time;
  progress_.stage_wall = 0;
  progress_.calm_checks = 0;
  progress_.target = 0;
  progress_.target_step0 = -1;
  progress_.servo_ks = -1;
  progress_.servo_z_prev = 0;
  energy_.reset();
  backend_->advance(0, dyn);  // sets the dynamics the reports refer to (gravity in the net force)
  if (st.type == "compress" && st.approach_gap > 0) {
    auto walls = backend_->walls();
    const int top = wall_index(walls, "top");
    PlateletState s;
    backend_->download(s);
    const double h = sediment_height(s) + st.approach_gap;
    if (top >= 0 && walls[top].point.z > h) {
      if (!opt_.quiet)
        std::cout << fmt::format("[{}] top platen lowered from z = {:.4f} um to the sediment top + {} um: z = {:.4f} um\n",
                                 st.name, walls[top].point.z, st.approach_gap, h);
      walls[top].point.z = h;
      walls[top].speed = 0;
      backend_->set_walls(walls);
    }
  }
  refresh_lists();
  backend_->advance(0, dyn);
  if (!opt_.quiet) {
    if (st.type == "settle") {
      std::cout << fmt::format("[{}] settle: dt {:.3e} us, up to {} us; velocities x{} every {} us; settled when KE/platelet "
                               "< {:.1e} fJ, max speed < {:.1e} um/us, unbalanced < {}{} for {} checks of {} us, after "
                               "at least {:.4g} us ({})\n",
                               st.name, dyn.dt, st.max_time, st.scale_factor, st.scale_interval, st.ke_per_platelet,
                               st.max_speed, st.unbalanced,
                               support_required(case_, st, static_cast<int>(backend_->walls().size()))
                                   ? " and every platelet supported (contact chain to a wall)"
                                   : "",
                               st.window, st.check_interval, settle_min_time(case_, st, scene_.state.count()),
                               st.min_time >= 0 ? "min_time" : "fall time over the mean platelet spacing");
      if (st.max_time < settle_min_time(case_, st, scene_.state.count()))
        std::cout << fmt::format("[{}] WARNING: max_time {} us is below the minimum time: this stage cannot settle (the "
                                 "fidelity report names it)\n", st.name, st.max_time);
    } else {
      std::cout << fmt::format("[{}] compress: dt {:.3e} us, {} targets {:.4g} .. {:.4g} kPa, local damping {}; equilibrium "
                               "when |sigma - target| <= {} target and unbalanced < {} for {} checks of {} us; up to {} us "
                               "per target\n",
                               st.name, dyn.dt, st.programme.size(), st.programme.front(), st.programme.back(),
                               st.local_damping, st.tolerance, st.unbalanced, st.consecutive, st.check_interval, st.max_time);
    }
    std::cout << std::flush;
  }
  record_row(index, backend_->report());
  progress_.stage_started = true;
}

void Simulation::end_stage(const StageConfig& st, int index, StageResult res, const StepReport& r) {
  const double now = wall_now();
  progress_.stage_wall += now - last_check_wall_;
  progress_.target_wall += now - last_check_wall_;
  last_check_wall_ = now;
  res.name = res.name.empty() ? st.name : res.name;
  res.type = st.type;
  res.wall_seconds = st.type == "settle" ? progress_.stage_wall : progress_.target_wall;
  if (st.type == "settle") res.sigma_top = sigma_top(r);  // compress: the caller's check-interval mean
  const double gap = platen_gap();
  PlateletState s;
  backend_->download(s);
  res.void_ratio = st.type == "settle" ? void_ratio(sediment_height(s)) : (gap > 0 ? void_ratio(gap) : 0.0);
  record_row(index, r, true);
  progress_.results.push_back(res);
  if (!opt_.quiet)
    std::cout << fmt::format("[{}] {} after {} steps, {:.5g} us simulated, {:.1f} s wall; e = {:.3f}, sigma_top = {:.4g} kPa\n",
                             res.name, res.criterion_met ? (st.type == "settle" ? "settled" : "in equilibrium")
                                                         : "stopped at max_time (criterion NOT met)",
                             res.steps, res.sim_time, res.wall_seconds, res.void_ratio, res.sigma_top)
              << std::flush;
}

bool Simulation::run_settle(const StageConfig& st, int index) {
  const Dynamics dyn = dynamics(st);
  current_target_ = 0;
  if (!progress_.stage_started) begin_stage(st, index);
  const long long check_steps = steps_for(st.check_interval, dyn.dt);
  const long long scale_steps = steps_for(st.scale_interval, dyn.dt);
  const long long max_steps = steps_for(st.max_time, dyn.dt);
  // Chunks also end every output.heartbeat_steps (fixed, so a resumed run takes the same chunks) for the heartbeat.
  const long long heartbeat_steps = case_.output.heartbeat_steps > 0 ? case_.output.heartbeat_steps : max_steps;
  const int nP = scene_.state.count();
  const double min_time = settle_min_time(case_, st, nP);
  const bool need_support = support_required(case_, st, static_cast<int>(backend_->walls().size()));
  last_check_wall_ = wall_now();
  StepReport r = backend_->report();
  bool met = false;
  for (;;) {
    const long long done = progress_.step - progress_.stage_step0;
    if (done >= max_steps) break;
    const long long next = std::min({(done / check_steps + 1) * check_steps, (done / scale_steps + 1) * scale_steps, max_steps,
                                     (done / heartbeat_steps + 1) * heartbeat_steps});
    r = advance_guarded(static_cast<int>(next - done), st, dyn);
    progress_.step = progress_.stage_step0 + next;
    progress_.time = progress_.stage_time0 + next * dyn.dt;
    if (next % scale_steps == 0) backend_->scale_velocities(st.scale_factor);
    if (next % check_steps != 0 && next != max_steps) {
      heartbeat(st);
      continue;
    }
    r = backend_->report();  // after the velocity scaling
    guard_at_check(st, dyn, r);
    // Largest platelet kinetic energy (translation + rotation), for the fidelity report.
    PlateletState s;
    backend_->download(s);
    {
      double kmax = 0;
      for (int p = 0; p < nP; ++p) kmax = std::max(kmax, kinetic_energy(s.vel[p], s.angmom[p], tmpl_.mass, tmpl_.inertia));
      if (kmax > progress_.max_settle_ke) {
        const double eb = barriers_.smallest_energy();
        const double lim = case_.fidelity.impact_barrier_ratio * eb;
        if (barriers_.smallest >= 0 && kmax > lim && progress_.max_settle_ke <= lim && !opt_.quiet)
          std::cout << fmt::format("[{}] FIDELITY WARNING: a platelet carries {:.3e} fJ > {} x the smallest barrier ({} {:.3e} "
                                   "fJ): impacts may cross barriers (gravity_factor {}, density_scale {})\n",
                                   st.name, kmax, case_.fidelity.impact_barrier_ratio,
                                   barriers_.classes[barriers_.smallest].cls, eb, case_.speed.gravity_factor,
                                   case_.speed.density_scale)
                    << std::flush;
        progress_.max_settle_ke = kmax;
      }
    }
    // Settled = slow, in mechanical equilibrium, supported, and after the fall (stages/settle_criterion.hpp).
    bool calm = r.kinetic_energy / std::max(nP, 1) < st.ke_per_platelet && r.max_speed < st.max_speed &&
                r.unbalanced_ratio() < st.unbalanced && progress_.time - progress_.stage_time0 >= min_time * (1 - 1e-12);
    if (calm && need_support) {
      AnalysisOptions ao;
      ao.cutoff = law_.shape.cutoff;
      ao.threads = opt_.threads;
      calm = unsupported_platelets(analyze(tmpl_, ao, s, backend_->walls(), scene_.box)) == 0;
    }
    progress_.calm_checks = calm ? progress_.calm_checks + 1 : 0;
    if (progress_.calm_checks >= st.window) {
      met = true;
      break;
    }
    if (next == max_steps) break;
    if (!at_check(st, index, r, static_cast<double>(max_steps - next))) return false;
  }
  StageResult res;
  res.criterion_met = met;
  res.steps = progress_.step - progress_.stage_step0;
  res.sim_time = progress_.time - progress_.stage_time0;
  end_stage(st, index, res, r);
  write_snapshot(st.name);
  progress_.stage = index + 1;
  progress_.stage_started = false;
  refresh_lists();
  save_checkpoint("stage end", st.name);
  return true;
}

bool Simulation::run_compress(const StageConfig& st, int index) {
  const Dynamics dyn = dynamics(st);
  ServoSettings ss;
  ss.alpha = st.servo_alpha;
  ss.speed_fraction = st.servo_speed_fraction;
  ss.inertial_cap = st.servo_inertial_cap;
  ss.interval = st.servo_interval;
  ss.band = st.servo_band;
  double s0 = 0, k_ff = 0;
  ff_equilibrium(tmpl_, law_, s0, k_ff);
  const ServoLimits lim = servo_limits(ss, s0, k_ff, tmpl_.mass);
  if (!progress_.stage_started && !opt_.quiet)
    std::cout << fmt::format("[{}] servo: s0 {:.5f} um, k_FF {:.4g} nN/um, T_c {:.4g} us -> speed limit {:.4g} um/us; gain "
                             "alpha A / (k_w {} steps dt)\n", st.name, s0, k_ff, lim.contact_period, lim.v_max_contact,
                             ss.interval);
  if (!progress_.stage_started) begin_stage(st, index);
  const long long check_steps = steps_for(st.check_interval, dyn.dt);
  const long long servo_steps = ss.interval;
  const long long max_steps = steps_for(st.max_time, dyn.dt);
  const double area = platen_area();
  const double rho = case_.platelet.density * case_.speed.density_scale;
  const double period = servo_steps * dyn.dt;
  const int top = wall_index(backend_->walls(), "top");
  last_check_wall_ = wall_now();
  StepReport r = backend_->report();
  for (; progress_.target < static_cast<int>(st.programme.size());) {
    const double target = st.programme[progress_.target];
    current_target_ = target;
    if (progress_.target_step0 < 0) {
      progress_.target_step0 = progress_.step;
      progress_.target_time0 = progress_.time;
      progress_.target_wall = 0;
      progress_.calm_checks = 0;
    }
    bool met = false;
    double sig_acc = 0, last_check_sigma = progress_.last_sigma;
    int sig_n = 0;
    for (;;) {
      const long long done = progress_.step - progress_.target_step0;
      if (done >= max_steps) break;
      const long long next = std::min({(done / check_steps + 1) * check_steps, (done / servo_steps + 1) * servo_steps, max_steps});
      r = advance_guarded(static_cast<int>(next - done), st, dyn);
      progress_.step = progress_.target_step0 + next;
      progress_.time = progress_.target_time0 + next * dyn.dt;
      const bool check = next % check_steps == 0 || next == max_steps;
      if (next % servo_steps != 0 && !check) continue;
      if (check) guard_at_check(st, dyn, r);
      // Servo update.
      const double sigma = sigma_top(r);
      progress_.last_sigma = sigma;
      sig_acc += sigma;
      ++sig_n;
      {
        PlateletState s;
        backend_->download(s);
        auto walls = backend_->walls();
        progress_.servo_stiffness = wall_tangent_stiffness(tmpl_, law_, s, walls[top]);
        progress_.servo_vmax = servo_speed_limit(ss, lim, target, platen_gap(), rho, case_.platelet.diameter);
        if (check) {
          // The sample's own stiffness, measured from the last check: k_s = A dsigma / dz (dz into the sample).
          const double z = walls[top].point.z;
          if (progress_.servo_ks > -0.5 || progress_.servo_z_prev != 0) {
            const double dz = progress_.servo_z_prev - z;
            if (std::fabs(dz) > 1e-7) {
              const double km = std::max(0.0, (sigma - progress_.servo_sigma_prev) / dz) * area;
              progress_.servo_ks = progress_.servo_ks < 0 ? km : 0.5 * (progress_.servo_ks + km);
            }
          }
          progress_.servo_z_prev = z;
          progress_.servo_sigma_prev = sigma;
        }
        // The measured sample stiffness is trusted only while the platen bears a good part of the target;
        // approaching (through the attractive well, or with no load) the contact stiffness rules.
        const double k_eff = servo_effective_stiffness(progress_.servo_stiffness,
                                                       sigma > 0.25 * target ? progress_.servo_ks : -1.0);
        progress_.servo_speed = servo_speed(ss, progress_.servo_vmax, target, sigma, area, k_eff, period);
        walls[top].speed = progress_.servo_speed;
        backend_->set_walls(walls);
      }
      if (!check) {
        heartbeat(st);
        continue;
      }
      // The equilibrium test uses the platen stress averaged over the servo periods since the last check,
      // which filters the ringing of a dynamic sample (reset at every check, so checkpoints need not hold it).
      const double sigma_check = sig_n > 0 ? sig_acc / sig_n : sigma;
      sig_acc = 0;
      sig_n = 0;
      last_check_sigma = sigma_check;
      const double I = inertial_number(progress_.servo_speed, platen_gap(), case_.platelet.diameter, rho, target);
      if (I > progress_.max_inertial) {
        if (I > case_.fidelity.inertial_number && progress_.max_inertial <= case_.fidelity.inertial_number && !opt_.quiet)
          std::cout << fmt::format("[{}] FIDELITY WARNING: inertial number {:.3e} > {} at target {:.4g} kPa: loading is not "
                                   "quasi-static (servo.speed_fraction {}, density_scale {})\n",
                                   st.name, I, case_.fidelity.inertial_number, target, st.servo_speed_fraction,
                                   case_.speed.density_scale)
                    << std::flush;
        progress_.max_inertial = I;
        progress_.max_inertial_sigma = target;
      }
      const bool eq = std::fabs(sigma_check - target) <= st.tolerance * target && r.unbalanced_ratio() < st.unbalanced;
      progress_.calm_checks = eq ? progress_.calm_checks + 1 : 0;
      if (progress_.calm_checks >= st.consecutive) {
        met = true;
        break;
      }
      if (next == max_steps) break;
      // ETA (steps): the mean of the completed targets of this stage for each target left, else the limit.
      double eta = static_cast<double>(max_steps - next);
      long long n_done = 0, s_done = 0;
      for (const auto& res : progress_.results)
        if (res.type == "compress" && res.name.rfind(st.name + "@", 0) == 0) { ++n_done; s_done += res.steps; }
      if (n_done > 0)
        eta = std::max(0.0, static_cast<double>(s_done) / n_done * (st.programme.size() - progress_.target) - next);
      if (!at_check(st, index, r, eta, sigma_check)) return false;
    }
    // Target end: the platen stops; the next target starts from rest.
    auto walls = backend_->walls();
    walls[top].speed = 0;
    backend_->set_walls(walls);
    StageResult res;
    res.name = fmt::format("{}@{}kPa", st.name, target);
    res.target = target;
    res.criterion_met = met;
    res.steps = progress_.step - progress_.target_step0;
    res.sim_time = progress_.time - progress_.target_time0;
    res.sigma_top = last_check_sigma;  // the mean over the last check interval
    end_stage(st, index, res, r);
    write_snapshot(fmt::format("{}_{}kPa", st.name, target));
    progress_.target += 1;
    progress_.target_step0 = -1;
    progress_.servo_speed = 0;
    if (progress_.target >= static_cast<int>(st.programme.size())) {
      progress_.stage = index + 1;
      progress_.stage_started = false;
    }
    refresh_lists();
    backend_->advance(0, dyn);
    save_checkpoint(progress_.stage > index ? "stage end" : "target end", res.name,
                    progress_.stage > index ? st.name : std::string());
    if (stop_request()) {
      if (!opt_.quiet)
        std::cout << fmt::format("claydem: stopped on signal {}; continue with: claydem run CASE --resume {}\n", stop_request(),
                                 out_dir_);
      return false;
    }
  }
  current_target_ = 0;
  return true;
}

}  // namespace claydem
