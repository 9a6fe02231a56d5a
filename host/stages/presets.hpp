// Speed presets and the validated ranges of the speed options (issue 11; docs/speed-accuracy.md).
//
// A case selects a preset with speed.preset = "reference" | "production" | "quick". The preset fills in the
// speed keys the case leaves out ([speed] and every [[stages]] table's step, drag, damping, equilibrium and
// servo keys); a key the case (or --set) gives wins. The filling happens on the TOML tree before validation, so
// case.resolved.toml holds the resolved values and speed.preset, and they go through the same range checks.
//
// The validated ranges are the single table the fidelity report checks every speed option against. The
// speed-accuracy study (bench/speed_accuracy.py) has validated no option against the reference yet, so each
// range is the reference protocol's own value (time.factor: its default; the skin: any value, which only
// changes how often lists are rebuilt); an option outside its range gets a warning in fidelity.txt naming the
// option, its value, the range and where the range comes from.
#pragma once
#include <string>
#include <vector>

#include <toml++/toml.h>

#include "case.hpp"

namespace claydem {

const std::vector<std::string>& speed_preset_names();
// Fills the preset's keys into `root` where absent. Throws CaseError (naming `file` and speed.preset) for an
// unknown preset or when speed.preset is not a string. No preset: nothing changes.
void apply_speed_preset(toml::table& root, const std::string& file);

struct ValidatedRange {
  std::string option;  // how the fidelity report names it, e.g. "speed.gravity_factor", "settle.dt_scale"
  double lo, hi;       // validated: lo <= value <= hi
  std::string basis;   // what the range rests on (measured with what, or the reference protocol itself)
  std::string measured = {};  // what the study measured outside the range (empty: nothing), for the warning
  std::string section = "The servo's stress filter";  // where docs/speed-accuracy.md gives the measurement
};
const std::vector<ValidatedRange>& validated_ranges();
// One line per option of the case outside its validated range (empty: all inside).
std::vector<std::string> unvalidated_options(const Case& c);

}  // namespace claydem
