// Builds what a case's scene declares, and nothing else: platelets (generated, stacked, from a file or
// listed, or taken from another run: host/branch.hpp), the container walls if there is a container, the periodic box if there is one.
#pragma once
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "branch.hpp"
#include "case.hpp"
#include "claydem/backend.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

struct Scene {
  PlateletState state;
  std::vector<Wall> walls;
  Box box;
  int requested = 0;           // platelets asked for
  double solid_fraction = 0;   // achieved, of the container or box volume
  std::string summary;        // one line for the run output and the header of case.resolved.toml
  std::string box_source;     // where the periodic box came from (scene.periodic, the poses file's box line)
  std::string template_note;  // the template's frame and what was done to the poses (template_frame_note)
  std::optional<BranchStart> branch;  // scene.source = "run": where the state came from (host/branch.hpp)
};

class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

Scene build_scene(const Case& c, const PlateletTemplate& t);

// A poses file's "# box" line against the case: equal to [scene.periodic] (or no [scene.periodic] and no
// container) is accepted and the source is returned for the record; anything else is a SceneError naming both.
std::string check_poses_box(const Case& c, const Box& file_box);

// What a backend is initialised with for this case and scene (threads: CPU only, 0 = OpenMP default).
BackendSetup backend_setup(const Case& c, const PlateletTemplate& t, const LawTable& law, const Scene& s,
                           int threads = 0);

// Container walls as the case declares them (bottom platen z=0, top platen z=height, side walls).
std::vector<Wall> make_container_walls(const ContainerConfig& k);

// Conservative overlap test: true if some sphere of b may lie closer than min_sep to a sphere of a.
bool platelets_may_overlap(const PlateletTemplate& t, Vec3 xa, Quat qa, Vec3 xb, Quat qb, double min_sep,
                           const Box& box);

// Uniformly distributed random unit quaternion from three uniform numbers in [0, 1).
Quat random_quaternion(double u1, double u2, double u3);

// Volume of the container (um^3), or of the periodic box.
double scene_volume(const SceneConfig& s);

}  // namespace claydem
