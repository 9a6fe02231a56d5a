// Link stubs for the fuzz build, which leaves out HDF5 and the scene generator: the case reader's
// make_template() can read an .h5 template (analysis_io.cpp, HDF5) and settle_criterion.cpp (linked for
// settle_drag(), which the speed presets use) computes a platelet spacing from the scene volume (scene.cpp).
// The case reader never calls either; a call would abort, i.e. be a finding.
#include <cstdlib>
#include <string>

#include "analysis/analysis_io.hpp"
#include "scene.hpp"

namespace claydem {
PlateletTemplate read_template_h5(const std::string&) { std::abort(); }
double scene_volume(const SceneConfig&) { std::abort(); }
}  // namespace claydem
