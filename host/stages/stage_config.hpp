// Reading and validating the stage list ([[stages]]) and the sections that go with running stages
// ([fidelity], [checkpoint]). Every message names the file, the stage (number and name), the key and the
// allowed range with its unit.
#pragma once
#include <string>
#include <vector>

#include "case.hpp"
#include "case_reader.hpp"

namespace claydem {

// One [[stages]] table (index counts from 0; messages count from 1): the keys every stage has here, `type`
// among the registered stage types, and the type's own keys by its StageType (host/stages/stage_type.hpp).
// `resolved` (optional) receives the stage's keys with their resolved values (defaults filled in).
StageConfig read_stage(const toml::table& t, const std::string& file, size_t index, toml::table* resolved = nullptr);
// [fidelity] and [checkpoint].
void read_run_control_sections(const CaseReader& r, Case& c);

// The loading programme: an explicit list, or the geometric series start, start*ratio, ... up to end
// (inclusive within 1e-9 relative; ratio < 1 for unloading). Throws std::invalid_argument on nonsense.
std::vector<double> geometric_programme(double start, double end, double ratio);

}  // namespace claydem
