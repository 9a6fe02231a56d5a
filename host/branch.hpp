// Starting a case from a state another run wrote (scene.source = "run"): a settled sample loaded through
// several programmes without settling it again.
//
//   [scene]
//   source = "run"
//   from = "runs/ci_A"        # a run directory, a restart point (*.ckp, checkpoint.bin) or a snapshot (*.h5)
//   from_point = "settle"     # with a run directory: "checkpoint" (default: where the run last stopped or
//                             # ended), or the name of one of its stage or target ends ("settle", "load@0.8kPa"),
//                             # each kept as RUN_DIR/stage_ends/<name>.ckp
//
// Taken from the source: every platelet's position, orientation, velocity and angular momentum (with its id,
// which fixes its template variant), the walls where they stood (and their speeds), the periodic box, the
// simulated step and time (the branch continues the source's clock) and, from a checkpoint, the servo's
// memory. The case's own stages then run from its first one. Refused, naming the file and what differs: a
// source written with another platelet template (geometry, mass or inertia, so also another density_scale),
// walls that are not the ones the case's [scene.container] declares (names, types, normals, radius; only the
// top platen may have moved), another periodic box.
//
// Exactness: from a restart point the branch is the continuation the source run itself would have computed
// for the same following stages: with the same thread count on the CPU, bitwise (tests/test_branch.cpp).
// A snapshot holds the state in full precision but no servo memory: from a settle stage's end snapshot the
// branch is the same bits, from one taken inside a compression programme it is not.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "checkpoint.hpp"

namespace claydem {

struct Case;
struct Scene;

// Where a branched scene came from, and the run-loop state it continues.
struct BranchStart {
  std::string file;          // the restart point or snapshot read
  std::string description;   // "end of stage 'settle' of run runs/ci_A (step 1234, t 0.5 us)"
  bool from_checkpoint = false;
  std::string source_case;   // the source run's case name
  long long step = 0;
  double time = 0;
  // The servo's memory and the last platen stress (from a checkpoint; a snapshot leaves the defaults).
  ServoState servo;
  double last_sigma = 0;
};

// The file `scene.from` (+ `scene.from_point`) names; throws SceneError listing the restart points a run
// directory holds when the point is not one of them.
std::string branch_source_file(const std::string& case_file, const std::string& from, const std::string& point);

// The restart points a run directory holds (result names, in order of writing), and "checkpoint" if it has one.
std::vector<std::string> restart_points(const std::string& run_dir);

// Fills `sc` (state, walls, box, summary notes) from the case's branch source and returns where it came from.
// `template_hash`: hash_template() of the case's template. Throws SceneError on every mismatch.
BranchStart load_branch_scene(const Case& c, std::uint64_t template_hash, Scene& sc);

}  // namespace claydem
