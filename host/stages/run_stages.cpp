// What every stage type shares (the types themselves: host/stages/stage_type.hpp), as Simulation's side of
// StageContext: the work at checks (series rows, snapshots, progress lines, callbacks, stop conditions), stage
// starts and ends, checkpoints and their restoring, and the progress lines.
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
#include "stages/settle_criterion.hpp"
#include "stages/stage_type.hpp"
#include "stages/stage_util.hpp"

namespace claydem {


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
                             progress_.stage < static_cast<int>(case_.stages.size())
                                 ? stage_type(case_.stages[progress_.stage].type).resume_position(progress_)
                                 : std::string())
              << std::flush;
}

namespace {

// What the progress lines compare between two of them: the rate (simulated us per wall hour) and the stage
// type's trend of its criterion quantities.
struct ProgressMemo {
  const void* run = nullptr;
  long long step = -1;
  double sim_time = 0, wall = 0;
  CheckTrend trend;  // at the last check line
};
ProgressMemo& progress_memo(const void* run) {
  static thread_local ProgressMemo m;
  if (m.run != run) {
    m = ProgressMemo{};
    m.run = run;
  }
  return m;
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

// At checks: the stage type's line (its criterion quantities against their thresholds, and an ETA only where
// one can be estimated; never the stage's time cap, which its first line states) with the rate in simulated us
// per wall hour.
void Simulation::progress_line(const StageConfig& st, const StepReport& r, double /*eta_steps*/) {
  if (opt_.quiet) return;
  const double now = wall_now();
  if (now - last_progress_wall_ < case_.output.progress_seconds) return;
  last_progress_wall_ = now;
  ProgressMemo& m = progress_memo(this);
  const double rate = sim_rate(m, progress_.step, progress_.time, now);
  const std::string rate_text = rate > 0 ? fmt::format("{:.4g} us/h", rate) : "- us/h";
  const CheckLine line = stage_type(st.type).check_line(*this, st, r, rate, m.trend);
  std::cout << line.text << " | " << rate_text << " | " << (line.eta.empty() ? "ETA unknown" : line.eta) << "\n"
            << std::flush;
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
bool Simulation::at_check(const StageConfig& st, int index, const StepReport& r, double eta_steps,
                          const CheckInfo& criterion) {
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
    CheckInfo c = criterion;  // the type's limits and target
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
  progress_.servo.new_stage();  // the servo's memory does not carry over from another stage
  energy_.reset();
  backend_->advance(0, dyn);  // sets the dynamics the reports refer to (gravity in the net force)
  const StageType& type = stage_type(st.type);
  type.prepare(*this, st);
  refresh_lists();
  backend_->advance(0, dyn);
  if (!opt_.quiet) {
    const int walls = static_cast<int>(backend_->walls().size()), platelets = scene_.state.count();
    std::cout << type.start_lines(case_, st, dyn, walls, platelets);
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
  const StageType& type = stage_type(st.type);
  PlateletState s;
  backend_->download(s);
  type.complete_result(*this, res, r, s);  // wall time, stress, void ratio
  record_row(index, r, true);
  progress_.results.push_back(res);
  if (!opt_.quiet)
    std::cout << fmt::format("[{}] {} after {} steps, {:.5g} us simulated, {:.1f} s wall; e = {:.3f}, sigma_top = {:.4g} kPa\n",
                             res.name, res.criterion_met ? type.met_wording() : "stopped at max_time (criterion NOT met)",
                             res.steps, res.sim_time, res.wall_seconds, res.void_ratio, res.sigma_top)
              << std::flush;
}

}  // namespace claydem
