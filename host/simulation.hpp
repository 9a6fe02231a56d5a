// The run driver: builds a case's scene and backend, runs its stages, writes its outputs. Stage logic,
// servo control and output live here on the host; only small reductions cross from the backend.
//
// The run loop (host/stages/run_stages.cpp) advances in chunks that end at the stage's events (checks,
// velocity scalings, servo updates). At every check, with [checkpoint] exact_resume, the neighbour lists
// are rebuilt from the current state, so the trajectory does not depend on where a checkpoint fell; a
// checkpoint (host/checkpoint.hpp) is written only at checks, at target and stage ends and on a stop.
#pragma once
#include <atomic>
#include <functional>
#include <memory>
#include <string>

#include "case.hpp"
#include "checkpoint.hpp"
#include "claydem/backend.hpp"
#include "claydem/backend_registry.hpp"
#include "output.hpp"
#include "scene.hpp"
#include "stages/fidelity.hpp"
#include "stages/guards.hpp"
#include "timestep.hpp"

namespace claydem {

class Simulation;

// What a check saw: the stage's criterion quantities against their thresholds (given to
// RunOptions::check_callback at every check that does not end its stage).
struct CheckInfo {
  int stage_index = 0;           // from 0
  std::string stage, type;       // name, "settle" or "compress"
  long long step = 0;
  double time = 0;               // us
  int target_index = -1;         // compress: index of the target in the programme (-1 while settling)
  double target = 0;             // kPa (compress)
  double kinetic_energy = 0;     // fJ, all platelets
  double ke_per_platelet = 0, ke_limit = 0;   // fJ (settle criterion)
  double max_speed = 0, speed_limit = 0;      // um/us (settle criterion)
  double unbalanced = 0, unbalanced_limit = 0;
  double sigma_top = 0;          // kPa: compress, the mean over the servo periods since the last check
  double tolerance = 0;          // compress: relative stress tolerance
  int calm_checks = 0, calm_needed = 0;       // consecutive checks meeting the criterion, and how many it takes
};

struct RunOptions {
  std::string out_dir;          // empty: runs/<case name>
  int threads = 0;              // CPU threads (0: OpenMP default)
  std::string backend;          // overrides the case's backend.name ("cpu", "cuda", "auto"); empty: the case's
  bool quiet = false;           // no progress lines (tests)
  bool write_outputs = true;    // false: run in memory only (tests, benchmarks)
  std::string resume_dir;       // continue the run in this directory from its checkpoint
  double max_hours = 0;         // > 0: stop cleanly (checkpoint) before this much wall-clock time has passed
  // Called at every check (tests use it to raise a signal at a chosen step).
  std::function<void(const Simulation&)> on_check;
  // Called at every check that does not end its stage, after on_check, with what the check saw; returning
  // false stops the run as a signal does (checkpoint written; stopped() true; resumable). The Python module's
  // run(on_check=...) goes through it.
  std::function<bool(const Simulation&, const CheckInfo&)> check_callback;
};

// SIGINT / SIGTERM: the handlers only set a flag; the run loop writes a checkpoint at its next check and
// returns with stopped() true. install_stop_handlers() is called by `claydem run`.
void install_stop_handlers();
void request_stop(int signal_number);  // what the handlers call; tests may call it directly
void clear_stop_request();
int stop_request();                    // 0: none, else the signal number

class Simulation {
 public:
  using StageResult = claydem::StageResult;

  // Validates and builds everything; writes nothing. Throws CaseError / SceneError on bad input.
  Simulation(Case c, RunOptions o);
  // New run: creates the run directory and writes the resolved case, template and the series header.
  // Resume (RunOptions::resume_dir): reads and checks the checkpoint (refusing, with nothing written, one
  // that is damaged or from another case or template) and restores the whole state.
  void open_output();
  // Runs the stages of the case in order (from the checkpoint's position when resuming). Returns when all
  // are done, or early after writing a checkpoint on SIGINT/SIGTERM or the wall-clock limit (stopped()).
  void run();
  bool stopped() const { return stopped_; }
  bool finished() const { return progress_.stage >= static_cast<int>(case_.stages.size()); }

  Backend& backend() { return *backend_; }
  const Case& config() const { return case_; }
  const PlateletTemplate& tmpl() const { return tmpl_; }
  const Scene& scene() const { return scene_; }
  const TimeStepEstimate& time_step() const { return dt_; }
  Dynamics dynamics(const StageConfig& st) const;
  double time() const { return progress_.time; }
  long long step() const { return progress_.step; }
  const std::string& out_dir() const { return out_dir_; }
  const RunProgress& progress() const { return progress_; }
  const LawBarriers& barriers() const { return barriers_; }
  std::uint64_t case_hash() const { return case_hash_; }

