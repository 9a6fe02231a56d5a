// The run driver: builds a case's scene and backend, runs its stages in order, writes its outputs. What a
// stage does is its StageType's (host/stages/stage_type.hpp: settle_stage.cpp, compress_stage.cpp); Simulation
// orchestrates and hands each stage loop itself as its StageContext (the measures, the backend, the run's
// position and the shared steps at checks, stage ends and checkpoints). Only small reductions cross from the
// backend.
//
// The stage loops (StageType::run in host/stages/settle_stage.cpp, compress_stage.cpp; the shared steps in
// host/stages/run_stages.cpp) advance in chunks that end at the stage's events (checks, velocity scalings,
// servo updates). At every check, with [checkpoint] exact_resume, the neighbour lists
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
#include "run_lock.hpp"
#include "scene.hpp"
#include "stages/fidelity.hpp"
#include "stages/guards.hpp"
#include "stages/stage_type.hpp"
#include "stop.hpp"
#include "timestep.hpp"

namespace claydem {

class Simulation;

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
  // run(on_check=...) goes through it. (CheckInfo: host/stages/stage_type.hpp.)
  std::function<bool(const Simulation&, const CheckInfo&)> check_callback;
  // Makes the backend instead of the registry's make_backend (tests: a backend wrapped to watch or change what the
  // stages ask of it); empty: the registry's.
  std::function<std::unique_ptr<Backend>(const BackendOptions&)> make_backend;
};

// Stopping cleanly on SIGINT / SIGTERM: host/stop.hpp.

// Private StageContext: only the stage types see the run's inner steps.
class Simulation : private StageContext {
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

  Backend& backend() override { return *backend_; }
  const Case& config() const override { return case_; }
  const PlateletTemplate& tmpl() const override { return tmpl_; }
  const Scene& scene() const { return scene_; }
  const TimeStepEstimate& time_step() const override { return dt_; }
  Dynamics dynamics(const StageConfig& st) const override;
  double time() const { return progress_.time; }
  long long step() const { return progress_.step; }
  const std::string& out_dir() const override { return out_dir_; }
  const RunProgress& progress() const { return progress_; }
  const LawBarriers& barriers() const override { return barriers_; }
  std::uint64_t case_hash() const { return case_hash_; }

  // Derived measures of the current state.
  double sediment_height(const PlateletState& s) const override;  // top of the highest platelet above the bottom
  double void_ratio(double sample_height) const override;
  double platen_gap() const override;                    // top minus bottom platen (0 without both)
  double platen_area() const override;                   // um^2, cross-section of the container
  double sigma_top(const StepReport& r) const override;  // kPa, mean normal stress on the top platen

  const std::vector<StageResult>& results() const { return progress_.results; }
  // The fidelity report as text (also written to RUN_DIR/fidelity.txt at the end of the run).
  std::string fidelity_report() const;
  std::string loop_clock_line() const;  // the stage loops' steps per wall second (printed after the ledger)

 private:
  // The rest of StageContext (host/stages/stage_type.hpp says what each is).
  const LawTable& law() const override { return law_; }
  int platelet_count() const override { return scene_.state.count(); }
  const Box& box() const override { return scene_.box; }
  int threads() const override { return opt_.threads; }
  bool quiet() const override { return opt_.quiet; }
  RunProgress& run_progress() override { return progress_; }
  double target() const override { return current_target_; }
  void set_target(double kpa) override { current_target_ = kpa; }
  void start_check_clock() override;
  // Shared by the stage types (host/stages/run_stages.cpp): checks, stage starts and ends, checkpoints.
  bool at_check(const StageConfig& st, int index, const StepReport& r, double eta_steps,
                const CheckInfo& criterion) override;
  void begin_stage(const StageConfig& st, int index) override;
  void end_stage(const StageConfig& st, int index, StageResult res, const StepReport& r) override;
  void refresh_lists() override;
  void save_checkpoint(const std::string& why, const std::string& restart_point = "",
                       const std::string& stage_end_name = "") override;
  void heartbeat(const StageConfig& st) override;
  void write_snapshot(const std::string& tag) override;
  // Divergence guards (host/stages/guards.hpp): advance() then the cheap report checks; the state and energy
  // checks at a check; on a trip, the diagnosis (throws DivergenceError, writes no checkpoint).
  StepReport advance_guarded(int n_steps, const StageConfig& st, const Dynamics& dyn) override;
  void guard_at_check(const StageConfig& st, const Dynamics& dyn, const StepReport& r) override;

  void restore_checkpoint();
  void progress_line(const StageConfig& st, const StepReport& r, double eta_steps);
  [[noreturn]] void diverge(const StageConfig& st, const Dynamics& dyn, std::vector<GuardFinding> findings);
  GuardLimits guard_limits(const Dynamics& dyn) const;
  // A write of the run directory failed (full disk, directory gone): throws with what failed, the last
  // checkpoint that is intact and how to continue.
  [[noreturn]] void output_failed(const std::string& what, const std::exception& e) const;

  void record_row(int stage_index, const StepReport& r, bool stage_end = false);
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
  std::unique_ptr<RunDirLock> run_lock_;  // held while this object writes its run directory (before series_: released last)
  std::unique_ptr<SeriesWriter> series_;
  RunProgress progress_;
  std::uint64_t case_hash_ = 0, template_hash_ = 0;
  long long rebuild_offset_ = 0;
  double run_wall0_ = 0;            // steady-clock seconds at run() start
  double last_checkpoint_wall_ = 0; // steady-clock seconds of the last checkpoint
  double last_check_wall_ = 0, check_wall_dt_ = 0;
  double last_progress_wall_ = -1e300;
  // The stage loops' own clock (this process, not checkpointed): their steps and wall time, and of that time the
  // gaps between one advance's end and the next one's start (servo updates, checks, output: all the host's work that
  // the backend's ledger does not see).
  struct LoopClock {
    long long steps = 0, gaps = 0;
    double seconds = 0, gap_seconds = 0, last_advance_end = -1;
  } loop_clock_;
  double current_target_ = 0;       // kPa, the compression target being run (0 while settling)
  bool stopped_ = false;
  std::vector<std::string> warnings_;
  EnergyLedger energy_;
  long long last_checkpoint_step_ = -1;  // step of the last checkpoint on disk (-1: none yet)
  std::string resume_note_;  // a resume with changed later stages or outputs: what changed (case.resolved.toml)
};

std::vector<std::string> series_columns();

}  // namespace claydem
