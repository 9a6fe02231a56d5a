// Stage types: what varies from one kind of [[stages]] table to another (settle, compress, ...), behind one
// interface, so that the run driver (host/simulation.cpp) and the shared stage work (run_stages.cpp,
// run_guards.cpp, stage_config.cpp, presets.cpp) never switch on the type's name.
//
// Each type lives in its own file with its reading, running and description (host/stages/settle_stage.cpp,
// compress_stage.cpp); the registry (stage_type.cpp) lists the built-in ones. A stage loop reaches the run
// only through StageContext, a small interface that Simulation implements: the measures, the backend, the
// run's position (RunProgress, which checkpoints hold) and the shared steps (checks, stage ends, checkpoints).
#pragma once
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "case.hpp"
#include "case_reader.hpp"
#include "checkpoint.hpp"
#include "claydem/backend.hpp"
#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"
#include "stages/fidelity.hpp"
#include "timestep.hpp"

namespace claydem {

// What a check saw: the stage's criterion quantities against their thresholds (given to
// RunOptions::check_callback at every check that does not end its stage).
struct CheckInfo {
  int stage_index = 0;           // from 0
  std::string stage, type;       // name, type ("settle", "compress", ...)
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

// A stage type's progress line at a check: its text and, where it can estimate one, its ETA ("" = unknown).
struct CheckLine {
  std::string text, eta;
};

// What a type's check line remembers of the previous one (kept with the run's progress lines, not in
// checkpoints): two criterion quantities and the simulated time they were seen at (settle: KE, vmax).
struct CheckTrend {
  double first = 0, second = 0, time = 0;
};

// The run as a stage sees it. Simulation implements it; a stage type holds no state of its own, so that
// everything a resume needs stays in RunProgress.
class StageContext {
 public:
  virtual ~StageContext() = default;

  // The run's inputs.
  virtual const Case& config() const = 0;
  virtual const PlateletTemplate& tmpl() const = 0;
  virtual const LawTable& law() const = 0;
  virtual const LawBarriers& barriers() const = 0;
  virtual const TimeStepEstimate& time_step() const = 0;  // the case's step (a stage's: dynamics(st).dt)
  virtual Dynamics dynamics(const StageConfig& st) const = 0;
  virtual int platelet_count() const = 0;
  virtual const Box& box() const = 0;
  virtual int threads() const = 0;
  virtual bool quiet() const = 0;  // no progress lines
  virtual const std::string& out_dir() const = 0;

  // Measures of the current state (host/simulation.hpp).
  virtual double sediment_height(const PlateletState& s) const = 0;
  virtual double void_ratio(double sample_height) const = 0;
  virtual double platen_gap() const = 0;
  virtual double platen_area() const = 0;
  virtual double sigma_top(const StepReport& r) const = 0;

  // What a stage moves on: the backend, the run's position (checkpointed), the load target being run (kPa, 0:
  // none; it goes into the series' target and inertial-number columns).
  virtual Backend& backend() = 0;
  virtual RunProgress& run_progress() = 0;
  virtual double target() const = 0;
  virtual void set_target(double kpa) = 0;

  // The shared steps of every stage loop (host/stages/run_stages.cpp, run_guards.cpp).
  // Start-of-stage work: the type's prepare(), the first series row, its start lines.
  virtual void begin_stage(const StageConfig& st, int index) = 0;
  // The wall clock the checks measure their interval from starts now (a loop calls it before its first chunk).
  virtual void start_check_clock() = 0;
  // advance() with the divergence guards (throws DivergenceError on a trip); the state and energy guards.
  virtual StepReport advance_guarded(int n_steps, const StageConfig& st, const Dynamics& dyn) = 0;
  virtual void guard_at_check(const StageConfig& st, const Dynamics& dyn, const StepReport& r) = 0;
  // At a check that does not end the stage: series row, snapshot, progress line, callbacks, stop and
  // checkpoint conditions. `criterion` holds the type's fields of CheckInfo (limits, target); the common ones
  // are filled in. Returns false when the run must stop (a checkpoint has been written).
  virtual bool at_check(const StageConfig& st, int index, const StepReport& r, double eta_steps,
                        const CheckInfo& criterion) = 0;
  // Between checks: a short line every output.progress_seconds.
  virtual void heartbeat(const StageConfig& st) = 0;
  // A stage or target end: the type's result measures (complete_result), the row, the result line.
  virtual void end_stage(const StageConfig& st, int index, StageResult res, const StepReport& r) = 0;
  virtual void write_snapshot(const std::string& tag) = 0;
  virtual void refresh_lists() = 0;  // rebuild the neighbour lists from the current state
  // `restart_point`: a stage or target end's result name; the checkpoint is also kept as
  // RUN_DIR/stage_ends/<restart_point>.ckp (and as <stage name>.ckp when `stage_end_name` is given).
  virtual void save_checkpoint(const std::string& why, const std::string& restart_point = "",
                               const std::string& stage_end_name = "") = 0;
};

// One kind of stage. Instances are stateless and registered once (stage_type.cpp).
class StageType {
 public:
  virtual ~StageType() = default;