  // Derived measures of the current state.
  double sediment_height(const PlateletState& s) const;  // top of the highest platelet above the bottom
  double void_ratio(double sample_height) const;
  double platen_gap() const;                             // top minus bottom platen (0 without both)
  double platen_area() const;                            // um^2, cross-section of the container
  double sigma_top(const StepReport& r) const;           // kPa, mean normal stress on the top platen

  const std::vector<StageResult>& results() const { return progress_.results; }
  // The fidelity report as text (also written to RUN_DIR/fidelity.txt at the end of the run).
  std::string fidelity_report() const;

 private:
  // The stage types (host/stages/stage_types.hpp): settle_stage.cpp, compress_stage.cpp.
  bool run_settle(const StageConfig& st, int index);
  bool run_compress(const StageConfig& st, int index);
  void approach_top_platen(const StageConfig& st);
  // Shared by the stage types (host/stages/run_stages.cpp): checks, stage starts and ends, checkpoints.
  // `sigma_check`: compress, the stress the equilibrium test used (for the check callback).
  bool at_check(const StageConfig& st, int index, const StepReport& r, double eta_seconds, double sigma_check = 0);
  void begin_stage(const StageConfig& st, int index);
  void end_stage(const StageConfig& st, int index, StageResult res, const StepReport& r);
  void refresh_lists();
  // `restart_point`: a stage or target end's result name; the checkpoint is also kept as
  // RUN_DIR/stage_ends/<restart_point>.ckp (and as <stage name>.ckp when `stage_end_name` is given).
  void save_checkpoint(const std::string& why, const std::string& restart_point = "",
                       const std::string& stage_end_name = "");
  void restore_checkpoint();
  void progress_line(const StageConfig& st, const StepReport& r, double eta_seconds);
  void heartbeat(const StageConfig& st);
  void fidelity_warnings_for_settle(double ke);
  // Divergence guards (host/stages/guards.hpp): advance() then the cheap report checks; the state and energy
  // checks at a check; on a trip, the diagnosis (throws DivergenceError, writes no checkpoint).
  StepReport advance_guarded(int n_steps, const StageConfig& st, const Dynamics& dyn);
  void guard_at_check(const StageConfig& st, const Dynamics& dyn, const StepReport& r);
  [[noreturn]] void diverge(const StageConfig& st, const Dynamics& dyn, std::vector<GuardFinding> findings);
  GuardLimits guard_limits(const Dynamics& dyn) const;
  // A write of the run directory failed (full disk, directory gone): throws with what failed, the last
  // checkpoint that is intact and how to continue.
  [[noreturn]] void output_failed(const std::string& what, const std::exception& e) const;

  void record_row(int stage_index, const StepReport& r, bool stage_end = false);
  void write_snapshot(const std::string& tag);
  std::vector<double> series_row(int stage_index, const StepReport& r, bool stage_end);
  void write_stage_table() const;
  std::string resolved_case_header() const;  // the comment lines above case.resolved.toml

  Case case_;
  RunOptions opt_;
  PlateletTemplate tmpl_;
  LawTable law_;
  Scene scene_;
  TimeStepEstimate dt_;
  LawBarriers barriers_;
  std::unique_ptr<Backend> backend_;
  std::string out_dir_;
  std::unique_ptr<SeriesWriter> series_;
  RunProgress progress_;
  std::uint64_t case_hash_ = 0, template_hash_ = 0;
  long long rebuild_offset_ = 0;
  double run_wall0_ = 0;            // steady-clock seconds at run() start
  double last_checkpoint_wall_ = 0; // steady-clock seconds of the last checkpoint
  double last_check_wall_ = 0, check_wall_dt_ = 0;
  double last_progress_wall_ = -1e300;
  double current_target_ = 0;       // kPa, the compression target being run (0 while settling)
  bool stopped_ = false;
  std::vector<std::string> warnings_;
  EnergyLedger energy_;
  long long last_checkpoint_step_ = -1;  // step of the last checkpoint on disk (-1: none yet)
  std::string resume_note_;  // a resume with changed later stages or outputs: what changed (case.resolved.toml)
};

std::vector<std::string> series_columns();

}  // namespace claydem
