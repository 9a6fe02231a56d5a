// The rigid sphere template of a run, in a few independently jittered variants. A sphere's world position is
// its platelet's pose applied to its offset in the platelet's variant, so only the template (a few hundred
// spheres per variant) is stored, never a per-sphere state.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "claydem/force_law.hpp"
#include "claydem/hd.hpp"
#include "claydem/vec.hpp"

namespace claydem {

constexpr int kMaxTemplateVariants = 64;

// Generator parameters (case section [platelet]); lengths in um, density in g/cm^3 = pg/um^3.
struct TemplateParams {
  double diameter = 1.0;        // corner to corner of the hexagon
  double thickness = 0.04;      // = face sphere diameter
  double face_spacing = 0.032;  // triangular lattice spacing of the face spheres
  double edge_diameter = 0.02;  // edge sphere diameter
  double edge_spacing = 0.02;   // spacing of edge spheres along an edge
  double edge_stagger = 0.008;  // zig-zag: edge spheres alternate at z = +/- stagger
  double jitter = 0.015;        // max in-plane random displacement of interior face spheres
  // Independently jittered copies of the template; platelet with stable id i uses variant i % variants
  // (template_variant()). One shared pattern lies in register with itself whenever two platelets are
  // parallel and nearly aligned, which more than doubles the face-face force there (docs/CALIBRATION.md).
  int variants = 16;
  std::uint64_t seed = 20220101;
  double density = 2.6;         // notional density of the solid hexagonal prism
  bool jitter_enabled = true;   // false gives the lattice-aligned template (for comparison only)
};

// The template variant a platelet uses: fixed by its stable id, so re-sorting, checkpoints and both backends
// agree without storing it.
CLAYDEM_HD int template_variant(int id, int variants) { return variants > 1 ? id % variants : 0; }

struct PlateletTemplate {
  // Body frame, origin at the centre of mass, z along the platelet normal. offset holds the variants one
  // after the other: sphere i of variant v is offset[v * count() + i]. The variants differ only in the
  // in-plane jitter of interior face spheres, so radii, kinds, extents and the perimeter are shared.
  std::vector<Vec3> offset;
  int variants = 1;
  // Per sphere (shared by all variants).
  std::vector<double> radius;
  std::vector<unsigned char> kind;       // SphereKind
  std::vector<unsigned char> perimeter;  // 1 for face spheres on the lattice perimeter (never jittered)
  std::vector<Vec3> unjittered;          // lattice position before jitter (face spheres), = offset for edges

  double mass = 0;              // pg
  Vec3 inertia{0, 0, 0};        // principal moments in the body frame, pg um^2
  double thickness = 0;         // um, used for the face-to-face separation measure
  double bounding_radius = 0;   // max |offset| + radius
  double max_radius = 0;        // largest sphere radius
  std::string inertia_source;   // "prism" or "spheres"
  // A template read from a file (finalize_external_template) is moved into this frame: the file's sphere at r
  // lies at b = R(file_axes)^T (r - file_com) here. A pose written for the file's frame, (x, q), is the pose
  // (x + R(q) file_com, q * file_axes) in this frame (pose_from_file_frame in host/config_io.hpp), so every
  // sphere stays where the file puts it. Identity for the generator, and for a file already centred and in
  // principal axes with the normal along z.
  Vec3 file_com{0, 0, 0};      // um, the centre of mass in the file's frame
  Quat file_axes{1, 0, 0, 0};  // rotation from this body frame to the file's axes
  bool reframed() const {
    return file_com.x != 0 || file_com.y != 0 || file_com.z != 0 || file_axes.w != 1 || file_axes.x != 0 ||
           file_axes.y != 0 || file_axes.z != 0;
  }

  int count() const { return static_cast<int>(radius.size()); }
  // First offset of a variant, and of the variant a platelet of stable id `id` uses.
  const Vec3* offsets(int variant) const { return offset.data() + static_cast<size_t>(variant) * count(); }
  const Vec3* offsets_of_platelet(int id) const { return offsets(template_variant(id, variants)); }
  int count_kind(unsigned char k) const {
    int n = 0;
    for (auto v : kind) n += (v == k);
    return n;
  }
};

// Builds the hexagonal kaolinite platelet of design section 2. Throws std::invalid_argument on impossible
// parameters (checked again, with file and key names, by the case reader).
PlateletTemplate make_hexagonal_platelet(const TemplateParams& p);

// Solid hexagonal prism: area * thickness.
double hexagon_prism_volume(double diameter, double thickness);

// Finishes a template read from outside (CSV): takes the mass given spread over the sphere volumes, and moves
// the spheres into the body frame the integrator needs (origin at the centre of mass, principal axes, the
// largest moment along z = the platelet normal): of the principal frames, the one nearest the file's axes.
// The move is recorded in file_com / file_axes so that poses written for the file's frame can be carried
// over exactly. A file already in such a frame (to 1e-12 um and 1e-12 rad) is kept as it is, bit for bit.
void finalize_external_template(PlateletTemplate& t, double mass);

}  // namespace claydem
