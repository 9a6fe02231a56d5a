// Checkpoints: the whole state of a run, so that `claydem run CASE --resume DIR` continues it.
//
// One binary file, DIR/checkpoint.bin, replaced atomically (write to a temporary in DIR, fsync, rename):
//   "CLAYCKP1" | u32 format version | u64 payload bytes | payload | u64 FNV-1a checksum of the payload
// The payload holds, in full double precision: the hashes of the resolved case text and of the template,
// the thread count, the run loop's progress (RunProgress: step, time, stage index and progress inside it,
// servo state, fidelity extremes, series row count, stage results so far), every platelet state and wall
// (with its speed), and (format 2) the periodic box and the resolved case text itself. There is no random
// number generator to save: generation happens before the first step and is rebuilt from the case's seed.
//
// A resume compares the checkpoint's resolved case with the case given (resume_conflicts): what the stages
// already run (completed, or the one running) depended on must be unchanged; later stages and output-only keys
// may change. Every stage end (and every target end of a compression programme) also keeps its own copy,
// RUN_DIR/stage_ends/<result name>.ckp, from which another case can start (scene.source = "run",
// host/branch.hpp).
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"
#include "stages/servo_state.hpp"

namespace claydem {

class CheckpointError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// What one stage (or one target of a compression programme) took.
struct StageResult {
  std::string name;
  std::string type;          // the stage's type ("settle", "compress", ...)
  double target = 0;         // kPa (compress)
  bool criterion_met = false;
  long long steps = 0;
  double sim_time = 0, wall_seconds = 0;
  double sigma_top = 0, void_ratio = 0;  // at the end (void ratio of the sediment when settling, else platens)
};

// The run loop's position: enough to continue exactly where it stopped.
struct RunProgress {
  long long step = 0;
  double time = 0;
  int stage = 0;                 // index of the stage running (== stage count: all done)
  bool stage_started = false;    // the stage's start-of-stage work (row, approach) is done
  int target = 0;                // compression: index of the target in the programme
  long long stage_step0 = 0, target_step0 = 0;
  double stage_time0 = 0, target_time0 = 0;
  double stage_wall = 0, target_wall = 0;  // wall seconds already spent (before a resume)
  int calm_checks = 0;           // consecutive checks meeting the stage's criterion
  ServoState servo;              // the platen servo's memory (host/stages/servo_state.hpp)
  double last_sigma = 0;
  double last_series_time = -1e300, last_snapshot_time = 0;
  int snapshot_count = 0;
  long long series_rows = 0;
  long long rebuilds = 0;        // backend rebuild count (for the series column across resumes)
  // Fidelity extremes.
  double max_settle_ke = 0;      // fJ, largest platelet kinetic energy while settling
  double max_inertial = 0;       // inertial number while loading
  double max_inertial_sigma = 0; // kPa, target at which it occurred
  std::vector<StageResult> results;
};

constexpr std::uint32_t kCheckpointFormatVersion = 3;

struct Checkpoint {
  std::uint64_t case_hash = 0, template_hash = 0;  // case_hash: of case_text
  std::string case_name;
  int threads = 0;
  std::string backend;
  RunProgress progress;
  PlateletState state;
  std::vector<Wall> walls;
  Box box;                  // format 2
  std::string case_text;    // format 2: the resolved case (case.resolved.toml without its header)
};

std::uint64_t fnv1a64(const void* data, size_t n, std::uint64_t h = 1469598103934665603ULL);
std::uint64_t hash_text(const std::string& s);
std::uint64_t hash_template(const PlateletTemplate& t);

std::string encode_checkpoint(const Checkpoint& c);
// Throws CheckpointError naming `where` and what is wrong (truncated, bad magic, checksum mismatch ...).
Checkpoint decode_checkpoint(const std::string& bytes, const std::string& where);

void write_checkpoint(const std::string& path, const Checkpoint& c);  // atomic
Checkpoint read_checkpoint(const std::string& path);

// The stages a checkpoint has started: those completed and the one running (its start-of-stage work done).
int started_stages(const RunProgress& p);

// What changed between the resolved case a checkpoint was written with (`written`) and the one given
// (`given`) that the first `fixed_stages` stages depended on: one "key: old -> new" line per difference
// (dotted keys, stages as stages.<index from 0>.key). Everything outside [[stages]] counts except the keys
// that only shape outputs (run.name, output.series_interval, output.snapshot_interval,
// output.progress_seconds, output.xdmf_spheres, checkpoint.interval_seconds, [fidelity] thresholds and the
// barrier scan, [analysis]); stages from index fixed_stages on may change, be added or removed. Empty: the
// checkpoint may be resumed with `given`.
std::vector<std::string> resume_conflicts(const std::string& written, const std::string& given, int fixed_stages);

// Every key that differs between the two resolved cases (output-only keys and every stage included).
std::vector<std::string> case_changes(const std::string& written, const std::string& given);

// The restart point a stage or target end keeps: RUN_DIR/stage_ends/<result name>.ckp.
std::string stage_end_path(const std::string& run_dir, const std::string& result_name);

}  // namespace claydem
