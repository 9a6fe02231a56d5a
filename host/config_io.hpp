// Plain-text exchange formats, so the same work can be run in other codes:
//   poses CSV:    id,x,y,z,qw,qx,qy,qz   with '#' comment lines; "# box xlo xhi ylo yhi zlo zhi: a b c d e f"
//                 declares a periodic box.
//   template CSV: x,y,z,radius,kind       kind "face" or "edge"; body frame, origin at the centre of mass.
// And a legacy-VTK polydata of the template (spheres as points with radius and kind) that ParaView opens.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

struct PosesFile {
  PlateletState state;
  std::optional<Box> box;
  std::vector<int> line;  // the file line of each platelet (for messages about it)
};

PosesFile read_poses_csv(const std::string& path);
void write_poses_csv(const std::string& path, const PlateletState& s, const Box* periodic_box);
PlateletTemplate read_template_csv(const std::string& path);
void write_template_csv(const std::string& path, const PlateletTemplate& t);
void write_template_vtk(const std::string& path, const PlateletTemplate& t);

// Writes `content` to `path` atomically: temporary file in the same folder, fsync, rename.
void write_file_atomic(const std::string& path, const std::string& content);

}  // namespace claydem
