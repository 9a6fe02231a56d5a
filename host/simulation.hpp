// The run driver: builds a case's scene and backend, runs its stages, writes its outputs. Stage logic,
// servo control and output live here on the host; only small reductions cross from the backend.
#pragma once
#include <memory>
#include <string>

#include "case.hpp"
#include "claydem/backend.hpp"
#include "output.hpp"
#include "scene.hpp"
#include "timestep.hpp"

namespace claydem {

struct RunOptions {
  std::string out_dir;          // empty: runs/<case name>
  int threads = 0;              // CPU threads (0: OpenMP default)
  std::string backend = "auto"; // "cpu", "cuda", "auto"
  bool quiet = false;           // no progress lines (tests)
  bool write_outputs = true;    // false: run in memory only (tests, benchmarks)
};

std::unique_ptr<Backend> make_backend(const std::string& which);

class Simulation {
 public:
  // Validates and builds everything; writes nothing. Throws CaseError / SceneError on bad input.
  Simulation(Case c, RunOptions o);
  // Creates the run directory and writes the resolved case, template and the series header.
  void open_output();
  // Runs every stage of the case in order.
  void run();

  Backend& backend() { return *backend_; }
  const Case& config() const { return case_; }
  const PlateletTemplate& tmpl() const { return tmpl_; }
  const Scene& scene() const { return scene_; }
  const TimeStepEstimate& time_step() const { return dt_; }
  Dynamics dynamics(const StageConfig& st) const;
  double time() const { return time_; }
  long long step() const { return step_; }
  const std::string& out_dir() const { return out_dir_; }

  // Derived measures of the current state.
  double sediment_height(const PlateletState& s) const;  // top of the highest platelet above the bottom
  double void_ratio(double sample_height) const;
  double platen_gap() const;                             // top minus bottom platen (0 without both)

  struct StageResult {
    std::string name;
    bool criterion_met = false;
    long long steps = 0;
    double sim_time = 0, wall_seconds = 0;
  };
  const std::vector<StageResult>& results() const { return results_; }

 private:
  StageResult run_settle(const StageConfig& st, int index);
  void record_row(int stage_index, const StepReport& r);
  void write_snapshot(const std::string& tag);
  std::vector<double> series_row(int stage_index, const StepReport& r);

  Case case_;
  RunOptions opt_;
  PlateletTemplate tmpl_;
  LawTable law_;
  Scene scene_;
  TimeStepEstimate dt_;
  std::unique_ptr<Backend> backend_;
  std::string out_dir_;
  std::unique_ptr<SeriesWriter> series_;
  std::vector<StageResult> results_;
  double time_ = 0;
  long long step_ = 0;
  double last_series_time_ = -1e300, last_snapshot_time_ = 0;
  int snapshot_count_ = 0;
};

std::vector<std::string> series_columns();

}  // namespace claydem
