// Plain-text exchange formats, so the same work can be run in other codes:
//   poses CSV:    id,x,y,z,qw,qx,qy,qz   with '#' comment lines; "# box xlo xhi ylo yhi zlo zhi: a b c d e f"
//                 declares a periodic box.
//   template CSV: x,y,z,radius,kind       kind "face" or "edge" (or 0 = face, 1 = edge); any frame on reading
//                 (finalize_external_template moves it into the body frame and records the move, and the poses
//                 of the same file frame are moved with it: pose_from_file_frame); written in the body frame
//                 (origin at the centre of mass, principal axes, z the normal), the frame of the poses claydem
//                 writes, so a template.csv + final_poses.csv pair read back is the identity.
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
// A pose (x, q) written for the frame of a template file, carried into the template's body frame (and back):
// x' = x + R(q) file_com, q' = q file_axes. The identity when the template was not re-framed.
void pose_from_file_frame(const PlateletTemplate& t, Vec3& x, Quat& q);
void pose_to_file_frame(const PlateletTemplate& t, Vec3& x, Quat& q);
void poses_from_file_frame(const PlateletTemplate& t, PlateletState& s);
// One line for the run's output and case.resolved.toml: which frame the template is in and what was done.
// `file` is the template file (empty: generated template).
std::string template_frame_note(const PlateletTemplate& t, const std::string& file);

void write_template_vtk(const std::string& path, const PlateletTemplate& t);

// Writes `content` to `path` atomically: temporary file in the same folder, fsync, rename.
void write_file_atomic(const std::string& path, const std::string& content);

}  // namespace claydem
