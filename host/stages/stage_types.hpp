// The stage types. Each lives in its own file with its reading, running and description:
//   settle   host/stages/settle_stage.cpp    (Simulation::run_settle)
//   compress host/stages/compress_stage.cpp  (Simulation::run_compress, the platen servo: host/stages/servo.hpp)
// The common keys of every [[stages]] table (type, name, dt_scale, check_interval, damping, gravity) are read
// by read_stage (host/stages/stage_config.cpp), which hands the rest of the table to the type's reader; the
// run driver (Simulation::run, host/simulation.cpp) calls the type's run function in stage order; checks,
// checkpoints, stage starts and ends are shared (host/stages/run_stages.cpp). docs/ARCHITECTURE.md says how
// to add a type.
#pragma once
#include <string>

#include "case.hpp"
#include "case_reader.hpp"
#include "claydem/system.hpp"

namespace claydem {

// The type's own keys of one [[stages]] table (messages name the file, the stage and the key).
void read_settle_keys(const CaseReader& r, StageConfig& st);
void read_compress_keys(const CaseReader& r, StageConfig& st);

// What the stage will do, printed at its start (one or more lines, each ending in '\n').
std::string settle_start_lines(const Case& c, const StageConfig& st, const Dynamics& dyn, int walls, int platelets);
std::string compress_start_lines(const StageConfig& st, const Dynamics& dyn);

// The type's part of the stage's line in fidelity.txt (after the common options; ends in '\n').
std::string settle_summary(const StageConfig& st);
std::string compress_summary(const StageConfig& st);

}  // namespace claydem