  // The [[stages]] type value, e.g. "settle".
  virtual std::string name() const = 0;

  // Reading (host/stages/stage_config.cpp reads the common keys, then these).
  virtual double default_local_damping() const { return 0.0; }
  // The type's own keys of one [[stages]] table (messages name the file, the stage and the key).
  virtual void read_keys(const CaseReader& r, StageConfig& st) const = 0;
  // Its speed options beyond dt_scale, local_damping and unbalanced, as the validated ranges name them after
  // "<type>." (host/stages/presets.cpp), with the value to compare.
  virtual std::vector<std::pair<std::string, double>> speed_options(const StageConfig& st) const { return {}; }

  // What the run must provide for it.
  virtual bool needs_top_platen() const { return false; }
  virtual bool needs_barriers() const { return false; }  // the law's barrier scan (fidelity)

  // Description.
  // Its options in the stage's part of case.resolved.toml's header comment (after the common ones).
  virtual std::string header_options(const StageConfig& st) const = 0;
  // What the stage will do, printed at its start (lines ending in '\n').
  virtual std::string start_lines(const Case& c, const StageConfig& st, const Dynamics& dyn, int walls,
                                  int platelets) const = 0;
  // Its part of the stage's line in fidelity.txt (after the common options; ends in '\n').
  virtual std::string summary(const StageConfig& st) const = 0;
  // Its criterion lines in fidelity.txt, per stage of this type, with its outcome in `results`.
  virtual std::string criterion_report(const Case& c, const StageConfig& st, int platelets, int walls,
                                       const std::vector<StageResult>& results) const {
    return {};
  }
  // Its run-wide lines at the end of fidelity.txt, once when the case has a stage of this type.
  virtual std::string run_fidelity(const Case& c, const RunProgress& p, const LawBarriers& barriers) const {
    return {};
  }
  // Where in the stage a resume continues, after "stage N of M" (e.g. ", target 2").
  virtual std::string resume_position(const RunProgress& p) const { return {}; }

  // Running.
  // The loop: advance in chunks that end on the type's events, every event on a multiple of its step count
  // from the stage (or target) start, so that a resume takes the same chunks. Returns false when the run
  // stopped (a checkpoint has been written), true when the stage is done (RunProgress::stage moved on).
  virtual bool run(StageContext& ctx, const StageConfig& st, int index) const = 0;
  // Start-of-stage work on the walls, before the stage's first series row (compress: the platen's approach).
  virtual void prepare(StageContext& ctx, const StageConfig& st) const {}
  // The line printed at a check; `rate` is simulated us per wall hour (0: unknown).
  virtual CheckLine check_line(StageContext& ctx, const StageConfig& st, const StepReport& r, double rate,
                               CheckTrend& trend) const = 0;
  // The result's measures at its end: wall time, platen stress, void ratio (`s`: the state now). The default,
  // a stage as a whole: the stage's wall time, the stress now, the void ratio of the sediment.
  virtual void complete_result(StageContext& ctx, StageResult& res, const StepReport& r, const PlateletState& s) const;
  // The result line's word for a met criterion ("settled").
  virtual std::string met_wording() const = 0;

  // Divergence diagnosis (host/stages/run_guards.cpp).
  // Its speed options named in the "speed option" cause (", key value, ..."; "" for none).
  virtual std::string divergence_options(const StageConfig& st) const { return {}; }
  // It presses the sample: a divergence without overlapping platelets is first blamed on the load.
  virtual bool under_load() const { return false; }
};

// The registered type of that name; throws std::invalid_argument naming the registered ones.
const StageType& stage_type(const std::string& name);
// The registered names: the built-in types first (settle, compress), then those registered later.
std::vector<std::string> stage_type_names();
// Registers a type for the life of the object (tests; a type of the program belongs in the built-in list of
// stage_type.cpp). Throws std::invalid_argument when the name is taken.
class StageTypeRegistration {
 public:
  explicit StageTypeRegistration(std::unique_ptr<StageType> type);
  ~StageTypeRegistration();
  StageTypeRegistration(const StageTypeRegistration&) = delete;
  StageTypeRegistration& operator=(const StageTypeRegistration&) = delete;

 private:
  std::string name_;
};

}  // namespace claydem
